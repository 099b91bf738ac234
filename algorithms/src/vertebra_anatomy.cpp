// The canal method on voxels (vertebra_regions.h, steps 1–5): frame, canal, thick body, ring, regions.
// No CGAL here; the surface part is in vertebra_regions.cpp.
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <tuple>
#include <vector>

#include "internal/gaussian_smoothing.h"
#include "internal/vertebra_frame.h"
#include "osteomap/algorithms/body_centroid.h"
#include "osteomap/algorithms/label_checks.h"
#include "osteomap/algorithms/vertebra_regions.h"
#include "osteomap/core/errors.h"

namespace osteomap {

namespace {

using internal::FrameGrid;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

//! The label's bounding box padded by one voxel, as a crop grid and a 0/1 mask (voxels outside the volume
//! are background).
struct LabelCrop {
  Grid grid;
  Index3 offset{};
  std::vector<std::uint8_t> label;   // the label's voxels
  std::vector<std::uint8_t> filled;  // the same with cavities (background not 6-connected to the border)
};

//! c.filled = c.label with its cavities (background cells not 6-connected to the crop's border) filled. The
//! crop's border cells are background.
void fill_cavities(LabelCrop& c) {
  std::vector<std::uint8_t> bg(c.label.size());
  for (std::size_t i = 0; i < bg.size(); ++i) bg[i] = !c.label[i];
  std::vector<int> comp;
  internal::connected_components(bg, c.grid.dims(), false, comp);
  const int outside = comp[0];  // cell (0,0,0) is padding, hence background
  c.filled = c.label;
  for (std::size_t i = 0; i < bg.size(); ++i)
    if (bg[i] && comp[i] != outside) c.filled[i] = 1;
}

LabelCrop crop_label(const LabelVolume& labels, int label, const LabelBox* box) {
  const Grid& g = labels.grid;
  LabelBox scanned;
  if (!box) {
    scanned = label_box(labels, label);
    box = &scanned;
  }
  const Index3 lo = box->lo, hi = box->hi;
  if (box->voxels == 0) throw InvalidInput("label " + std::to_string(label) + ": not present in the mask");
  LabelCrop c;
  Index3 dims{};
  for (std::size_t a = 0; a < 3; ++a) {
    c.offset[a] = lo[a] - 1;
    dims[a] = hi[a] - lo[a] + 3;
  }
  Mat4 aff = g.index_to_world();
  aff.topRightCorner<3, 1>() =
      g.to_world(Vec3(double(c.offset[0]), double(c.offset[1]), double(c.offset[2])));
  c.grid = Grid(dims, aff);
  c.label.assign(std::size_t(c.grid.size()), 0);
  for (std::int64_t k = 1; k + 1 < dims[2]; ++k)
    for (std::int64_t j = 1; j + 1 < dims[1]; ++j)
      for (std::int64_t i = 1; i + 1 < dims[0]; ++i)
        if (labels.at(i + c.offset[0], j + c.offset[1], k + c.offset[2]) == label)
          c.label[std::size_t(c.grid.linear_index(i, j, k))] = 1;
  fill_cavities(c);
  return c;
}

//! Step 0 (vertebra_regions.h): the native crop's indicator, Gaussian-smoothed by sigma_vox voxels of its
//! grid (per axis), read trilinearly at ½ on an isotropic grid of spacing h along the mask's axes, covering
//! the crop (whose one-voxel background border it keeps as a one-cell border); cavities filled as in
//! crop_label. offset and the native dims are the crop's.
LabelCrop analysis_crop(const LabelCrop& nat, double h, double sigma_vox, bool parallel) {
  const Grid& ng = nat.grid;
  const Index3 n0 = ng.dims();
  // The smoothing's reach beyond the crop (background there): ⌈3σ⌉ voxels, as gaussian_kernel's radius.
  const std::int64_t pad = std::int64_t(std::ceil(3.0 * sigma_vox));
  Index3 n{};
  for (std::size_t a = 0; a < 3; ++a) n[a] = n0[a] + 2 * pad;
  std::vector<float> f(std::size_t(n[0] * n[1] * n[2]), 0.0f);
  for (std::int64_t k = 0; k < n0[2]; ++k)
    for (std::int64_t j = 0; j < n0[1]; ++j)
      for (std::int64_t i = 0; i < n0[0]; ++i)
        if (nat.label[std::size_t(ng.linear_index(i, j, k))])
          f[std::size_t((i + pad) + n[0] * ((j + pad) + n[1] * (k + pad)))] = 1.0f;
  if (sigma_vox > 0.0)
    internal::gaussian_smooth(f, n, Vec3::Constant(sigma_vox), internal::SmoothingBorder::Zero,
                              internal::SmoothingSum::Float, parallel);
  const Vec3 sp = ng.spacing();
  Mat3 dir = ng.index_to_world().topLeftCorner<3, 3>();
  for (int a = 0; a < 3; ++a) dir.col(a) /= sp[a];
  // Cell (i, j, k) of the analysis grid sits at native index (i, j, k)·h/sp: the crop's voxel (0, 0, 0) is
  // the origin of both, and the last cell lies within the crop.
  Index3 fd{};
  for (std::size_t a = 0; a < 3; ++a)
    fd[a] = std::int64_t(std::floor(double(n0[a] - 1) * sp[std::size_t(a)] / h + 1e-9)) + 1;
  Mat4 fa = Mat4::Identity();
  fa.topLeftCorner<3, 3>() = dir * h;
  fa.topRightCorner<3, 1>() = ng.to_world(Vec3::Zero());
  LabelCrop c;
  c.grid = Grid(fd, fa);
  c.offset = nat.offset;
  c.label.assign(std::size_t(c.grid.size()), 0);
  auto at = [&](std::int64_t i, std::int64_t j, std::int64_t k) -> double {
    i += pad, j += pad, k += pad;
    if (i < 0 || j < 0 || k < 0 || i >= n[0] || j >= n[1] || k >= n[2]) return 0.0;
    return f[std::size_t(i + n[0] * (j + n[1] * k))];
  };
  const Vec3 step = Vec3::Constant(h).cwiseQuotient(sp);
  for (std::int64_t k = 1; k + 1 < fd[2]; ++k)
    for (std::int64_t j = 1; j + 1 < fd[1]; ++j)
      for (std::int64_t i = 1; i + 1 < fd[0]; ++i) {
        const Vec3 q = Vec3(double(i), double(j), double(k)).cwiseProduct(step);
        const std::int64_t i0 = std::int64_t(std::floor(q[0])), j0 = std::int64_t(std::floor(q[1])),
                           k0 = std::int64_t(std::floor(q[2]));
        const double x = q[0] - double(i0), y = q[1] - double(j0), z = q[2] - double(k0);
        double v = 0.0;
        for (int dk = 0; dk < 2; ++dk)
          for (int dj = 0; dj < 2; ++dj)
            for (int di = 0; di < 2; ++di)
              v += (di ? x : 1.0 - x) * (dj ? y : 1.0 - y) * (dk ? z : 1.0 - z) *
                   at(i0 + di, j0 + dj, k0 + dk);
        if (v >= 0.5) c.label[std::size_t(c.grid.linear_index(i, j, k))] = 1;
      }
  fill_cavities(c);
  return c;
}

//! 2-D helpers on one axial slice of the frame grid (nu × nv cells, u fastest).
struct Slice2D {
  std::int64_t nu = 0, nv = 0;
  std::int64_t size() const { return nu * nv; }
};

//! Background cells of a slice not 4-connected to its border.
std::vector<std::uint8_t> holes_2d(const std::vector<std::uint8_t>& bone, const Slice2D& sl) {
  std::vector<std::uint8_t> reach(bone.size(), 0);
  std::vector<std::int64_t> stack;
  auto push = [&](std::int64_t i, std::int64_t j) {
    const std::int64_t p = i + sl.nu * j;
    if (!bone[std::size_t(p)] && !reach[std::size_t(p)]) {
      reach[std::size_t(p)] = 1;
      stack.push_back(p);
    }
  };
  for (std::int64_t i = 0; i < sl.nu; ++i) push(i, 0), push(i, sl.nv - 1);
  for (std::int64_t j = 0; j < sl.nv; ++j) push(0, j), push(sl.nu - 1, j);
  while (!stack.empty()) {
    const std::int64_t p = stack.back();
    stack.pop_back();
    const std::int64_t i = p % sl.nu, j = p / sl.nu;
    if (i > 0) push(i - 1, j);
    if (i + 1 < sl.nu) push(i + 1, j);
    if (j > 0) push(i, j - 1);
    if (j + 1 < sl.nv) push(i, j + 1);
  }
  std::vector<std::uint8_t> h(bone.size(), 0);
  for (std::size_t p = 0; p < h.size(); ++p) h[p] = !bone[p] && !reach[p];
  return h;
}

//! Morphological closing of a slice by a disc of radius k cells (exact Euclidean discs).
std::vector<std::uint8_t> close_2d(const std::vector<std::uint8_t>& bone, const Slice2D& sl, int k) {
  const Index3 dims{sl.nu, sl.nv, 1};
  const double r2 = double(k) * double(k) + 1e-9;
  std::vector<std::uint8_t> inv(bone.size());
  for (std::size_t p = 0; p < bone.size(); ++p) inv[p] = !bone[p];
  // Dilation: cells within k of a bone cell.
  const auto d_bone = squared_distance_transform(inv, dims, Vec3(1, 1, 1), false);
  std::vector<std::uint8_t> dil(bone.size());
  for (std::size_t p = 0; p < bone.size(); ++p) dil[p] = bone[p] || d_bone[p] <= r2;
  // Erosion of the dilation: cells farther than k from every non-dilated cell. Cells near the slice border
  // count as if the outside were background (the slice has a margin of empty cells).
  const auto d_out = squared_distance_transform(dil, dims, Vec3(1, 1, 1), false);
  std::vector<std::uint8_t> out(bone.size());
  for (std::size_t p = 0; p < bone.size(); ++p) out[p] = dil[p] && d_out[p] > r2;
  for (std::size_t p = 0; p < bone.size(); ++p) out[p] = out[p] || bone[p];
  return out;
}

//! Binary closing by the 6-neighbourhood cross (one voxel): fills one-voxel dents of the boundary.
std::vector<std::uint8_t> close_cross(const std::vector<std::uint8_t>& m, const Index3& d) {
  auto idx = [&](std::int64_t i, std::int64_t j, std::int64_t k) {
    return std::size_t(i + d[0] * (j + d[1] * k));
  };
  auto in = [&](std::int64_t i, std::int64_t j, std::int64_t k) {
    return i >= 0 && j >= 0 && k >= 0 && i < d[0] && j < d[1] && k < d[2];
  };
  const int nb[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  std::vector<std::uint8_t> dil(m.size(), 0), out(m.size(), 0);
  for (std::int64_t k = 0; k < d[2]; ++k)
    for (std::int64_t j = 0; j < d[1]; ++j)
      for (std::int64_t i = 0; i < d[0]; ++i) {
        bool v = m[idx(i, j, k)];
        for (const auto& e : nb)
          if (!v && in(i + e[0], j + e[1], k + e[2])) v = m[idx(i + e[0], j + e[1], k + e[2])];
        dil[idx(i, j, k)] = v;
      }
  for (std::int64_t k = 0; k < d[2]; ++k)
    for (std::int64_t j = 0; j < d[1]; ++j)
      for (std::int64_t i = 0; i < d[0]; ++i) {
        bool v = dil[idx(i, j, k)];
        for (const auto& e : nb)
          if (v) v = in(i + e[0], j + e[1], k + e[2]) && dil[idx(i + e[0], j + e[1], k + e[2])];
        out[idx(i, j, k)] = v || m[idx(i, j, k)];
      }
  return out;
}

//! Binary closing by a ball of radius rho mm (exact Euclidean distances on the grid's spacing): the mask
//! dilated by rho and eroded by rho, on a copy padded by enough background that the ball fits beyond the
//! mask's box (so the closing adds nothing at the box's faces); the mask's own cells are kept.
std::vector<std::uint8_t> close_ball(const std::vector<std::uint8_t>& m, const Grid& g, double rho,
                                     bool parallel) {
  const Index3 d = g.dims();
  const Vec3 sp = g.spacing();
  Index3 pad{}, n{};
  for (std::size_t a = 0; a < 3; ++a) {
    pad[a] = std::int64_t(std::ceil(rho / sp[std::size_t(a)])) + 1;
    n[a] = d[a] + 2 * pad[a];
  }
  auto at = [&](std::int64_t i, std::int64_t j, std::int64_t k) {
    return std::size_t((i + pad[0]) + n[0] * ((j + pad[1]) + n[1] * (k + pad[2])));
  };
  std::vector<std::uint8_t> bg(std::size_t(n[0] * n[1] * n[2]), 1);
  for (std::int64_t k = 0; k < d[2]; ++k)
    for (std::int64_t j = 0; j < d[1]; ++j)
      for (std::int64_t i = 0; i < d[0]; ++i)
        if (m[std::size_t(g.linear_index(i, j, k))]) bg[at(i, j, k)] = 0;
  const double r2 = rho * rho * (1.0 + 1e-12);
  const std::vector<double> to_mask = squared_distance_transform(bg, n, sp, parallel);
  std::vector<std::uint8_t> dil(bg.size());
  for (std::size_t q = 0; q < bg.size(); ++q) dil[q] = !bg[q] || to_mask[q] <= r2;
  const std::vector<double> to_outside = squared_distance_transform(dil, n, sp, parallel);
  std::vector<std::uint8_t> out(m.size());
  for (std::int64_t k = 0; k < d[2]; ++k)
    for (std::int64_t j = 0; j < d[1]; ++j)
      for (std::int64_t i = 0; i < d[0]; ++i) {
        const std::size_t p = std::size_t(g.linear_index(i, j, k)), q = at(i, j, k);
        out[p] = m[p] || (dil[q] && to_outside[q] > r2);
      }
  return out;
}

//! The opening of the filled label by a ball of radius r and its components (26-connected).
struct Opening {
  std::vector<std::uint8_t> opened;
  std::vector<int> comp;
};

}  // namespace

struct PreparedVertebra {
  const LabelVolume* labels = nullptr;
  int label = 0;
  double analysis_spacing_mm = 0.0, analysis_smoothing_vox = 0.0;  // the options it was made with
  LabelCrop crop;                                                  // on the analysis grid
  Index3 native_dims{};                                            // the crop of the mask's own grid
  int reach_cells = 3;                                             // VertebraRegionVoxels::vertex_reach_cells
  double native_coarsest_mm = 0.0;                                 // the mask's coarsest spacing
  // Thickness is measured on the label closed by one voxel of the mask: an inscribed ball shrinks at every
  // dent of the boundary (and grows at no bump), so boundary noise would bias every thickness down.
  std::vector<std::uint8_t> thick_src;
  std::vector<double> edt2;  // squared distance of each voxel of thick_src to its background, mm²
  double body_radius_mm = 0.0;
  bool parallel = true;

