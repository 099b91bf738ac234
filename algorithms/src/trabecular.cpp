// Trabecular density of a vertebral body: the body region of the canal method, eroded away from its walls
// and endplates on the vertebra's frame grid (trabecular.h). No CGAL here.
#include "osteomap/algorithms/trabecular.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "internal/vertebra_frame.h"
#include "osteomap/algorithms/body_centroid.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/statistics.h"

namespace osteomap {

const char* reason(TrabecularStatus s) {
  return enum_reason(s);
}

TrabecularStatus parse_trabecular_status(const std::string& name) {
  return parse_enum<TrabecularStatus>(name);
}

TrabecularResult trabecular_density(const ImageVolume& image, const LabelVolume& labels, int label,
                                    const Vec3& centroid_mm, const TrabecularOptions& o) {
  const std::string who = "trabecular density: label " + std::to_string(label) + ": ";
  if (!image.grid.same_as(labels.grid))
    throw InvalidInput(who + "the image and the mask are on different grids: " +
                       image.grid.describe_difference(labels.grid));
  if (!(o.cortex_margin_mm > 0.0) || !std::isfinite(o.cortex_margin_mm))
    throw InvalidInput(who + "cortex_margin_mm must be finite and > 0");
  if (!(o.endplate_margin_mm > 0.0) || !std::isfinite(o.endplate_margin_mm))
    throw InvalidInput(who + "endplate_margin_mm must be finite and > 0");
  if (o.min_voxels < 1) throw InvalidInput(who + "min_voxels must be >= 1");

  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  TrabecularResult r;
  r.mean = r.median = r.std = r.p5 = r.p95 = kNaN;
  r.roi_centre_mm = Vec3::Constant(kNaN);
  const VertebraRegionVoxels vox = vertebra_region_voxels(labels, label, centroid_mm, o.regions);
  r.regions_status = vox.status;
  if (vox.status == VertebraRegionsStatus::NoAxis) {
    r.status = TrabecularStatus::NoFrame;
    return r;
  }
  const bool from_regions = vox.status == VertebraRegionsStatus::Ok;
  r.status = from_regions ? TrabecularStatus::Ok : TrabecularStatus::ThickBodyOnly;

  // Body voxels of the crop.
  const Grid& cg = vox.grid;
  const Index3 cd = cg.dims();
  const std::size_t nvox = std::size_t(cg.size());
  std::vector<std::uint8_t> body(nvox, 0);
  const auto& L = vox.landmarks;
  Vec3 fmin = Vec3::Constant(std::numeric_limits<double>::infinity()), fmax = -fmin;
  std::int64_t body_label_voxels = 0;
  for (std::int64_t k = 0; k < cd[2]; ++k)
    for (std::int64_t j = 0; j < cd[1]; ++j)
      for (std::int64_t i = 0; i < cd[0]; ++i) {
        const std::size_t p = std::size_t(cg.linear_index(i, j, k));
        body[p] = from_regions ? vox.region[p] == 0 : vox.thick_body[p] != 0;
        if (!body[p]) continue;
        body_label_voxels += vox.label_voxel[p];
        const Vec3 f = L.axes * (cg.to_world(i, j, k) - L.centroid_mm);
        fmin = fmin.cwiseMin(f);
        fmax = fmax.cwiseMax(f);
      }
  r.body_volume_mm3 = double(body_label_voxels) * cg.voxel_volume();
  if (body_label_voxels == 0) {
    r.status = TrabecularStatus::TooSmall;
    return r;
  }

  // The body on the frame grid, and its anisotropic distance to the outside.
  const double s = L.frame_spacing_mm > 0.0 ? L.frame_spacing_mm : cg.spacing().minCoeff();
  const internal::FrameGrid fg = internal::make_frame_grid(L.centroid_mm, L.axes, fmin, fmax, s);
  const Index3 fd = fg.dims;
  std::vector<std::uint8_t> fbody(std::size_t(fg.size()), 0);
  for (std::int64_t k = 0; k < fd[2]; ++k)
    for (std::int64_t j = 0; j < fd[1]; ++j)
      for (std::int64_t i = 0; i < fd[0]; ++i) {
        const Index3 c = cg.nearest_voxel(fg.to_world(fg.cell_frame(i, j, k)));
        if (cg.contains(c[0], c[1], c[2]) && body[std::size_t(cg.linear_index(c[0], c[1], c[2]))])
          fbody[std::size_t(fg.index(i, j, k))] = 1;
      }
  const double ratio = o.cortex_margin_mm / o.endplate_margin_mm;
  const std::vector<double> d2 =
      squared_distance_transform(fbody, fd, Vec3(fg.s, fg.s, fg.s * ratio), o.regions.parallel);
  const double need = o.cortex_margin_mm + 0.5 * fg.s;

  // Image voxels in the ROI: the label's voxels of the mask's own grid (the crop the analysis grid covers)
  // whose nearest analysis cell is body and whose frame cell lies deep enough in it.
  std::vector<double> values;
  Vec3 centre = Vec3::Zero();
  const Grid& lg = labels.grid;
  for (std::int64_t k = 0; k < vox.native_dims[2]; ++k)
    for (std::int64_t j = 0; j < vox.native_dims[1]; ++j)
      for (std::int64_t i = 0; i < vox.native_dims[0]; ++i) {
        const std::int64_t a = i + vox.offset[0], b = j + vox.offset[1], cc = k + vox.offset[2];
        if (!lg.contains(a, b, cc) || labels.at(a, b, cc) != label) continue;
        const Vec3 x = lg.to_world(a, b, cc);
        const Index3 q = cg.nearest_voxel(x);
        if (!cg.contains(q[0], q[1], q[2]) || !body[std::size_t(cg.linear_index(q[0], q[1], q[2]))]) continue;
        const Index3 c = fg.nearest_cell(fg.to_frame(x));
        if (d2[std::size_t(fg.index(c[0], c[1], c[2]))] < need * need) continue;
        const double v = image.at(a, b, cc);
        if (!std::isfinite(v)) continue;
        values.push_back(v);
        centre += x;
      }
  r.voxels = std::int64_t(values.size());
  r.volume_mm3 = double(r.voxels) * lg.voxel_volume();
  if (r.voxels < o.min_voxels) {
    r.status = TrabecularStatus::TooSmall;
    return r;
  }
  r.roi_centre_mm = centre / double(r.voxels);
  double sum = 0.0;
  for (double v : values) sum += v;
  r.mean = sum / double(values.size());
  double ss = 0.0;
  for (double v : values) ss += (v - r.mean) * (v - r.mean);
  r.std = values.size() > 1 ? std::sqrt(ss / double(values.size() - 1)) : 0.0;
  const std::vector<double> q = quantiles_in_place(values, {0.5, 0.05, 0.95});  // reorders values
  r.median = q[0];
  r.p5 = q[1];
  r.p95 = q[2];
  return r;
}

}  // namespace osteomap
