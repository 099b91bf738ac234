#pragma once
//! \file register_rigid.h
//! \brief Rigid co-registration of two surfaces of the same bone (baseline and follow-up exam): robust
//! (Tukey-weighted, optionally trimmed) point-to-plane ICP from the best of several initial alignments.
//! World millimetres throughout. (ICP: Besl & McKay 1992; point-to-plane: Chen & Medioni 1992; trimmed:
//! Chetverikov et al. 2002.)
//!
//! A RigidTransform maps the *moving* mesh's world mm to the *fixed* mesh's world mm: x ↦ R·x + t.
//! For the follow-up pipeline the baseline is usually the moving mesh and the follow-up the fixed one, so
//! that per-vertex results stay on the follow-up surface (surface_distance.h):
//!     auto reg = register_rigid(baseline, followup);
//!     if (!reg.ok()) ...;                                  // never used silently: reg.reason says why
//!     Mesh b = baseline; transform_mesh(b, reg.transform);
//!     surface_distance(followup, b);
//!
//! Method.
//! 1. **Initial alignment.** PrincipalAxes (default): the candidates are `initial` (identity unless set,
//!    e.g. a district-level alignment) and the four proper rotations R = F·S·Eᵀ that map the moving
//!    principal axes E onto the fixed ones F (S = diag(±1, ±1, ±1) with det S = +1, columns of E and F the
//!    eigenvectors of the area-weighted second moments of each *surface*, in increasing eigenvalue, made
//!    right-handed), each with the translation that maps the moving area centroid onto the fixed one.
//!    Every candidate runs `candidate_iterations` ICP iterations on an evenly strided subset of at most
//!    `candidate_vertices` vertices and is scored by the RMS of the closest `candidate_score_fraction` (80%)
//!    of their point-to-surface distances (capped at `max_correspondence_mm`; with `offset_invariant`
//!    signed and taken about their median, as the fit sees them), whatever the ICP's own trimming: an
//!    erosion or a dilation must not make a wrong pose of a roughly ellipsoidal bone look better than the
//!    right one. The lowest score wins (ties: the lower index). Shapes with (near-)symmetric axes give
//!    several equally good candidates; any of them aligns the surfaces (a single near-symmetric bone can
//!    thus come out flipped by 180°: start it from a district-level alignment, Given). Identity / Given:
//!    that single start.
//! 2. **ICP.** Each iteration, for every moving vertex x = T(p): the closest point q on the fixed surface and
//!    the unit normal n of the face that contains it (CGAL AABB tree, hinted with the previous closest
//!    point), d = |x − q|, point-to-plane residual r = (x − q)·n. With `symmetric`, also every fixed vertex y
//!    against the moving surface (its own AABB tree, queried at T⁻¹(y)): x = T(q') the closest moving point,
//!    n its rotated face normal, r = (x − y)·n — an eroded area then has no pull whichever mesh carries it.
//!    Correspondences with d > `max_correspondence_mm` are dropped; with trim_fraction < 1, of the rest (per
//!    direction) only the ⌈trim_fraction · N⌉ with the smallest d are kept (trimmed ICP). The default keeps
//!    all: the kernel alone gives an eroded area, whose vertices have no counterpart, weight 0, whereas a
//!    fixed trimmed share also drops well-placed surface (on the wrist phantom untrimmed is better for most
//!    bones, by up to 0.3°). The kept ones are weighted by their vertex area (one third of the incident
//!    faces) times a robust kernel (Tukey biweight by default, Huber, or none) of |r − m| with scale s =
//!    max(kernel_c · 1.4826 · median|r − m|, min_kernel_scale_mm), m = median r with `offset_invariant`
//!    (default), 0 otherwise. The linearised weighted least-squares problem
//!    Σ w (r + ((x − c)×n)·ω + n·δ − o)² over a rotation vector ω about the weighted centroid c, a
//!    translation δ and, with `offset_invariant`, a uniform normal offset o of the moving surface is a 7×7
//!    (else 6×6) system (Eigen). The offset is what two segmentations of one bone differ by when their
//!    thresholds differ (a uniform dilation, here by definition no motion): with it the fit registers shape
//!    instead of trading a rotation for a smaller mean distance (on the real lunate pair of the tests,
//!    dilated by 0.33 mm: 0.1° from the identity instead of 1.3°, 6.5° when also trimmed by 10%; on a
//!    synthetic bone dilated by 0.3 mm with a dent: 0.01° instead of 11°). ω is scaled by
//!    the RMS radius of the kept points so that all unknowns are in mm. The system is solved over its
//!    eigenvectors, and the directions whose eigenvalue is below `degenerate_ratio` × the largest are left
//!    alone: such a motion moves the surface along its normals by less than √ratio (3%) of its tangential
//!    motion — the rotations of a sphere, the spin of a cylinder — so the data cannot fix it and moving it
//!    would only make the iteration wander (constrained_dofs says how many remain). The update is the exact
//!    rotation exp([ω]×) about c plus δ, composed onto T, and T's rotation is re-orthonormalised (SVD).
//!    Converged when |ω| ≤ rotation_tolerance_rad and |δ| ≤ translation_tolerance_mm, or ("settled") when
//!    the last `settle_iterations` steps together (T_k against T_{k−settle_iterations}) moved no moving
//!    vertex by more than `settle_tolerance_mm`: on real data the discrete changes of closest faces, trimmed
//!    set and medians keep each step at 1e-5–1e-3 mm forever, an oscillation in place; a slow drift adds up
//!    over the window and is not taken for convergence. Point-to-plane ICP converges quadratically on
//!    zero-residual data: exact copies are recovered to ~1e-13 mm without a separate point-to-point polish.
//! 3. **Checks** at the final transform, over all moving vertices with their closest fixed points:
//!    inliers are the vertices with d ≤ min(inlier_distance_mm, max_correspondence_mm); inlier_fraction is
//!    their share of the moving surface area, rmse_mm the area-weighted RMS of their d. The registration is
//!    "ok" when it converged (if required), inlier_fraction ≥ min_inlier_fraction and rmse_mm ≤ max_rmse_mm;
//!    otherwise status is "failed: <every reason>" and ok is false (the transform is still reported). The
//!    checks catch missing overlap, a different shape and non-convergence; not a wrong pose that fits as
//!    well as the right one (a near-symmetric bone flipped by 180°), nor one fitted without robustness.
//!
//! Determinism: per-vertex queries run in parallel (TBB) into per-vertex slots; every sum, median and
//! selection is then done serially in vertex order, so results are bit-identical for any thread count.
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "osteomap/core/enum_names.h"
#include "osteomap/core/mesh_fwd.h"
#include "osteomap/core/volume.h"