  //! The thick body of step 3 for the ball radius r whose opening's component `comp` holds the body (the
  //! opened component grown back by rim_fraction × r, within the filled label), made once per (r, comp, g).
  std::shared_ptr<const std::vector<std::uint8_t>> thick_body(double r, int body_comp, double g) const {
    const std::shared_ptr<const Opening> o = opening(r);
    std::lock_guard<std::mutex> lock(mutex_);
    auto& slot = thick_[{r, body_comp, g}];
    if (!slot) {
      const Index3 cd = crop.grid.dims();
      const std::size_t nvox = crop.label.size();
      std::vector<std::uint8_t> not_comp(nvox);
      for (std::size_t p = 0; p < nvox; ++p) not_comp[p] = o->comp[p] != body_comp || body_comp == 0;
      const std::vector<double> to_comp =
          squared_distance_transform(not_comp, cd, crop.grid.spacing(), parallel);
      auto t = std::make_shared<std::vector<std::uint8_t>>(nvox);
      for (std::size_t p = 0; p < nvox; ++p)
        (*t)[p] = crop.filled[p] && (!not_comp[p] || to_comp[p] <= g * g * (1.0 + 1e-12));
      slot = std::move(t);
    }
    return slot;
  }

  //! The filled label's voxel centres (world mm, x-fastest order) and their mean: the same for every run.
  const std::vector<Vec3>& filled_points(Vec3& mean) const {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!points_ready_) {
      const Grid& cg = crop.grid;
      const Index3 cd = cg.dims();
      points_.reserve(crop.label.size() / 4);
      for (std::int64_t k = 0; k < cd[2]; ++k)
        for (std::int64_t j = 0; j < cd[1]; ++j)
          for (std::int64_t i = 0; i < cd[0]; ++i)
            if (crop.filled[std::size_t(cg.linear_index(i, j, k))]) points_.push_back(cg.to_world(i, j, k));
      points_mean_ = Vec3::Zero();
      for (const Vec3& p : points_) points_mean_ += p;
      points_mean_ /= double(points_.size());
      points_ready_ = true;
    }
    mean = points_mean_;
    return points_;
  }

