#pragma once
//! \file property_names.h
//! \brief The registry of every property name osteomap writes on a mesh.
//!
//! `v:` / `f:` names are results that outlive the call that wrote them and are saved with the mesh (PLY and
//! VTK writers export every `v:` property of type float, double or int). `<algorithm>:` names are scratch
//! and are removed before the algorithm returns. Units are in the comment of each name.
namespace osteomap::prop {

// --- surfaces --------------------------------------------------------------------------------------------
inline constexpr const char* vertex_normal = "v:normal_out";  //!< outward unit normal (Vector_3)
inline constexpr const char* label = "v:label";               //!< bone label of the vertex (int)
inline constexpr const char* component = "v:component";       //!< connected component id (int)

// --- texture mapping (HU for CT, intensity for MRI) ------------------------------------------------------
inline constexpr const char* hu_euclidean = "v:hu_euclidean";  //!< grey level, nearest voxel (float)
inline constexpr const char* hu_internal = "v:hu_internal";    //!< grey level, nearest inside voxel
inline constexpr const char* hu_external = "v:hu_external";    //!< grey level, nearest outside voxel
inline constexpr const char* hu_normal = "v:hu_normal";        //!< grey level along the outward normal
inline constexpr const char* hu_internal_deep = "v:hu_internal_deep";    //!< nearest inside voxel ≥ δ deep
inline constexpr const char* hu_external_deep = "v:hu_external_deep";    //!< nearest outside voxel ≥ δ out
inline constexpr const char* dist_euclidean_mm = "v:dist_euclidean_mm";  //!< vertex→voxel centre, mm
inline constexpr const char* dist_internal_mm = "v:dist_internal_mm";
inline constexpr const char* dist_external_mm = "v:dist_external_mm";
inline constexpr const char* dist_internal_deep_mm = "v:dist_internal_deep_mm";
inline constexpr const char* dist_external_deep_mm = "v:dist_external_deep_mm";
inline constexpr const char* voxel_euclidean = "v:voxel_euclidean";  //!< linear voxel index used (int)
inline constexpr const char* voxel_internal = "v:voxel_internal";
inline constexpr const char* voxel_external = "v:voxel_external";
inline constexpr const char* voxel_internal_deep = "v:voxel_internal_deep";
inline constexpr const char* voxel_external_deep = "v:voxel_external_deep";
inline constexpr const char* map_status = "v:map_status";  //!< 0 ok, else a MapStatus bit set

// --- spine, single exam ----------------------------------------------------------------------------------
inline constexpr const char* dist_centroid_mm = "v:dist_centroid_mm";  //!< distance to body centroid, mm
inline constexpr const char* region = "v:region";                      //!< 0 body, 1 arch, 2 processes

// --- follow-up --------------------------------------------------------------------------------------------
inline constexpr const char* dist_followup_mm = "v:dist_followup_mm";  //!< signed distance to baseline, mm
inline constexpr const char* geom_norm = "v:geom_norm";                //!< geometry change in [0,1]
inline constexpr const char* intensity_baseline = "v:intensity_baseline";  //!< baseline image, external
inline constexpr const char* intensity_followup = "v:intensity_followup";  //!< follow-up image, external
inline constexpr const char* tex_diff = "v:tex_diff";                      //!< baseline − follow-up, [-1,1]
inline constexpr const char* followup_product = "v:followup_product";      //!< geom_norm × tex_diff
inline constexpr const char* followup_eps_prefix = "v:followup_eps_";  //!< + ε, e.g. "v:followup_eps_0.5"
inline constexpr const char* tex_change = "v:tex_change";              //!< texture change (followup.h)
inline constexpr const char* geom_z = "v:geom_z";                      //!< bone loss in noise units
inline constexpr const char* tex_change_z = "v:tex_change_z";          //!< texture change in noise units
inline constexpr const char* tex_external_z = "v:tex_external_z";  //!< |tex_diff| in noise units (followup.h)
inline constexpr const char* followup_evidence = "v:followup_evidence";  //!< evidence of loss, noise units
inline constexpr const char* followup_site = "v:followup_site";          //!< erosion site id (int), 0 = none
inline constexpr const char* marrow_change = "v:marrow_change";          //!< marrow change below, noise units
inline constexpr const char* oedema_site = "v:oedema_site";              //!< oedema site id (int), 0 = none

// --- robustness benchmark (robustness.h) ------------------------------------------------------------------
inline constexpr const char* match_dist_mm = "v:match_dist_mm";  //!< noisy vertex → clean surface, mm
inline constexpr const char* hu_delta_prefix = "v:hu_delta_";    //!< + criterion: noisy − clean grey level
}  // namespace osteomap::prop
