#pragma once
//! \file inside.h
//! \brief Inside/outside classification of voxel centres (and arbitrary points) against a triangle mesh in
//! world millimetres.
//!
//! Three methods:
//! - **Exact** (closed meshes): ray parity along array axis k of the grid. The mesh is expressed in
//!   continuous voxel indices (u = A⁻¹·p); each row (i, j) of voxel centres is one ray, crossed by the
//!   triangles whose projection on the (i, j) plane contains the row under a symbolic perturbation (the
//!   row is moved by (ε, ε²), Simulation of Simplicity), so a ray through a vertex or along an edge is
//!   counted exactly once per sheet; crossing depths near a voxel centre are compared with the exact
//!   orientation predicate. Marching-cubes vertices lie on grid lines, so these degeneracies are the
//!   common case. The cost is O(triangles + crossings) to build and O(log crossings per row) per query:
//!   only the rows the mesh covers are stored. A voxel centre lying exactly on the surface is Boundary.
//!   Exactness is with respect to the vertices in index coordinates; it agrees with
//!   CGAL::Side_of_triangle_mesh at the world voxel centres except, possibly, for points within ~1e-12 mm
//!   of the surface, where rounding of the affine itself can decide.
//! - **Winding** (any mesh, open or self-intersecting): the generalised winding number
//!   w(q) = Σ_f Ω_f(q) / 4π (Jacobson et al. 2013), thresholded at ½, accelerated with a bounding volume
//!   hierarchy whose far clusters use their dipole expansion (Barill et al. 2018) and whose near field is
//!   summed exactly.
//! - **Auto**: Exact when the mesh is a closed 2-manifold triangle mesh without self-intersections,
//!   Winding otherwise; reason() says which and why. CGAL's self-intersection test compares every pair of
//!   faces that share a vertex, which is quadratic in the valence: when Σ_v C(valence(v), 2) exceeds
//!   self_intersection_pair_budget(faces) the test is skipped and Winding is used (the reason says so).
//!
//! Orientation: the signed volume of the faces is computed for every method; when it is negative (an
//! inside-out mesh, whose winding number is −1 inside) inverted() is true, the winding numbers are negated
//! (so Winding still finds the inside), and reason() says so. Exact ray parity does not depend on the
//! orientation.
//!
//! Index guard: every vertex must map to a continuous voxel index within ±kMaxIndex (volume.h), else the
//! constructor throws InvalidInput naming the vertex; no double is converted to an integer beyond that.
//! `CGAL::Side_of_triangle_mesh` (AABB tree) is exposed for arbitrary points of closed meshes.
#include <cstdint>
#include <memory>
#include <string>

#include "osteomap/core/enum_names.h"
#include "osteomap/core/mesh_fwd.h"
#include "osteomap/core/volume.h"

namespace osteomap {

enum class VoxelSide : std::uint8_t { Outside = 0, Inside = 1, Boundary = 2 };
//! None: no inside test was run (reported by map_texture when no criterion needs one).
enum class InsideMethod { Auto, Exact, Winding, None };
template <>
struct EnumNames<InsideMethod> {
  static constexpr const char* what = "inside method";
  static constexpr std::array<EnumName<InsideMethod>, 4> names{{{InsideMethod::Auto, "auto"},
                                                                {InsideMethod::Exact, "exact"},
                                                                {InsideMethod::Winding, "winding"},
                                                                {InsideMethod::None, "none"}}};
};
//! "auto", "exact", "winding" → InsideMethod ("none" is a report, not a choice). \throw InvalidOption.
InsideMethod parse_inside_method(const std::string& s);

struct InsideOptions {
  InsideMethod method = InsideMethod::Auto;  //!< see the file comment
  double winding_threshold = 0.5;            //!< inside when w ≥ threshold (Winding)
  double winding_accuracy = 2.0;             //!< β: a cluster of radius r is expanded beyond β·r (Winding)
  bool check_self_intersections = true;      //!< Auto: also test self-intersections (costly on big meshes)
};

//! Classifies the voxel centres of `grid` against a mesh. Holds the acceleration structures; const
//! queries are thread-safe.
class VoxelClassifier {
 public:
  //! \throw TopologyError for Exact on a mesh that is not closed (naming the border-edge count) or not
  //!        triangulated; InvalidInput on an empty mesh or non-finite coordinates.
  VoxelClassifier(const Mesh& mesh, const Grid& grid, const InsideOptions& options = {});
  ~VoxelClassifier();
  VoxelClassifier(VoxelClassifier&&) noexcept;
  VoxelClassifier& operator=(VoxelClassifier&&) noexcept;