  //! The last result of vertebra_region_voxels on this vertebra and the (centroid, options) it was for: the
  //! spine asks for the same run up to three times in a row (the regions, the trabecular ROI, the stability
  //! check's unperturbed run).
  bool recall(const Vec3& c, const VertebraRegionsOptions& o, VertebraRegionVoxels& out) const {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!last_ || !same_run(c, o)) return false;
    out = *last_;
    return true;
  }
  void remember(const Vec3& c, const VertebraRegionsOptions& o, const VertebraRegionVoxels& r) const {
    std::lock_guard<std::mutex> lock(mutex_);
    last_centroid_ = c;
    last_options_ = o;
    last_options_.prepared.reset();
    last_ = std::make_shared<const VertebraRegionVoxels>(r);
  }

  //! The opening by a ball of radius r, made once per r.
  std::shared_ptr<const Opening> opening(double r) const {
    std::lock_guard<std::mutex> lock(mutex_);
    auto& slot = openings_[r];
    if (!slot) {
      const Index3 cd = crop.grid.dims();
      const Vec3 spacing = crop.grid.spacing();
      const std::size_t nvox = crop.label.size();
      std::vector<std::uint8_t> not_eroded(nvox);
      for (std::size_t p = 0; p < nvox; ++p) not_eroded[p] = !(thick_src[p] && edt2[p] >= r * r);
      const std::vector<double> to_eroded = squared_distance_transform(not_eroded, cd, spacing, parallel);
      auto o = std::make_shared<Opening>();
      o->opened.resize(nvox);
      for (std::size_t p = 0; p < nvox; ++p)
        o->opened[p] = crop.filled[p] && to_eroded[p] <= r * r * (1.0 + 1e-12);
      internal::connected_components(o->opened, cd, true, o->comp);
      slot = std::move(o);
    }
    return slot;
  }

