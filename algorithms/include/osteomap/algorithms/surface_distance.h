#pragma once
//! \file surface_distance.h
//! \brief Geometry change between two registered surfaces of a bone: symmetric Hausdorff distances, signed
//! per-vertex distances of the follow-up to the baseline, and their normalisation to [0, 1]. World mm.
//!
//! Both meshes must already be in the same frame (register the baseline onto the follow-up with
//! register_rigid.h and move it with transform_mesh).
//!
//! **Hausdorff distance** h(A, B) = max_{a ∈ A} min_{b ∈ B} |a − b| and H = max(h(A, B), h(B, A)):
//! - VertexToVertex: a and b range over the vertices (the paper's measure; exact nearest neighbours, CGAL
//!   kd-tree). Depends on the tessellation: two identical surfaces sampled differently are not at 0.
//! - VertexToSurface (default): a over the vertices of A, b over the whole surface B (CGAL AABB tree). A
//! lower
//!   bound of the true surface-to-surface value, exact for any vertex.
//! - BoundedError: the true surface-to-surface value within `error_bound_mm`
//!   (CGAL::Polygon_mesh_processing::bounded_error_Hausdorff_distance, each direction, Sequential).
//!
//! **Signed distance** of every follow-up vertex p to the baseline surface: |p − q| with q the closest point
//! on the baseline surface (PointToSurface, default) or the nearest baseline vertex (VertexToVertex, as in
//! the paper). Sign: negative when p is inside the baseline bone (bone lost), positive outside (bone gained).
//! - InsideTest: CGAL::Side_of_triangle_mesh on the (closed) baseline; a point on it gets +.
//! - PseudoNormal: sign of (p − q)·n with n the angle-weighted pseudonormal at q (Bærentzen & Aanæs 2005):
//!   the face normal when q is inside a face, the sum of the two face normals when q is on an edge, the
//!   angle-weighted vertex normal when q is at a vertex (VertexToVertex: always the vertex normal). Exact for
//!   closed, outward-oriented meshes, and the fallback for open ones (right wherever the closest point is not
//!   on the border).
//! - Auto (default): InsideTest when the baseline is closed, PseudoNormal otherwise. None: unsigned.
//! Written on the follow-up: `v:dist_followup_mm` (float, mm; overwritten if present). Nothing else.
//!
//! **Normalisation** (`v:geom_norm`, float in [0, 1]) of a per-vertex quantity x derived from d =
//! `v:dist_followup_mm`: Absolute |d| (default), Loss max(0, −d) (only bone lost scores), Gain max(0, d),
//! or Signed d; then MinMax (the paper): (x − min x)/(max x − min x) over the bone, or FixedCap: x / cap_mm
//! clamped to [0, 1] (Signed: (d / cap_mm + 1)/2 clamped, so 0.5 is no change). A constant x under MinMax
//! gives 0 everywhere. The raw mm values are left untouched.
//!
//! Per-vertex queries run in parallel into per-vertex slots and every reduction is serial in vertex order:
//! bit-identical for any thread count.
#include <cstdint>
#include <limits>
#include <string>

#include "osteomap/core/enum_names.h"
#include "osteomap/core/mesh_fwd.h"
#include "osteomap/core/volume.h"

