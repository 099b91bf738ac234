// Texture change between two registered exams: the baseline bone's voxels along each follow-up vertex's
// normal, both images smoothed, compared sample by sample (texture_change.h).
#include "osteomap/algorithms/texture_change.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "internal/loops.h"
#include "internal/smoothed_crop.h"
#include "internal/vertex_normals.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"

namespace osteomap {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

struct IndexBox {
  Index3 lo{0, 0, 0}, hi{0, 0, 0};  // [lo, hi), clamped to the grid
};

//! The voxels nearest to every point within reach_mm of `points` (world mm), plus one voxel, on grid g.
IndexBox index_box(const Grid& g, const std::vector<Vec3>& points, double reach_mm) {
  const Mat3 inv = g.linear().inverse();
  Vec3 lo = Vec3::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  for (const Vec3& p : points) {
    const Vec3 u = g.to_index(p);
    lo = lo.cwiseMin(u);
    hi = hi.cwiseMax(u);
  }
  IndexBox b;
  for (int a = 0; a < 3; ++a) {
    const double grow = reach_mm * inv.row(a).norm() + 1.0;
    const std::int64_t n = g.dims()[std::size_t(a)];
    b.lo[a] = std::clamp<std::int64_t>(std::int64_t(std::floor(lo[a] - grow)), 0, n - 1);
    b.hi[a] = std::clamp<std::int64_t>(std::int64_t(std::ceil(hi[a] + grow)) + 1, b.lo[a] + 1, n);
  }
  return b;
}

//! One exam's mask over a box: whether the voxel nearest to a point belongs to `label`, and whether a voxel
//! of another bone has its centre within the margin of it.
class MaskNear {
 public:
  MaskNear(const LabelVolume& labels, int label, const IndexBox& box, double margin_mm)
      : labels_(labels), label_(label), box_(box) {
    const Grid& g = labels.grid;
    const Mat3 lin = g.linear(), inv = lin.inverse();
    std::int64_t w[3];  // the margin's ball fits in ±w voxels along each axis
    for (int a = 0; a < 3; ++a) w[a] = std::int64_t(std::floor(margin_mm * inv.row(a).norm() + 1e-9));
    std::vector<Index3> ball;
    for (std::int64_t dk = -w[2]; dk <= w[2]; ++dk)
      for (std::int64_t dj = -w[1]; dj <= w[1]; ++dj)
        for (std::int64_t di = -w[0]; di <= w[0]; ++di)
          if ((lin * Vec3(double(di), double(dj), double(dk))).norm() <= margin_mm + 1e-9)
            ball.push_back({di, dj, dk});
    for (int a = 0; a < 3; ++a) n_[a] = box.hi[a] - box.lo[a];
    near_.assign(std::size_t(n_[0] * n_[1] * n_[2]), 0);
    // Every voxel of another bone in the box grown by the margin marks the box voxels within the margin.
    for (std::int64_t k = std::max<std::int64_t>(0, box.lo[2] - w[2]); k < std::min(g.nz(), box.hi[2] + w[2]);
         ++k)
      for (std::int64_t j = std::max<std::int64_t>(0, box.lo[1] - w[1]);
           j < std::min(g.ny(), box.hi[1] + w[1]); ++j)
        for (std::int64_t i = std::max<std::int64_t>(0, box.lo[0] - w[0]);
             i < std::min(g.nx(), box.hi[0] + w[0]); ++i) {
          const std::int32_t l = labels.at(i, j, k);
          if (l == 0 || l == label_) continue;
          for (const Index3& d : ball) {
            const std::int64_t a = i + d[0] - box.lo[0], b = j + d[1] - box.lo[1], c = k + d[2] - box.lo[2];
            if (a >= 0 && b >= 0 && c >= 0 && a < n_[0] && b < n_[1] && c < n_[2])
              near_[std::size_t(a + n_[0] * (b + n_[1] * c))] = 1;
          }
        }
  }
  //! Voxel nearest to p (world mm): 1 = within the box and near another bone, 0 = in the box and not, −1 =
  //! outside.
  int near_other(const Index3& v) const {
    const std::int64_t a = v[0] - box_.lo[0], b = v[1] - box_.lo[1], c = v[2] - box_.lo[2];
    if (a < 0 || b < 0 || c < 0 || a >= n_[0] || b >= n_[1] || c >= n_[2]) return -1;
    return near_[std::size_t(a + n_[0] * (b + n_[1] * c))];
  }
  bool is_bone(const Index3& v) const {
    return labels_.grid.contains(v[0], v[1], v[2]) && labels_.at(v[0], v[1], v[2]) == label_;
  }
  const Grid& grid() const { return labels_.grid; }