 private:
  bool same_run(const Vec3& c, const VertebraRegionsOptions& o) const {
    const VertebraRegionsOptions& l = last_options_;
    return c == last_centroid_ && o.body_ball_fraction == l.body_ball_fraction &&
           o.rim_fraction == l.rim_fraction && o.frame_spacing_mm == l.frame_spacing_mm &&
           o.max_closing_voxels == l.max_closing_voxels &&
           o.projection_min_run_voxels == l.projection_min_run_voxels &&
           o.min_canal_radius_fraction == l.min_canal_radius_fraction &&
           o.canal_front_percentile == l.canal_front_percentile &&
           o.body_height_percentile == l.body_height_percentile;
  }
  mutable std::mutex mutex_;
  mutable std::map<double, std::shared_ptr<const Opening>> openings_;
  mutable std::map<std::tuple<double, int, double>, std::shared_ptr<const std::vector<std::uint8_t>>> thick_;
  mutable std::vector<Vec3> points_;
  mutable Vec3 points_mean_ = Vec3::Zero();
  mutable bool points_ready_ = false;
  mutable Vec3 last_centroid_ = Vec3::Zero();
  mutable VertebraRegionsOptions last_options_;
  mutable std::shared_ptr<const VertebraRegionVoxels> last_;
};

namespace {
//! The analysis options' checks, shared by prepare_vertebra and vertebra_region_voxels.
void check_analysis_options(const VertebraRegionsOptions& o, const std::string& who) {
  if (!(o.analysis_spacing_mm >= 0.0) || !std::isfinite(o.analysis_spacing_mm))
    throw InvalidInput(who + "analysis_spacing_mm must be finite and >= 0");
  if (!(o.analysis_smoothing_vox >= 0.0 && o.analysis_smoothing_vox <= 3.0))
    throw InvalidInput(who + "analysis_smoothing_vox must be in [0, 3]");
}
}  // namespace

std::shared_ptr<const PreparedVertebra> prepare_vertebra(const LabelVolume& labels, int label,
                                                         const VertebraRegionsOptions& options,
                                                         const LabelBox* box) {
  check_analysis_options(options, "canal regions: label " + std::to_string(label) + ": ");
  auto p = std::make_shared<PreparedVertebra>();
  p->labels = &labels;
  p->label = label;
  p->parallel = options.parallel;
  p->analysis_spacing_mm = options.analysis_spacing_mm;
  p->analysis_smoothing_vox = options.analysis_smoothing_vox;
  p->crop = crop_label(labels, label, box);
  p->native_dims = p->crop.grid.dims();
  const Vec3 native_spacing = p->crop.grid.spacing();
  p->native_coarsest_mm = native_spacing.maxCoeff();
  if (options.analysis_spacing_mm > 0.0) {
    const double h = std::min(options.analysis_spacing_mm, native_spacing.minCoeff());
    p->crop = analysis_crop(p->crop, h, options.analysis_smoothing_vox, options.parallel);
    p->reach_cells = std::max(3, int(std::ceil(3.0 * native_spacing.maxCoeff() / h - 1e-9)));
  }
  const bool parallel = options.parallel;
  const Index3 cd = p->crop.grid.dims();
  // The thickness source: the label closed by one voxel of the mask (on the analysis grid, a ball of the
  // mask's coarsest spacing: a one-voxel dent of the mask is that deep, and a one-cell closing would leave
  // it).
  p->thick_src = options.analysis_spacing_mm > 0.0
                     ? close_ball(p->crop.filled, p->crop.grid, native_spacing.maxCoeff(), parallel)
                     : close_cross(p->crop.filled, cd);
  p->edt2 = squared_distance_transform(p->thick_src, cd, p->crop.grid.spacing(), parallel);
  double max_d2 = 0.0;
  for (std::size_t q = 0; q < p->thick_src.size(); ++q)
    if (p->thick_src[q]) max_d2 = std::max(max_d2, p->edt2[q]);
  p->body_radius_mm = std::sqrt(max_d2);
  return p;
}

const char* reason(VertebraRegionsStatus s) {
  return enum_reason(s);
}

VertebraRegionsStatus parse_vertebra_regions_status(const std::string& name) {
  return parse_enum<VertebraRegionsStatus>(name);
}

namespace {
VertebraRegionVoxels region_voxels(const PreparedVertebra& prep, const Vec3& centroid_mm,
                                   const VertebraRegionsOptions& o);
}  // namespace