  //! Side of the voxel centre (i, j, k); indices may lie outside the grid (the point is still defined).
  VoxelSide side(std::int64_t i, std::int64_t j, std::int64_t k) const;
  //! Winding number at voxel centre (i, j, k) (computed for any method; exact sum near, dipoles far).
  double winding_number(std::int64_t i, std::int64_t j, std::int64_t k) const;
  //! Classification of every voxel centre of the index box [lo, hi) (x fastest), in parallel.
  Volume<std::uint8_t> classify_box(const Index3& lo, const Index3& hi) const;
  //! The same in the scan order, the fastest layout: out[(k − lo_k) + n_k·((i − lo_i) + n_i·(j − lo_j))],
  //! k fastest (rows along array axis k). `out` holds (hi − lo) voxels.
  void classify_rows(const Index3& lo, const Index3& hi, std::uint8_t* out) const;

  InsideMethod method() const;        //!< Exact or Winding (never Auto)
  const std::string& reason() const;  //!< why this method (for Auto), e.g. "closed, no self-intersections"
  //! True when the faces point inward (signed volume < 0); winding numbers are then negated.
  bool inverted() const;
  //! Signed volume of the faces, mm³ (closed mesh: the enclosed volume, negative when inside-out; open mesh:
  //! about the area centroid of the surface).
  double signed_volume_mm3() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

//! Largest Σ_v C(valence(v), 2) for which the self-intersection test is run (Auto, and check_mesh): 32 per
//! face plus 10^6 — about four times what a marching-cubes mesh has, so that test stays near-linear.
std::int64_t self_intersection_pair_budget(std::int64_t faces);

//! Unsigned distance (mm) from world points to the faces of a mesh: a CGAL AABB tree over a copy of its
//! triangles (the mesh may change or go afterwards), distance queries accelerated. Any mesh (open,
//! non-manifold, either orientation); const queries are thread-safe.
class SurfaceDistance {
 public:
  explicit SurfaceDistance(const Mesh& mesh);  //!< \throw InvalidInput on a mesh without faces
  ~SurfaceDistance();
  double operator()(const Vec3& p_mm) const;  //!< distance to the nearest point of any face, mm

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

//! Generalised winding numbers at arbitrary world points (mm) of any triangle mesh (open, non-manifold,
//! self-intersecting): the tree of the Winding method (exact sum near a point, dipoles beyond β·r). Not
//! negated for orientation: a closed inside-out mesh gives −1 inside. Const queries are thread-safe.
class PointWinding {
 public:
  //! \param accuracy  β ≥ 1 (InsideOptions::winding_accuracy)
  //! \throw InvalidInput on a mesh without faces, non-finite coordinates, or β < 1.
  explicit PointWinding(const Mesh& mesh, double accuracy = 2.0);
  ~PointWinding();
  double operator()(const Vec3& p_mm) const;  //!< w(p): 1 inside a closed outward mesh, 0 outside

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

//! CGAL::Side_of_triangle_mesh for arbitrary world points (mm) of a closed mesh.
class PointSide {
 public:
  explicit PointSide(const Mesh& mesh);  //!< \throw TopologyError when the mesh is not closed
  ~PointSide();
  VoxelSide operator()(const Vec3& p_mm) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace osteomap