namespace osteomap {

// --- Hausdorff -------------------------------------------------------------------------------------------

enum class HausdorffMethod { VertexToVertex, VertexToSurface, BoundedError };
template <>
struct EnumNames<HausdorffMethod> {
  static constexpr const char* what = "Hausdorff method";
  static constexpr std::array<EnumName<HausdorffMethod>, 3> names{
      {{HausdorffMethod::VertexToVertex, "vertex_to_vertex"},
       {HausdorffMethod::VertexToSurface, "vertex_to_surface"},
       {HausdorffMethod::BoundedError, "bounded_error"}}};
};

struct HausdorffOptions {
  HausdorffMethod method = HausdorffMethod::VertexToSurface;  //!< see the file comment
  double error_bound_mm = 0.01;  //!< BoundedError: the value is within this of the true distance (> 0)
  bool parallel = true;          //!< per-vertex queries in parallel (TBB); identical results either way
};

//! One direction h(from, to).
struct OneSidedHausdorff {
  double distance_mm = 0.0;
  Vec3 from_mm = Vec3::Zero();  //!< where it is attained on `from` (BoundedError: centroid of the face found)
  Vec3 to_mm = Vec3::Zero();    //!< its nearest point on `to` (BoundedError: NaN)
  std::int64_t from_vertex = -1;  //!< vertex index on `from` (lowest index among ties; −1 for BoundedError)
};

struct HausdorffResult {
  HausdorffMethod method = HausdorffMethod::VertexToSurface;
  double symmetric_mm = 0.0;  //!< max(a_to_b, b_to_a)
  OneSidedHausdorff a_to_b;   //!< h(a, b)
  OneSidedHausdorff b_to_a;   //!< h(b, a)
};

//! Symmetric Hausdorff distance between two triangle meshes in the same frame (world mm).
//! \throw InvalidInput on a mesh without faces, a non-triangle face, non-finite coordinates, or a
//!        non-positive error bound.
HausdorffResult hausdorff_distance(const Mesh& a, const Mesh& b, const HausdorffOptions& options = {});

// --- signed distance per follow-up vertex ----------------------------------------------------------------

enum class DistanceMethod { PointToSurface, VertexToVertex };
template <>
struct EnumNames<DistanceMethod> {
  static constexpr const char* what = "distance method";
  static constexpr std::array<EnumName<DistanceMethod>, 2> names{
      {{DistanceMethod::PointToSurface, "point_to_surface"},
       {DistanceMethod::VertexToVertex, "vertex_to_vertex"}}};
};
enum class SignMethod { Auto, InsideTest, PseudoNormal, None };
template <>
struct EnumNames<SignMethod> {
  static constexpr const char* what = "sign method";
  static constexpr std::array<EnumName<SignMethod>, 4> names{{{SignMethod::Auto, "auto"},
                                                              {SignMethod::InsideTest, "inside_test"},
                                                              {SignMethod::PseudoNormal, "pseudonormal"},
                                                              {SignMethod::None, "none"}}};
};

struct SurfaceDistanceOptions {
  DistanceMethod method =
      DistanceMethod::PointToSurface;  //!< nearest point of the surface, or nearest vertex
  SignMethod sign = SignMethod::Auto;  //!< see the file comment
  bool parallel = true;                //!< per-vertex queries in parallel (TBB); identical results either way
};

struct SurfaceDistanceResult {
  std::int64_t vertices = 0;
  SignMethod sign_used = SignMethod::None;  //!< InsideTest, PseudoNormal or None (never Auto)
  std::string sign_reason;             //!< "closed baseline", "open baseline: 12 border edges", "requested"
  double min_mm = 0.0, max_mm = 0.0;   //!< of the signed d
  double mean_mm = 0.0;                //!< mean of d over the vertices
  double mean_abs_mm = 0.0;            //!< mean of |d|
  double rms_mm = 0.0;                 //!< sqrt(mean d²)
  double hausdorff_mm = 0.0;           //!< max |d|: one-sided Hausdorff follow-up → baseline
  std::int64_t hausdorff_vertex = -1;  //!< where (lowest vertex index among ties)
  std::int64_t inside_vertices = 0;    //!< vertices with d < 0 (bone lost)
};

//! Signed distance of every follow-up vertex to the registered baseline, written to `v:dist_followup_mm`.
//! \param followup             triangle mesh, world mm (receives the property)
//! \param baseline_registered  triangle mesh in the follow-up's frame, world mm, outward-oriented
//! \throw InvalidInput on a mesh without faces, a non-triangle face or non-finite coordinates;
//!        TopologyError for SignMethod::InsideTest on an open baseline.
SurfaceDistanceResult surface_distance(Mesh& followup, const Mesh& baseline_registered,
                                       const SurfaceDistanceOptions& options = {});

// --- normalisation ---------------------------------------------------------------------------------------

enum class NormaliseMethod { MinMax, FixedCap };
enum class NormaliseQuantity { Absolute, Loss, Gain, Signed };
template <>
struct EnumNames<NormaliseMethod> {
  static constexpr const char* what = "geometry normalisation";
  static constexpr std::array<EnumName<NormaliseMethod>, 2> names{
      {{NormaliseMethod::MinMax, "minmax"}, {NormaliseMethod::FixedCap, "cap"}}};
};
template <>
struct EnumNames<NormaliseQuantity> {
  static constexpr const char* what = "geometry quantity";
  static constexpr std::array<EnumName<NormaliseQuantity>, 4> names{
      {{NormaliseQuantity::Absolute, "absolute"},
       {NormaliseQuantity::Loss, "loss"},
       {NormaliseQuantity::Gain, "gain"},
       {NormaliseQuantity::Signed, "signed"}}};
};

struct NormaliseOptions {
  NormaliseMethod method = NormaliseMethod::MinMax;          //!< per bone (the paper), or a fixed cap
  NormaliseQuantity quantity = NormaliseQuantity::Absolute;  //!< which part of d scores (file comment)
  double cap_mm = 2.0;  //!< FixedCap: x of cap_mm (or more) scores 1 (> 0)
};

struct NormaliseResult {
  double lo = 0.0, hi = 0.0;  //!< the x mapped to 0 and to 1 (mm; FixedCap: 0 and cap, Signed: ±cap)
  std::int64_t clamped = 0;   //!< FixedCap: vertices clamped to 0 or 1 from beyond
};

//! Normalises `v:dist_followup_mm` into `v:geom_norm` (float in [0, 1], overwritten if present).
//! \throw InvalidInput when the mesh has no vertices, lacks a float `v:dist_followup_mm`, holds a non-finite
//!        value in it, or cap_mm is not > 0.
NormaliseResult normalise_distances(Mesh& followup, const NormaliseOptions& options = {});

}  // namespace osteomap