VertebraRegionVoxels vertebra_region_voxels(const LabelVolume& labels, int label, const Vec3& centroid_mm,
                                            const VertebraRegionsOptions& o) {
  const std::string who = "canal regions: label " + std::to_string(label) + ": ";
  if (!centroid_mm.allFinite()) throw InvalidInput(who + "the body centroid is not finite");
  if (!(o.body_ball_fraction > 0.0 && o.body_ball_fraction < 1.0))
    throw InvalidInput(who + "body_ball_fraction must be in (0, 1)");
  if (!(o.rim_fraction >= 0.0 && o.rim_fraction <= 2.0))
    throw InvalidInput(who + "rim_fraction must be in [0, 2]");
  if (!(o.frame_spacing_mm >= 0.0) || !std::isfinite(o.frame_spacing_mm))
    throw InvalidInput(who + "frame_spacing_mm must be finite and >= 0");
  if (o.max_closing_voxels < 0 || o.max_closing_voxels > 5)
    throw InvalidInput(who + "max_closing_voxels must be in [0, 5]");
  if (!(o.projection_min_run_voxels >= 0.0 && o.projection_min_run_voxels <= 3.0))
    throw InvalidInput(who + "projection_min_run_voxels must be in [0, 3]");
  if (!(o.min_canal_radius_fraction >= 0.0 && o.min_canal_radius_fraction <= 1.0))
    throw InvalidInput(who + "min_canal_radius_fraction must be in [0, 1]");
  if (!(o.canal_front_percentile >= 0.0 && o.canal_front_percentile <= 50.0))
    throw InvalidInput(who + "canal_front_percentile must be in [0, 50]");
  if (!(o.body_height_percentile >= 0.0 && o.body_height_percentile < 50.0))
    throw InvalidInput(who + "body_height_percentile must be in [0, 50)");

  check_analysis_options(o, who);

  std::shared_ptr<const PreparedVertebra> prep = o.prepared;
  if (!prep) {
    prep = prepare_vertebra(labels, label, o);
  } else if (prep->labels != &labels || prep->label != label) {
    throw InvalidInput(who + "the prepared vertebra is of label " + std::to_string(prep->label) +
                       (prep->labels != &labels ? " of another mask" : ""));
  } else if (prep->analysis_spacing_mm != o.analysis_spacing_mm ||
             prep->analysis_smoothing_vox != o.analysis_smoothing_vox) {
    throw InvalidInput(who + "the prepared vertebra was made with another analysis grid");
  }
  VertebraRegionVoxels out;
  if (prep->recall(centroid_mm, o, out)) return out;
  out = region_voxels(*prep, centroid_mm, o);
  prep->remember(centroid_mm, o, out);
  return out;
}

BodyRegionCentroid body_region_centroid(const LabelVolume& labels, int label, const Vec3& seed_mm,
                                        const VertebraRegionsOptions& o) {
  const VertebraRegionVoxels rv = vertebra_region_voxels(labels, label, seed_mm, o);
  BodyRegionCentroid out;
  out.centroid_mm = seed_mm;
  out.status = rv.status;
  if (rv.status != VertebraRegionsStatus::Ok) return out;
  // Sum of the body cells' indices in linear order (deterministic), mapped once through the affine.
  const Grid& g = rv.grid;
  Vec3 sum = Vec3::Zero();
  std::int64_t n = 0;
  for (std::int64_t k = 0; k < g.nz(); ++k)
    for (std::int64_t j = 0; j < g.ny(); ++j)
      for (std::int64_t i = 0; i < g.nx(); ++i)
        if (rv.region[std::size_t(g.linear_index(i, j, k))] == 0) {
          sum += Vec3(double(i), double(j), double(k));
          ++n;
        }
  if (n == 0) return out;
  out.centroid_mm = g.to_world(sum / double(n));
  out.refined = true;
  out.body_cells = n;
  return out;
}