 private:
  const LabelVolume& labels_;
  int label_;
  IndexBox box_;
  std::int64_t n_[3] = {0, 0, 0};
  std::vector<std::uint8_t> near_;
};

void check(const TextureChangeOptions& o) {
  const bool ok = std::isfinite(o.depth_min_mm) && std::isfinite(o.depth_max_mm) &&
                  o.depth_min_mm <= o.depth_max_mm && std::isfinite(o.step_mm) && o.step_mm > 0 &&
                  o.smoothing_sigma_vox >= 0 && o.smoothing_sigma_vox <= 4 &&
                  std::isfinite(o.other_bone_margin_mm) && o.other_bone_margin_mm >= 0 &&
                  o.min_samples >= 1 && std::isfinite(o.followup_scale) && std::isfinite(o.followup_offset);
  if (!ok)
    throw InvalidInput(
        "texture_change: needs finite depths with depth_min_mm <= depth_max_mm, step_mm > 0, smoothing in "
        "[0, 4] "
        "voxels, other_bone_margin_mm >= 0, min_samples >= 1 and a finite follow-up map");
}

}  // namespace

TextureChangeResult texture_change(const Mesh& followup, int label,
                                   const RigidTransform& baseline_to_followup,
                                   const ImageVolume& baseline_image, const LabelVolume& baseline_labels,
                                   const ImageVolume& followup_image, const LabelVolume& followup_labels,
                                   const TextureChangeOptions& o) {
  check(o);
  const std::string what = "texture_change: label " + std::to_string(label);
  if (followup.number_of_faces() == 0) throw InvalidInput(what + ": follow-up mesh has no faces");
  if (!baseline_image.grid.same_as(baseline_labels.grid))
    throw InvalidInput(what + ": baseline image and mask are on different grids: " +
                       baseline_image.grid.describe_difference(baseline_labels.grid));
  if (!followup_image.grid.same_as(followup_labels.grid))
    throw InvalidInput(what + ": follow-up image and mask are on different grids: " +
                       followup_image.grid.describe_difference(followup_labels.grid));

  std::vector<double> depths;
  const int steps = int(std::ceil((o.depth_max_mm - o.depth_min_mm) / o.step_mm - 1e-9));
  for (int s = 0; s <= steps; ++s) depths.push_back(std::min(o.depth_min_mm + s * o.step_mm, o.depth_max_mm));

  const std::vector<Vec3> normals = internal::vertex_normals(followup);
  const RigidTransform back = baseline_to_followup.inverse();
  std::vector<VertexIndex> verts(followup.vertices().begin(), followup.vertices().end());
  std::vector<Vec3> pf, pb;
  pf.reserve(verts.size());
  pb.reserve(verts.size());
  for (VertexIndex v : verts) {
    const auto& q = followup.point(v);
    pf.emplace_back(q.x(), q.y(), q.z());
    if (!pf.back().allFinite())
      throw InvalidInput(what + ": vertex " + std::to_string(std::size_t(v)) + " has non-finite coordinates");
    pb.push_back(back.apply(pf.back()));
  }
  const double reach = std::max(std::abs(o.depth_min_mm), std::abs(o.depth_max_mm));
  const IndexBox fbox = index_box(followup_image.grid, pf, reach),
                 bbox = index_box(baseline_image.grid, pb, reach);
  const MaskNear fmask(followup_labels, label, fbox, o.other_bone_margin_mm);
  const MaskNear bmask(baseline_labels, label, bbox, o.other_bone_margin_mm);
  const Vec3 sigma = Vec3::Constant(o.smoothing_sigma_vox);
  const internal::Crop fcrop = internal::smoothed_crop(followup_image, fbox.lo, fbox.hi, sigma, o.parallel);
  const internal::Crop bcrop = internal::smoothed_crop(baseline_image, bbox.lo, bbox.hi, sigma, o.parallel);

  TextureChangeResult r;
  r.profile_samples = int(depths.size());
  const std::size_t nv = followup.num_vertices();
  r.change.assign(nv, kNaN);
  r.mean.assign(nv, kNaN);
  r.samples.assign(nv, 0);
  internal::for_each_index(verts.size(), o.parallel, [&](std::size_t i) {
    const std::size_t v = std::size_t(verts[i]);
    const Vec3& n = normals[v];
    if (n.squaredNorm() == 0) return;
    double sum = 0, sum2 = 0;
    int cnt = 0;
    for (double t : depths) {
      const Vec3 q = pf[i] + t * n;
      const Vec3 qb = back.apply(q);
      const Index3 vb = bmask.grid().nearest_voxel(qb), vf = fmask.grid().nearest_voxel(q);
      if (!bmask.is_bone(vb) || bmask.near_other(vb) != 0 || fmask.near_other(vf) != 0) continue;
      const double f = internal::trilinear(fcrop, followup_image.grid.to_index(q));
      const double b = internal::trilinear(bcrop, baseline_image.grid.to_index(qb));
      if (std::isnan(f) || std::isnan(b)) continue;
      const double d = b - (o.followup_scale * f + o.followup_offset);
      sum += d;
      sum2 += d * d;
      ++cnt;
    }
    r.samples[v] = cnt;
    if (cnt < o.min_samples) return;
    r.change[v] = std::sqrt(sum2);
    r.mean[v] = sum / cnt;
  });
  for (VertexIndex v : verts) r.missing += std::isnan(r.change[std::size_t(v)]) ? 1 : 0;
  return r;
}

}  // namespace osteomap
