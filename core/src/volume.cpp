#include "osteomap/core/volume.h"

#include <Eigen/LU>
#include <cmath>
#include <limits>
#include <sstream>

#include "osteomap/core/errors.h"

namespace osteomap {

namespace {
// Largest voxel count we accept: 2^34 (16 Gi voxels) keeps every byte count within 64 bits for any
// datatype and rejects headers whose dimensions are absurd before anything is allocated.
constexpr std::int64_t kMaxVoxels = std::int64_t(1) << 34;

std::string vec_str(const Vec3& v) {
  std::ostringstream s;
  s << "(" << v[0] << ", " << v[1] << ", " << v[2] << ")";
  return s.str();
}
}  // namespace

Grid::Grid() : dims_{0, 0, 0}, a_(Mat4::Identity()), a_inv_(Mat4::Identity()) {}

Grid::Grid(const Index3& dims, const Mat4& index_to_world) : dims_(dims), a_(index_to_world) {
  std::int64_t n = 1;
  for (int d = 0; d < 3; ++d) {
    if (dims[d] < 1)
      throw InvalidInput("grid dimension " + std::to_string(d) + " is " + std::to_string(dims[d]));
    if (n > kMaxVoxels / dims[d])
      throw InvalidInput("grid " + dims_string() + " is too large (over 2^34 voxels)");
    n *= dims[d];
  }
  if (!a_.allFinite()) throw InvalidInput("grid affine has non-finite entries");
  const Mat3 l = a_.topLeftCorner<3, 3>();
  const Vec3 sp(l.col(0).norm(), l.col(1).norm(), l.col(2).norm());
  for (int d = 0; d < 3; ++d)
    if (!(sp[d] > 1e-9)) throw InvalidInput("grid spacing along axis " + std::to_string(d) + " is zero");
  const double det = l.determinant();
  if (!(std::abs(det) > 1e-12 * sp.prod())) throw InvalidInput("grid affine is singular");
  a_(3, 0) = a_(3, 1) = a_(3, 2) = 0.0;
  a_(3, 3) = 1.0;
  a_inv_ = Mat4::Identity();
  const Mat3 li = l.inverse();
  a_inv_.topLeftCorner<3, 3>() = li;
  a_inv_.topRightCorner<3, 1>() = -li * a_.topRightCorner<3, 1>();
}

Grid Grid::axis_aligned(const Index3& dims, const Vec3& spacing_mm, const Vec3& origin_mm) {
  Mat4 a = Mat4::Identity();
  a(0, 0) = spacing_mm[0];
  a(1, 1) = spacing_mm[1];
  a(2, 2) = spacing_mm[2];
  a.topRightCorner<3, 1>() = origin_mm;
  return Grid(dims, a);
}

Vec3 Grid::spacing() const {
  const Mat3 l = linear();
  return Vec3(l.col(0).norm(), l.col(1).norm(), l.col(2).norm());
}

Index3 Grid::nearest_voxel(const Vec3& p) const {
  const Vec3 c = to_index(p);
  return {floor_index(c[0] + 0.5), floor_index(c[1] + 0.5), floor_index(c[2] + 0.5)};
}

Index3 Grid::index3(std::int64_t linear) const {
  const std::int64_t i = linear % dims_[0];
  const std::int64_t r = linear / dims_[0];
  return {i, r % dims_[1], r / dims_[1]};
}

std::array<Vec3, 2> Grid::world_bounds() const {
  Vec3 lo = Vec3::Constant(std::numeric_limits<double>::infinity());
  Vec3 hi = -lo;
  for (int c = 0; c < 8; ++c) {
    const Vec3 w = to_world((c & 1) ? nx() - 1 : 0, (c & 2) ? ny() - 1 : 0, (c & 4) ? nz() - 1 : 0);
    lo = lo.cwiseMin(w);
    hi = hi.cwiseMax(w);
  }
  return {lo, hi};
}

bool Grid::same_as(const Grid& o, double tol_mm) const {
  return describe_difference(o, tol_mm).empty();
}

std::string Grid::describe_difference(const Grid& o, double tol_mm) const {
  std::ostringstream s;
  if (dims_ != o.dims_) s << "dimensions " << dims_string() << " vs " << o.dims_string();
  // Compare the world positions of the eight corner voxel centres of this grid under both affines: this
  // measures the difference in mm where it matters, for rotations and spacings alike.
  double worst = 0.0;
  for (int c = 0; c < 8; ++c) {
    const Vec3 ijk((c & 1) ? double(nx() - 1) : 0.0, (c & 2) ? double(ny() - 1) : 0.0,
                   (c & 4) ? double(nz() - 1) : 0.0);
    worst = std::max(worst, (to_world(ijk) - o.to_world(ijk)).norm());
  }
  if (worst > tol_mm) {
    if (s.tellp() > 0) s << "; ";
    s << "affines differ by up to " << worst << " mm over the grid (spacing " << vec_str(spacing()) << " vs "
      << vec_str(o.spacing()) << " mm, origin " << vec_str(to_world(0, 0, 0)) << " vs "
      << vec_str(o.to_world(0, 0, 0)) << " mm)";
  }
  return s.str();
}

Grid Grid::crop(const Index3& lo, const Index3& hi) const {
  Mat4 a = a_;
  a.topRightCorner<3, 1>() = to_world(Vec3(double(lo[0]), double(lo[1]), double(lo[2])));
  return Grid({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]}, a);
}

double Grid::voxel_volume() const {
  return std::abs(linear().determinant());
}

std::string Grid::dims_string() const {
  return std::to_string(dims_[0]) + "x" + std::to_string(dims_[1]) + "x" + std::to_string(dims_[2]);
}

}  // namespace osteomap
