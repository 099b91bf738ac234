// Intensity refinement on real anatomy and texture (../shared/data, skipped when absent): the
// TotalSegmentator example CT converted from DICOM (512×512×20, 0.977×0.977×2 mm, LAS) and its mask, T12
// (label 32). A "follow-up" is made by moving the exam by a known rigid motion: the CT resampled at T⁻¹(x)
// (trilinear, which smooths it a little, as a second scan would), the mask by nearest neighbour. From a start
// off the truth by 0.8° and 0.35 mm, the refinement must return to the truth. Oracle: the motion applied.
// OSTEOMAP_REALDATA_REPORT=1 prints the figures.
#include <algorithm>
#include <cmath>
#include <cstdio>

#include "osteomap/algorithms/register_intensity.h"
#include "osteomap/io/nifti.h"
#include "support.h"

using namespace osteomap;
using osteomap::test::report_enabled;
using osteomap::test::shared_file;

namespace {

double trilinear(const ImageVolume& v, const Vec3& q) {
  const auto& d = v.grid.dims();
  const Vec3 f(std::floor(q.x()), std::floor(q.y()), std::floor(q.z()));
  double s = 0;
  for (int c = 0; c < 8; ++c) {
    const std::int64_t i = std::clamp<std::int64_t>(std::int64_t(f.x()) + (c & 1), 0, d[0] - 1);
    const std::int64_t j = std::clamp<std::int64_t>(std::int64_t(f.y()) + ((c >> 1) & 1), 0, d[1] - 1);
    const std::int64_t k = std::clamp<std::int64_t>(std::int64_t(f.z()) + ((c >> 2) & 1), 0, d[2] - 1);
    const double wx = c & 1 ? q.x() - f.x() : 1 - (q.x() - f.x());
    const double wy = (c >> 1) & 1 ? q.y() - f.y() : 1 - (q.y() - f.y());
    const double wz = (c >> 2) & 1 ? q.z() - f.z() : 1 - (q.z() - f.z());
    s += wx * wy * wz * double(v.at(i, j, k));
  }
  return s;
}

}  // namespace

TEST_CASE("intensity refinement on a real CT vertebra moved by a known motion",
          "[realdata][register_intensity]") {
  const std::string ct = shared_file("totalsegmentator/example_ct_dicom_converted.nii.gz");
  const std::string seg = shared_file("totalsegmentator/example_seg_dicom.nii.gz");
  if (ct.empty() || seg.empty()) return;
  ImageVolume base = io::read_image(ct);
  const LabelVolume base_lab = io::read_labels(seg);
  REQUIRE(base.grid.same_as(base_lab.grid));
  for (float& v : base.data) v = std::clamp((v + 200.f) / 1400.f, 0.f, 1.f);  // bone window → [0, 1]

  const int t12 = 32;
  Vec3 c = Vec3::Zero();
  std::int64_t count = 0;
  for (std::int64_t k = 0; k < base.grid.dims()[2]; ++k)
    for (std::int64_t j = 0; j < base.grid.dims()[1]; ++j)
      for (std::int64_t i = 0; i < base.grid.dims()[0]; ++i)
        if (base_lab.at(i, j, k) == t12) {
          c += base.grid.to_world(i, j, k);
          ++count;
        }
  REQUIRE(count > 1000);
  c /= double(count);
  const RigidTransform truth =
      RigidTransform::about_point(Vec3(0.4, -1, 0.7), 1.5 * M_PI / 180, c, Vec3(0.8, -0.5, 0.6));
  const RigidTransform inv = truth.inverse();
  ImageVolume fu(base.grid, 0.f);
  LabelVolume fu_lab(base.grid, 0);
  for (std::int64_t k = 0; k < base.grid.dims()[2]; ++k)
    for (std::int64_t j = 0; j < base.grid.dims()[1]; ++j)
      for (std::int64_t i = 0; i < base.grid.dims()[0]; ++i) {
        const Vec3 q = base.grid.to_index(inv.apply(base.grid.to_world(i, j, k)));
        fu.at(i, j, k) = float(trilinear(base, q));
        const Index3 n = base.grid.nearest_voxel(inv.apply(base.grid.to_world(i, j, k)));
        if (base.grid.contains(n[0], n[1], n[2])) fu_lab.at(i, j, k) = base_lab.at(n[0], n[1], n[2]);
      }
  const RigidTransform start = compose(RigidTransform::about_point(Vec3(1, 0.2, -0.5), 0.8 * M_PI / 180,
                                                                   truth.apply(c), Vec3(-0.2, 0.25, 0.15)),
                                       truth);
  const auto r = refine_rigid_intensity(base, base_lab, fu, fu_lab, t12, start);
  // The error over the vertebra: its voxels' largest displacement.
  double err = 0, err0 = 0;
  for (std::int64_t k = 0; k < base.grid.dims()[2]; ++k)
    for (std::int64_t j = 0; j < base.grid.dims()[1]; ++j)
      for (std::int64_t i = 0; i < base.grid.dims()[0]; ++i)
        if (base_lab.at(i, j, k) == t12) {
          const Vec3 p = base.grid.to_world(i, j, k);
          err = std::max(err, (r.transform.apply(p) - truth.apply(p)).norm());
          err0 = std::max(err0, (start.apply(p) - truth.apply(p)).norm());
        }
  const double angle = rotation_angle_deg(r.transform, truth);
  if (report_enabled())
    std::printf(
        "real CT T12 (%lld voxels): %s, %d iterations; start %.3f mm, %.3f deg; refined %.4f mm, %.4f deg\n",
        static_cast<long long>(count), describe_outcome(r.status, r.reason).c_str(), r.iterations, err0,
        rotation_angle_deg(start, truth), err, angle);
  INFO(describe_outcome(r.status, r.reason) << ": " << r.iterations << " iterations, error " << err << " mm, "
                                            << angle << " deg (start " << err0 << " mm)");
  REQUIRE(r.ok());
  CHECK(err0 > 0.3);
  CHECK(err < 0.1);
  CHECK(angle < 0.2);
}
