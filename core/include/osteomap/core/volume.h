#pragma once
//! \file volume.h
//! \brief Regular voxel grids with an exact index→world affine, and volumes of voxel values on them.
//!
//! World coordinates are scanner millimetres in the NIfTI RAS+ convention (+x toward the patient's Right,
//! +y Anterior, +z Superior, as nifti1.h states). Concretely: world = A · (i, j, k, 1)ᵀ with A the 4×4
//! affine read from the NIfTI header (sform preferred, qform otherwise), where (i, j, k) are 0-based voxel
//! indices along the array axes and voxel *centres* sit at integer indices. Oblique and permuted affines are
//! kept exactly; nothing is approximated by a diagonal.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/LU>
#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

namespace osteomap {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Mat4 = Eigen::Matrix4d;
using Index3 = std::array<std::int64_t, 3>;

//! \name The world → index guard
//! Every conversion of a continuous voxel index (Grid::to_index of a world point) to an integer goes through
//! these: a double beyond the int64 range (a vertex at 1e20 mm) or NaN converted with a plain cast is
//! undefined behaviour. Within ±kMaxIndex (2^40 voxels, beyond any grid: dims are at most 2^34 voxels in
//! total) integer index arithmetic cannot overflow; beyond it a point is far outside every grid.
//! @{
inline constexpr double kMaxIndex = 1099511627776.0;  // 2^40
//! True when c is finite and |c| ≤ kMaxIndex (false for NaN).
inline bool index_in_range(double c) {
  return std::abs(c) <= kMaxIndex;
}
inline bool index_in_range(const Eigen::Vector3d& c) {
  return index_in_range(c[0]) && index_in_range(c[1]) && index_in_range(c[2]);
}
//! floor(c) as an integer, saturated: below −kMaxIndex it is −2^40 − 1, above kMaxIndex (and for NaN)
//! 2^40 + 1, an index outside every grid, so the caller's contains() test rejects it.
inline std::int64_t floor_index(double c) {
  constexpr std::int64_t beyond = std::int64_t(1) << 40;
  if (index_in_range(c)) return std::int64_t(std::floor(c));
  return c < 0 ? -beyond - 1 : beyond + 1;
}
//! ceil(c) as an integer, saturated as floor_index.
inline std::int64_t ceil_index(double c) {
  constexpr std::int64_t beyond = std::int64_t(1) << 40;
  if (index_in_range(c)) return std::int64_t(std::ceil(c));
  return c < 0 ? -beyond - 1 : beyond + 1;
}
//! @}

//! A regular grid of nx × ny × nz voxels and its index→world affine (millimetres).
class Grid {
 public:
  Grid();  //!< empty grid (0 voxels), identity affine
  //! \param dims  voxel counts along array axes 0, 1, 2 (each ≥ 1)
  //! \param index_to_world  4×4 affine, world mm = A · (i, j, k, 1)ᵀ; its 3×3 part must be invertible
  //! \throw InvalidInput on non-positive or overflowing dims, a singular or non-finite affine
  Grid(const Index3& dims, const Mat4& index_to_world);
  //! Axis-aligned grid: spacing (mm) along each axis and the world position of voxel (0,0,0).
  static Grid axis_aligned(const Index3& dims, const Vec3& spacing_mm, const Vec3& origin_mm = Vec3::Zero());

  const Index3& dims() const { return dims_; }
  std::int64_t nx() const { return dims_[0]; }
  std::int64_t ny() const { return dims_[1]; }
  std::int64_t nz() const { return dims_[2]; }
  std::int64_t size() const { return dims_[0] * dims_[1] * dims_[2]; }
  const Mat4& index_to_world() const { return a_; }
  const Mat4& world_to_index() const { return a_inv_; }
  //! Linear part of the affine (columns = world step of one voxel along each array axis, mm).
  Mat3 linear() const { return a_.topLeftCorner<3, 3>(); }
  //! Voxel spacing along each array axis, mm (norms of the affine's columns).
  Vec3 spacing() const;

  //! World position (mm) of continuous index (i, j, k); voxel centres are at integers.
  Vec3 to_world(const Vec3& ijk) const { return a_.topLeftCorner<3, 3>() * ijk + a_.topRightCorner<3, 1>(); }
  Vec3 to_world(std::int64_t i, std::int64_t j, std::int64_t k) const {
    return to_world(Vec3(double(i), double(j), double(k)));
  }
  //! Continuous index of world point p (mm).
  Vec3 to_index(const Vec3& p) const {
    return a_inv_.topLeftCorner<3, 3>() * p + a_inv_.topRightCorner<3, 1>();
  }
  //! Nearest voxel index of world point p; may be outside the grid (check with contains()). Saturated by
  //! floor_index: a point beyond the index range (or NaN) gives an index outside every grid.
  Index3 nearest_voxel(const Vec3& p) const;
  bool contains(std::int64_t i, std::int64_t j, std::int64_t k) const {
    return i >= 0 && j >= 0 && k >= 0 && i < dims_[0] && j < dims_[1] && k < dims_[2];
  }
  std::int64_t linear_index(std::int64_t i, std::int64_t j, std::int64_t k) const {
    return i + dims_[0] * (j + dims_[1] * k);
  }
  Index3 index3(std::int64_t linear) const;
  //! World-space axis-aligned bounds (mm) of the voxel *centres*: {min, max}.
  std::array<Vec3, 2> world_bounds() const;
  //! True when dims are equal and every affine entry differs by at most tol_mm (translation) /
  //! tol_mm per voxel (linear part).
  bool same_as(const Grid& other, double tol_mm = 1e-3) const;
  //! One-line human description of how two grids differ ("dims 122×101×112 vs 122×101×30; ...").
  std::string describe_difference(const Grid& other, double tol_mm = 1e-3) const;
  //! Sub-grid of the voxels [lo, hi) (index box), with the affine shifted accordingly.
  Grid crop(const Index3& lo, const Index3& hi) const;
  //! Volume of one voxel, mm³ (|det| of the linear part).
  double voxel_volume() const;
  //! "122×101×112".
  std::string dims_string() const;

 private:
  Index3 dims_;
  Mat4 a_;
  Mat4 a_inv_;
};

//! Voxel values on a grid, stored x-fastest (linear index i + nx·(j + ny·k)), as in NIfTI.
template <class T>
struct Volume {
  Grid grid;
  std::vector<T> data;

  Volume() = default;
  explicit Volume(const Grid& g, T fill = T{}) : grid(g), data(std::size_t(g.size()), fill) {}
  T& at(std::int64_t i, std::int64_t j, std::int64_t k) {
    return data[std::size_t(grid.linear_index(i, j, k))];
  }
  const T& at(std::int64_t i, std::int64_t j, std::int64_t k) const {
    return data[std::size_t(grid.linear_index(i, j, k))];
  }
};

//! Grey levels (CT in HU after scl_slope/scl_inter, or MRI intensities).
using ImageVolume = Volume<float>;
//! Integer labels, 0 = background.
using LabelVolume = Volume<std::int32_t>;

//! Copy of the voxels [lo, hi) of a volume, with the cropped grid.
template <class T>
Volume<T> crop(const Volume<T>& v, const Index3& lo, const Index3& hi) {
  Volume<T> out(v.grid.crop(lo, hi));
  for (std::int64_t k = lo[2]; k < hi[2]; ++k)
    for (std::int64_t j = lo[1]; j < hi[1]; ++j)
      for (std::int64_t i = lo[0]; i < hi[0]; ++i) out.at(i - lo[0], j - lo[1], k - lo[2]) = v.at(i, j, k);
  return out;
}

}  // namespace osteomap