namespace {

//! vertebra_region_voxels on a prepared vertebra, its options checked.
VertebraRegionVoxels region_voxels(const PreparedVertebra& prep, const Vec3& centroid_mm,
                                   const VertebraRegionsOptions& o) {
  const LabelCrop& crop = prep.crop;
  const Grid& cg = crop.grid;
  const Index3 cd = cg.dims();
  const std::size_t nvox = std::size_t(cg.size());
  const Vec3 spacing = cg.spacing();

  VertebraRegionVoxels out;
  out.grid = cg;
  out.offset = crop.offset;
  out.native_dims = prep.native_dims;
  out.vertex_reach_cells = prep.reach_cells;
  out.label_voxel = crop.label;
  out.region.assign(nvox, -1);
  out.thick_body.assign(nvox, 0);
  VertebraLandmarks& L = out.landmarks;
  L.centroid_mm = centroid_mm;
  L.canal_front_mm = L.ring_thickness_mm = L.arch_w_lo_mm = L.arch_w_hi_mm = kNaN;
  L.canal_area_mm2 = L.canal_volume_mm3 = kNaN;
  L.canal_centre_mm = Vec3::Constant(kNaN);

  // --- thickness: R_b, the opening, the thick body (prepare_vertebra) -------------------------------------
  const std::vector<double>& edt2 = prep.edt2;
  L.body_radius_mm = prep.body_radius_mm;
  const double r = o.body_ball_fraction * L.body_radius_mm;
  L.ball_radius_mm = r;
  const std::shared_ptr<const Opening> opening = prep.opening(r);
  const std::vector<std::uint8_t>& opened = opening->opened;
  const std::vector<int>& comp_open = opening->comp;
  // The component at the centroid, or the opened voxel nearest to it.
  int body_comp = 0;
  {
    const Index3 c = cg.nearest_voxel(centroid_mm);
    if (cg.contains(c[0], c[1], c[2])) body_comp = comp_open[std::size_t(cg.linear_index(c[0], c[1], c[2]))];
    if (body_comp == 0) {
      double best = std::numeric_limits<double>::infinity();
      for (std::int64_t k = 0; k < cd[2]; ++k)
        for (std::int64_t j = 0; j < cd[1]; ++j)
          for (std::int64_t i = 0; i < cd[0]; ++i) {
            const std::size_t p = std::size_t(cg.linear_index(i, j, k));
            if (!opened[p]) continue;
            const double d = (cg.to_world(i, j, k) - centroid_mm).squaredNorm();
            if (d < best) best = d, body_comp = comp_open[p];
          }
    }
  }
  out.thick_body = *prep.thick_body(r, body_comp, o.rim_fraction * r);

  // --- frame ----------------------------------------------------------------------------------------------
  Vec3 mass;
  const std::vector<Vec3>& pts = prep.filled_points(mass);
  L.mass_centre_mm = mass;
  const Vec3 ap_raw = mass - centroid_mm;
  if (ap_raw.norm() < 0.5 * spacing.minCoeff()) {
    out.status = VertebraRegionsStatus::NoAxis;
    return out;
  }
  const Vec3 e_ap = ap_raw.normalized();
  Mat3 cov = Mat3::Zero();
  for (const Vec3& p : pts) {
    Vec3 q = p - mass;
    q -= q.dot(e_ap) * e_ap;
    cov += q * q.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Mat3> es(cov);
  // Of the three eigenvectors, the one most parallel to e_ap is its own (variance 0); the largest of the
  // other two variances is e_lr.
  int ia = 0;
  for (int a = 1; a < 3; ++a)
    if (std::abs(es.eigenvectors().col(a).dot(e_ap)) > std::abs(es.eigenvectors().col(ia).dot(e_ap))) ia = a;
  int ilr = -1, isi = -1;
  for (int a = 0; a < 3; ++a) {
    if (a == ia) continue;
    if (ilr < 0 || es.eigenvalues()[a] > es.eigenvalues()[ilr]) {
      if (ilr >= 0) isi = ilr;
      ilr = a;
    } else {
      isi = a;
    }
  }
  Vec3 e_si = es.eigenvectors().col(isi);
  e_si = (e_si - e_si.dot(e_ap) * e_ap).normalized();
  if (e_si.z() < 0.0) e_si = -e_si;
  const Vec3 e_lr = e_ap.cross(e_si).normalized();
  L.axes.row(0) = e_lr.transpose();
  L.axes.row(1) = e_ap.transpose();
  L.axes.row(2) = e_si.transpose();

  // --- frame grid -----------------------------------------------------------------------------------------
  Vec3 fmin = Vec3::Constant(std::numeric_limits<double>::infinity()), fmax = -fmin;
  for (const Vec3& p : pts) {
    const Vec3 f = L.axes * (p - centroid_mm);
    fmin = fmin.cwiseMin(f);
    fmax = fmax.cwiseMax(f);
  }
  const double s0 = o.frame_spacing_mm > 0.0 ? o.frame_spacing_mm : spacing.minCoeff();
  const FrameGrid fg = internal::make_frame_grid(centroid_mm, L.axes, fmin, fmax, s0);
  L.frame_spacing_mm = fg.s;
  const Index3 fd = fg.dims;
  // Frame cell (i, j, k) → continuous crop index c0 + B·(i, j, k): one affine map instead of two per cell.
  const Mat3 w2i = cg.world_to_index().topLeftCorner<3, 3>();
  const Vec3 w2i_t = cg.world_to_index().topRightCorner<3, 1>();
  const Mat3 frame_to_index = w2i * fg.axes.transpose();  // frame mm → crop index
  const Vec3 frame_origin_index = w2i * fg.origin + w2i_t;
  const Mat3 B = frame_to_index * fg.s;
  const Vec3 c0 = frame_to_index * fg.lo + frame_origin_index;
  // Linear index of the nearest crop cell, or −1 outside the crop (x + ½ ≥ 0 is tested before the
  // truncation, which then equals floor without a libm call: this runs for every frame cell of every run).
  const double lim0 = double(cd[0]) - 0.5, lim1 = double(cd[1]) - 0.5, lim2 = double(cd[2]) - 0.5;
  auto crop_cell = [&](const Vec3& q) -> std::int64_t {
    if (!(q[0] >= -0.5 && q[1] >= -0.5 && q[2] >= -0.5 && q[0] < lim0 && q[1] < lim1 && q[2] < lim2))
      return -1;
    return std::int64_t(q[0] + 0.5) + cd[0] * (std::int64_t(q[1] + 0.5) + cd[1] * std::int64_t(q[2] + 0.5));
  };
  std::vector<std::uint8_t> fbone(std::size_t(fg.size()), 0);
  for (std::int64_t k = 0; k < fd[2]; ++k)
    for (std::int64_t j = 0; j < fd[1]; ++j) {
      const Vec3 row = c0 + B.col(1) * double(j) + B.col(2) * double(k);
      for (std::int64_t i = 0; i < fd[0]; ++i) {
        const std::int64_t p = crop_cell(row + B.col(0) * double(i));
        if (p >= 0 && crop.filled[std::size_t(p)]) fbone[std::size_t(fg.index(i, j, k))] = 1;
      }
    }

  // --- canal: the largest midline hole of the bone's projection along e_si, closing gaps if needed --------
  const Slice2D sl{fd[0], fd[1]};
  // The projection: a cell of the (u, v) plane is bone when its column holds a run of at least `min_run`
  // consecutive bone cells along e_si.
  auto project = [&](int min_run) {
    std::vector<std::uint8_t> proj(std::size_t(sl.size()), 0);
    for (std::int64_t p = 0; p < sl.size(); ++p) {
      int run = 0;
      for (std::int64_t k = 0; k < fd[2] && !proj[std::size_t(p)]; ++k) {
        run = fbone[std::size_t(p + sl.size() * k)] ? run + 1 : 0;
        if (run >= min_run) proj[std::size_t(p)] = 1;
      }
    }
    return proj;
  };
  // Every closing level is searched and the largest candidate of all kept (the lowest closing on a tie).
  // Stopping at the first level with a candidate let a small hole of the processes be the canal whenever
  // the ring itself was open: measured, boundary noise at p = 0.5 opened the phantom L1's ring at 1.5 mm
  // and a hole behind it became the canal (front 42.4 instead of 16.9 mm). A closing only adds bone, so the
  // canal found without one is never beaten by its own closed copy: masks whose ring is closed keep their
  // regions. A hole too small to hold the dural sac is not the canal (a hole of the processes with the ring
  // open).
  std::vector<std::uint8_t> foot;  // the canal's cells of the projection
  double foot_cells = 0.0;
  auto search = [&](const std::vector<std::uint8_t>& proj) {
    foot.clear();
    foot_cells = 0.0;
    for (int closing = 0; closing <= o.max_closing_voxels; ++closing) {
      const std::vector<std::uint8_t> holes = holes_2d(closing > 0 ? close_2d(proj, sl, closing) : proj, sl);
      std::vector<int> hc;
      const int nh = internal::connected_components(holes, {fd[0], fd[1], 1}, false, hc);
      std::vector<double> cnt(std::size_t(nh) + 1, 0.0), su(cnt.size(), 0.0), sv(cnt.size(), 0.0);
      for (std::int64_t j = 0; j < fd[1]; ++j)
        for (std::int64_t i = 0; i < fd[0]; ++i) {
          const int c = hc[std::size_t(i + fd[0] * j)];
          if (!c) continue;
          const Vec3 f = fg.cell_frame(i, j, 0);
          cnt[std::size_t(c)] += 1.0;
          su[std::size_t(c)] += f[0];
          sv[std::size_t(c)] += f[1];
        }
      int best = 0;
      for (int c = 1; c <= nh; ++c) {
        const double u = su[std::size_t(c)] / cnt[std::size_t(c)],
                     v = sv[std::size_t(c)] / cnt[std::size_t(c)];
        if (!(v > 0.0) || std::abs(u) > L.body_radius_mm) continue;
        if (best == 0 || cnt[std::size_t(c)] > cnt[std::size_t(best)]) best = c;
      }
      if (best != 0 && cnt[std::size_t(best)] > foot_cells) {
        foot_cells = cnt[std::size_t(best)];
        foot.assign(proj.size(), 0);
        for (std::size_t p = 0; p < foot.size(); ++p) foot[p] = hc[p] == best;
        L.closing_voxels = closing;
      }
    }
    return !foot.empty() &&
           std::sqrt(foot_cells * fg.s * fg.s / M_PI) >= o.min_canal_radius_fraction * L.body_radius_mm;
  };
  // First the structure's projection: runs longer than projection_min_run_voxels voxels of the mask (a
  // one-voxel bump of the boundary into the canal, in any slice, no longer shrinks the footprint); where it
  // has no canal (a ring closed only by bridges that thin), every bone cell.
  const int structure_run =
      o.projection_min_run_voxels > 0.0
          ? int(std::floor(o.projection_min_run_voxels * prep.native_coarsest_mm / fg.s + 1e-9)) + 1
          : 1;
  L.projection_run_cells = structure_run;
  bool found = search(project(structure_run));
  if (!found && structure_run > 1) {
    L.projection_run_cells = 1;
    found = search(project(1));
  }
  if (!found) {
    out.status = VertebraRegionsStatus::NoCanal;
    return out;
  }
  Eigen::Vector2d cc(0.0, 0.0);
  std::vector<double> canal_v;
  for (std::int64_t j = 0; j < fd[1]; ++j)
    for (std::int64_t i = 0; i < fd[0]; ++i)
      if (foot[std::size_t(i + fd[0] * j)]) {
        const Vec3 f = fg.cell_frame(i, j, 0);
        cc += Eigen::Vector2d(f[0], f[1]);
        canal_v.push_back(f[1]);
      }
  L.canal_area_mm2 = double(canal_v.size()) * fg.s * fg.s;
  cc /= double(canal_v.size());
  L.canal_front_mm = internal::percentile(canal_v, o.canal_front_percentile);
  std::vector<std::uint8_t> not_foot(foot.size());
  for (std::size_t p = 0; p < foot.size(); ++p) not_foot[p] = !foot[p];
  const std::vector<double> foot_d2 =
      squared_distance_transform(not_foot, {fd[0], fd[1], 1}, Vec3::Constant(fg.s), false);

  // --- body and its height
  // ----------------------------------------------------------------------------------
  std::vector<Vec3> frame_pos(nvox);
  std::vector<double> body_w;
  std::vector<std::uint8_t> is_body(nvox, 0);
  // Crop index → frame mm, one affine map.
  const Mat3 index_to_frame = fg.axes * cg.index_to_world().topLeftCorner<3, 3>();
  const Vec3 index_origin_frame = fg.axes * (cg.index_to_world().topRightCorner<3, 1>() - fg.origin);
  for (std::int64_t k = 0; k < cd[2]; ++k)
    for (std::int64_t j = 0; j < cd[1]; ++j)
      for (std::int64_t i = 0; i < cd[0]; ++i) {
        const std::size_t p = std::size_t(cg.linear_index(i, j, k));
        if (!crop.filled[p]) continue;
        frame_pos[p] = index_to_frame * Vec3(double(i), double(j), double(k)) + index_origin_frame;
        if (out.thick_body[p] && frame_pos[p][1] <= L.canal_front_mm) {
          is_body[p] = 1;
          body_w.push_back(frame_pos[p][2]);
        }
      }
  if (body_w.empty()) {
    out.status = VertebraRegionsStatus::NoRing;
    return out;
  }
  L.arch_w_lo_mm = internal::percentile(body_w, o.body_height_percentile);
  L.arch_w_hi_mm = internal::percentile(body_w, 100.0 - o.body_height_percentile);
  L.canal_centre_mm = fg.to_world(Vec3(cc.x(), cc.y(), 0.5 * (L.arch_w_lo_mm + L.arch_w_hi_mm)));
  L.canal_volume_mm3 = L.canal_area_mm2 * (L.arch_w_hi_mm - L.arch_w_lo_mm);

  // --- ring thickness: rays from the canal's wall outward in the axial slices of the body's height
  // ---------- In every slice, from each boundary cell of the footprint, away from its centre (not toward the
  // body): the first run of bone when it starts at the wall (within two cells), and twice the largest
  // distance of its cells to the background (3-D, at the crop's resolution).
  std::vector<double> ring;
  constexpr int kBins = 16;  // angular sectors around the canal's centre
  std::array<std::vector<double>, kBins> ring_bin;
  auto bin_of = [&](double du, double dv) {
    const double a = std::atan2(dv, du);  // (−π, π]
    return std::clamp(int(std::floor((a + M_PI) / (2.0 * M_PI) * kBins)), 0, kBins - 1);
  };
  {
    auto in_foot = [&](std::int64_t i, std::int64_t j) {
      return i >= 0 && j >= 0 && i < fd[0] && j < fd[1] && foot[std::size_t(i + fd[0] * j)];
    };
    const std::int64_t k_lo =
        std::max<std::int64_t>(0, std::int64_t(std::ceil((L.arch_w_lo_mm - fg.lo[2]) / fg.s)));
    const std::int64_t k_hi =
        std::min<std::int64_t>(fd[2] - 1, std::int64_t(std::floor((L.arch_w_hi_mm - fg.lo[2]) / fg.s)));
    const double step = 0.5 * fg.s;
    const double reach = fg.s * double(fd[0] + fd[1]);
    for (std::int64_t k = k_lo; k <= k_hi; ++k)
      for (std::int64_t j = 0; j < fd[1]; ++j)
        for (std::int64_t i = 0; i < fd[0]; ++i) {
          if (!in_foot(i, j)) continue;
          if (in_foot(i - 1, j) && in_foot(i + 1, j) && in_foot(i, j - 1) && in_foot(i, j + 1)) continue;
          const Vec3 f = fg.cell_frame(i, j, k);
          Eigen::Vector2d d(f[0] - cc.x(), f[1] - cc.y());
          if (d.norm() < 1e-9) continue;
          d.normalize();
          if (d.y() < -0.5) continue;  // toward the body
          bool started = false;
          double emax = 0.0, gap = 0.0;
          for (double t = step; t < reach; t += step) {
            const Vec3 q(f[0] + t * d.x(), f[1] + t * d.y(), f[2]);
            const std::int64_t a = std::llround((q[0] - fg.lo[0]) / fg.s),
                               b = std::llround((q[1] - fg.lo[1]) / fg.s);
            if (a < 0 || b < 0 || a >= fd[0] || b >= fd[1]) break;
            if (fbone[std::size_t(fg.index(a, b, k))]) {
              started = true;
              const std::int64_t c = crop_cell(frame_to_index * q + frame_origin_index);
              if (c >= 0) emax = std::max(emax, edt2[std::size_t(c)]);
            } else if (started) {
              break;
            } else if (!in_foot(a, b)) {
              gap += step;
              if (gap > 2.0 * fg.s) break;  // no wall here: this slice's ring is open in this direction
            }
          }
          if (started) {
            ring.push_back(2.0 * std::sqrt(emax));
            ring_bin[std::size_t(bin_of(d.x(), d.y()))].push_back(2.0 * std::sqrt(emax));
          }
        }
  }
  L.ring_rays = std::int64_t(ring.size());
  if (ring.empty()) {
    out.status = VertebraRegionsStatus::NoRing;
    return out;
  }
  // Interquartile mean: robust to the rays that run along a process, and continuous (a median of
  // voxel-quantised distances jumps by whole voxels).
  std::sort(ring.begin(), ring.end());
  {
    const std::size_t n = ring.size(), q1 = n / 4, q3 = n - n / 4;
    double sum = 0.0;
    for (std::size_t k = q1; k < q3; ++k) sum += ring[k];
    L.ring_thickness_mm = sum / double(q3 - q1);
  }
  const double t = L.ring_thickness_mm;
  // The ring's local thickness per sector (pedicles are wider than laminae): the median of its rays, or t
  // where fewer than kMinSectorRays rays measured it (toward the body, or an open side of the ring).
  constexpr std::size_t kMinSectorRays = 5;
  L.ring_sector_thickness_mm.assign(kBins, t);
  for (int b = 0; b < kBins; ++b)
    if (ring_bin[std::size_t(b)].size() >= kMinSectorRays)
      L.ring_sector_thickness_mm[std::size_t(b)] = internal::percentile(ring_bin[std::size_t(b)], 50.0);

  // --- regions
  // ----------------------------------------------------------------------------------------------
  std::vector<std::uint8_t> rest(nvox, 0), arch(nvox, 0);
  // The canal's wall lies half a cell beyond its last cell: a ring of thickness t reaches t + s/2 from it.
  const auto [t_min, t_max] =
      std::minmax_element(L.ring_sector_thickness_mm.begin(), L.ring_sector_thickness_mm.end());
  const double tl_min = *t_min + 0.5 * fg.s, tl_max = *t_max + 0.5 * fg.s;
  for (std::size_t p = 0; p < nvox; ++p) {
    if (!crop.filled[p]) continue;
    if (is_body[p]) {
      out.region[p] = 0;
      continue;
    }
    rest[p] = 1;
    const Vec3& f = frame_pos[p];
    const Index3 c = fg.nearest_cell(f);
    const double d2 = foot_d2[std::size_t(c[0] + fd[0] * c[1])];
    const double dw = std::max({0.0, L.arch_w_lo_mm - f[2], f[2] - L.arch_w_hi_mm});
    const double r2 = d2 + dw * dw;
    // The sector's thickness (an atan2) only where it decides.
    bool a = r2 <= tl_min * tl_min;
    if (!a && r2 <= tl_max * tl_max) {
      const double tl =
          L.ring_sector_thickness_mm[std::size_t(bin_of(f[0] - cc.x(), f[1] - cc.y()))] + 0.5 * fg.s;
      a = r2 <= tl * tl;
    }
    out.region[p] = a ? 1 : 2;
    arch[p] = a;
  }
  // Pieces of the rest that touch no arch voxel but the body: attached to the body only.
  std::vector<int> comp;
  internal::connected_components(rest, cd, false, comp);
  int ncomp = 0;
  for (int c : comp) ncomp = std::max(ncomp, c);
  // A piece that touches neither (a fragment of a process that noise or a gap of the mask cut off) stays a
  // process: measured, TotalSegmentator's transverse processes at 3 mm under boundary noise became body.
  std::vector<std::uint8_t> has_arch(std::size_t(ncomp) + 1, 0), touches_body(std::size_t(ncomp) + 1, 0);
  for (std::size_t p = 0; p < nvox; ++p)
    if (arch[p]) has_arch[std::size_t(comp[p])] = 1;
  for (std::int64_t k = 0; k < cd[2]; ++k)
    for (std::int64_t j = 0; j < cd[1]; ++j)
      for (std::int64_t i = 0; i < cd[0]; ++i) {
        const std::size_t p = std::size_t(i + cd[0] * (j + cd[1] * k));
        if (!rest[p] || touches_body[std::size_t(comp[p])]) continue;
        const bool body = (i > 0 && out.region[p - 1] == 0) || (i + 1 < cd[0] && out.region[p + 1] == 0) ||
                          (j > 0 && out.region[p - std::size_t(cd[0])] == 0) ||
                          (j + 1 < cd[1] && out.region[p + std::size_t(cd[0])] == 0) ||
                          (k > 0 && out.region[p - std::size_t(cd[0] * cd[1])] == 0) ||
                          (k + 1 < cd[2] && out.region[p + std::size_t(cd[0] * cd[1])] == 0);
        if (body) touches_body[std::size_t(comp[p])] = 1;
      }
  for (std::size_t p = 0; p < nvox; ++p)
    if (rest[p] && !has_arch[std::size_t(comp[p])] && touches_body[std::size_t(comp[p])]) out.region[p] = 0;
  for (std::size_t p = 0; p < nvox; ++p)
    if (crop.label[p] && out.region[p] >= 0) ++out.region_voxels[std::size_t(out.region[p])];
  out.status = VertebraRegionsStatus::Ok;
  return out;
}

}  // namespace

}  // namespace osteomap