namespace osteomap {

//! A proper rigid motion x ↦ rotation·x + translation (world mm → world mm).
struct RigidTransform {
  Mat3 rotation = Mat3::Identity();  //!< orthonormal, det +1
  Vec3 translation = Vec3::Zero();   //!< mm

  static RigidTransform identity() { return {}; }
  //! Rotation by angle_rad about the unit direction of `axis` (through the origin), then translation.
  static RigidTransform from_axis_angle(const Vec3& axis, double angle_rad,
                                        const Vec3& translation_mm = Vec3::Zero()) {
    RigidTransform t;
    t.rotation = Eigen::AngleAxisd(angle_rad, axis.normalized()).toRotationMatrix();
    t.translation = translation_mm;
    return t;
  }
  //! Rotation by angle_rad about the axis through `centre_mm`, then translation.
  static RigidTransform about_point(const Vec3& axis, double angle_rad, const Vec3& centre_mm,
                                    const Vec3& translation_mm = Vec3::Zero()) {
    RigidTransform t = from_axis_angle(axis, angle_rad);
    t.translation = centre_mm - t.rotation * centre_mm + translation_mm;
    return t;
  }

  Vec3 apply(const Vec3& p_mm) const { return rotation * p_mm + translation; }
  Vec3 operator()(const Vec3& p_mm) const { return apply(p_mm); }
  Vec3 apply_vector(const Vec3& v) const { return rotation * v; }  //!< directions, normals
  RigidTransform inverse() const {
    RigidTransform t;
    t.rotation = rotation.transpose();
    t.translation = -(t.rotation * translation);
    return t;
  }
  //! 4×4 homogeneous matrix.
  Mat4 matrix() const {
    Mat4 m = Mat4::Identity();
    m.topLeftCorner<3, 3>() = rotation;
    m.topRightCorner<3, 1>() = translation;
    return m;
  }
};

//! a ∘ b: apply b first, then a.
inline RigidTransform compose(const RigidTransform& a, const RigidTransform& b) {
  RigidTransform t;
  t.rotation = a.rotation * b.rotation;
  t.translation = a.rotation * b.translation + a.translation;
  return t;
}
inline RigidTransform operator*(const RigidTransform& a, const RigidTransform& b) {
  return compose(a, b);
}

//! Rotation angle of R in degrees, in [0, 180] (from the trace, refined by the skew part near 0 and 180°).
double rotation_angle_deg(const Mat3& r);
//! Angle in degrees of R_a·R_bᵀ: how far apart the rotations of two transforms are.
double rotation_angle_deg(const RigidTransform& a, const RigidTransform& b);

//! Displacement between where two transforms put the same points.
struct Displacement {
  double max_mm = 0.0;  //!< max_i |a(p_i) − b(p_i)|
  double rms_mm = 0.0;  //!< sqrt(mean_i |a(p_i) − b(p_i)|²)
};
//! \throw InvalidInput when points is empty.
Displacement displacement(const RigidTransform& a, const RigidTransform& b,
                          const std::vector<Vec3>& points_mm);
//! Over the vertices of a mesh. \throw InvalidInput when the mesh has no vertices.
Displacement displacement(const RigidTransform& a, const RigidTransform& b, const Mesh& mesh);

//! Applies t to every vertex of the mesh, and rotates `v:normal_out` when the mesh has it (nothing else).
void transform_mesh(Mesh& mesh, const RigidTransform& t);

//! How a registration ended (RigidRegistrationResult, IntensityRefinementResult).
enum class RegistrationStatus { Ok, Failed };
template <>
struct EnumNames<RegistrationStatus> {
  static constexpr const char* what = "registration status";
  static constexpr std::array<EnumName<RegistrationStatus>, 2> names{
      {{RegistrationStatus::Ok, "ok"}, {RegistrationStatus::Failed, "failed"}}};
};

enum class InitialAlignment {
  PrincipalAxes,  //!< candidates: `initial`, then the 4 principal-axis sign patterns; the best is kept
  Identity,       //!< start from the identity only
  Given,          //!< start from `initial` only
};
template <>
struct EnumNames<InitialAlignment> {
  static constexpr const char* what = "initial alignment";
  static constexpr std::array<EnumName<InitialAlignment>, 3> names{
      {{InitialAlignment::PrincipalAxes, "principal_axes"},
       {InitialAlignment::Identity, "identity"},
       {InitialAlignment::Given, "given"}}};
};

enum class RobustKernel { None, Huber, Tukey };
template <>
struct EnumNames<RobustKernel> {
  static constexpr const char* what = "robust kernel";
  static constexpr std::array<EnumName<RobustKernel>, 3> names{
      {{RobustKernel::None, "none"}, {RobustKernel::Huber, "huber"}, {RobustKernel::Tukey, "tukey"}}};
};

struct RigidRegistrationOptions {
  // --- start
  InitialAlignment initial_alignment = InitialAlignment::PrincipalAxes;  //!< see the file comment
  RigidTransform initial;         //!< start for Given, candidate 0 for PrincipalAxes (moving → fixed)
  int candidate_iterations = 10;  //!< ICP iterations per candidate before scoring (≥ 1)
  int candidate_vertices = 2000;  //!< moving vertices used to score candidates (strided subset, ≥ 10)
  double candidate_score_fraction = 0.8;  //!< score: RMS of this closest fraction of the distances (0, 1]
  // --- ICP
  int max_iterations = 100;                //!< ICP iterations on all vertices after the start (≥ 1)
  double rotation_tolerance_rad = 1e-7;    //!< converged when the last rotation step |ω| ≤ this ...
  double translation_tolerance_mm = 1e-6;  //!< ... and the last translation step |δ| ≤ this (mm)
  //! Also converged ("settled") when the last settle_iterations steps together moved no moving vertex by
  //! more than this (mm, ≥ 0; settle_iterations ≥ 1).
  double settle_tolerance_mm = 1e-3;
  int settle_iterations = 5;
  bool symmetric = false;        //!< also the fixed vertices against the moving surface (twice the cost)
  bool offset_invariant = true;  //!< fit a uniform normal offset too (a dilation is not a motion)
  double max_correspondence_mm = std::numeric_limits<double>::infinity();  //!< drop pairs farther apart (> 0)
  double trim_fraction = 1.0;  //!< per direction, keep this fraction of the vertices: the closest (0, 1]
  RobustKernel kernel = RobustKernel::Tukey;  //!< weights of the kept pairs by their point-to-plane residual
  double kernel_c = 4.685;            //!< kernel scale in robust sigmas (Tukey 4.685, Huber 1.345; > 0)
  double min_kernel_scale_mm = 1e-3;  //!< floor of the kernel scale, mm (> 0)
  double degenerate_ratio = 1e-3;     //!< motions with eigenvalue < this × the largest are not moved [0, 1)
  // --- checks (at the final transform)
  double inlier_distance_mm = 1.0;   //!< a moving vertex this close to the fixed surface (mm) is an inlier
  double min_inlier_fraction = 0.5;  //!< of the moving surface area, in [0, 1]
  double max_rmse_mm = 0.5;          //!< of the inliers (mm; meaningful below inlier_distance_mm)
  bool require_convergence = true;   //!< not converged within max_iterations → failed
  bool parallel = true;              //!< per-vertex queries in parallel (TBB); identical results either way
};

//! One initial alignment that was tried.
struct RegistrationCandidate {
  std::string name;  //!< "initial", "identity", "given", or "axes+++", "axes+--", "axes-+-", "axes--+" (S)
  RigidTransform start;    //!< the starting transform
  RigidTransform refined;  //!< after the candidate iterations
  int iterations = 0;      //!< candidate iterations run (fewer than candidate_iterations when converged)
  double score_mm = 0.0;   //!< the candidate score, mm (file comment; lower is better)
};

struct RigidRegistrationResult {
  RigidTransform transform;                                //!< moving world mm → fixed world mm
  RegistrationStatus status = RegistrationStatus::Failed;  //!< Ok: passed every check
  std::string
      reason;  //!< why, when Failed: "<reason>[; <reason>...]" (describe_outcome: "failed: <reasons>")
  bool ok() const { return status == RegistrationStatus::Ok; }
  bool converged = false;  //!< the last step was below both tolerances, or the iteration settled
  bool settled = false;    //!< converged by the settle criterion (µm-level oscillation of real data)
  int iterations = 0;      //!< ICP iterations on all vertices (after the candidate phase)
  double rmse_mm = std::numeric_limits<double>::quiet_NaN();  //!< area-weighted RMS distance of the inliers
  double inlier_fraction = 0.0;                               //!< inlier share of the moving surface area
  double mean_distance_mm = std::numeric_limits<double>::quiet_NaN();  //!< area-weighted mean d, all vertices
  double kernel_scale_mm = 0.0;  //!< robust kernel scale s of the last iteration
  double offset_mm = 0.0;  //!< fitted uniform offset o of the moving surface, mm (0 unless offset_invariant)
  double last_rotation_step_rad = 0.0;    //!< |ω| of the last iteration
  double last_translation_step_mm = 0.0;  //!< |δ| of the last iteration
  double last_motion_mm = 0.0;            //!< largest displacement of a moving vertex in the last iteration
  int constrained_dofs = 0;  //!< motions fixed by the data in the last iteration (6; 3 for a sphere)
  int candidate = 0;         //!< index of the winning candidate in `candidates`
  std::vector<RegistrationCandidate> candidates;  //!< in the order tried (one for Identity / Given)
};

//! Registers `moving` onto `fixed` (see the file comment).
//! \param moving  triangle mesh, world mm, ≥ 4 vertices, positive area (need not be closed)
//! \param fixed   triangle mesh, world mm, positive area (need not be closed)
//! \return the transform moving → fixed and its quality; a registration failing its checks has ok == false.
//! \throw InvalidInput on an empty mesh, a non-triangle face, non-finite coordinates, too few vertices or
//!        zero area, a non-rigid `initial`, or options out of range.
RigidRegistrationResult register_rigid(const Mesh& moving, const Mesh& fixed,
                                       const RigidRegistrationOptions& options = {});

//! Principal axes of a surface (area-weighted second moments of its triangles).
struct PrincipalAxes {
  Vec3 centroid_mm = Vec3::Zero();      //!< area centroid
  Mat3 axes = Mat3::Identity();         //!< columns: unit axes in increasing eigenvalue, right-handed
  Vec3 eigenvalues_mm2 = Vec3::Zero();  //!< increasing, mm²
  double area_mm2 = 0.0;
};
//! \throw InvalidInput on an empty mesh, a non-triangle face, non-finite coordinates or zero area.
PrincipalAxes principal_axes(const Mesh& mesh);

}  // namespace osteomap
