#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/LU>
#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>
#include <random>

#include "internal/loops.h"
#include "internal/phantom_random.h"
#include "osteomap/algorithms/phantom.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/labels.h"
#include "osteomap/core/orientation.h"

namespace osteomap {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr std::int64_t kMaxPhantomVoxels = std::int64_t(1) << 27;
constexpr double kMaxSpacingMm = 5.0;
constexpr double kFractureAnteriorRatio = 0.55;  // anterior / posterior body height of a fractured vertebra
constexpr double kSoftMarginMm = 10.0;           // soft tissue between the vertebrae's extent and the fat
constexpr double kAirMarginMm = 4.0;             // air between the body outline and the field of view's edge
constexpr double kDiscMarginMm = 8.0;            // disc column above L1 and below L5 inside the field of view
constexpr int kFirstLabel = 20;                  // L1 in VerSe
constexpr int kVertebrae = 5;                    // L1 … L5

const char* const kFiles[] = {"phantom_ct.nii.gz", "phantom_seg-vert_msk.nii.gz",
                              "phantom_seg-regions_msk.nii.gz", "phantom_seg-subreg_ctd.json",
                              "phantom.json"};

// ------------------------------------------------------------------------------------------- primitives

//! Approximate signed distance to the ellipse x²/a² + y²/b² = 1 (first order: g/|∇g|, exact on the axes);
//! its sign is exact.
double ellipse_sdf(double x, double y, double a, double b) {
  const double u = x / a, v = y / b, su = u / a, sv = v / b;
  const double k0 = std::sqrt(u * u + v * v);
  const double k1 = std::sqrt(su * su + sv * sv);
  if (k1 < 1e-12) return -std::min(a, b);
  return k0 * (k0 - 1.0) / k1;
}

struct Aabb {
  Vec3 lo = Vec3::Constant(std::numeric_limits<double>::infinity());
  Vec3 hi = Vec3::Constant(-std::numeric_limits<double>::infinity());
  //! True when nothing inside the box can have an SDF below `best` at p. The SDF of a shape inside the box
  //! is at least p's distance to the box when p is outside it; inside the box there is no such bound.
  bool cannot_beat(const Vec3& p, double best) const {
    const double d2 = (lo - p).cwiseMax(p - hi).cwiseMax(0.0).squaredNorm();
    if (d2 == 0.0) return false;
    return best <= 0.0 || d2 >= best * best;
  }
  void add(const Aabb& o) {
    lo = lo.cwiseMin(o.lo);
    hi = hi.cwiseMax(o.hi);
  }
};

//! Box with rounded edges, any orientation: columns of `axes` are its local x, y, z directions.
struct RoundedBox {
  Vec3 centre;
  Mat3 axes_t;  // transposed rotation (world → box frame)
  Vec3 inner;   // half extents minus the radius
  double radius = 0.0;
  PhantomRegion region = PhantomRegion::Arch;
  Aabb box;

  RoundedBox(const Vec3& c, const Mat3& axes, const Vec3& half, double r, PhantomRegion reg)
      : centre(c), axes_t(axes.transpose()), inner(half - Vec3::Constant(r)), radius(r), region(reg) {
    const Vec3 ext = axes.cwiseAbs() * half;
    box.lo = c - ext;
    box.hi = c + ext;
  }
  double sdf(const Vec3& p) const {
    const Vec3 d = (axes_t * (p - centre)).cwiseAbs() - inner;
    return d.cwiseMax(0.0).norm() + std::min(d.maxCoeff(), 0.0) - radius;
  }
};

//! Vertebral body: an elliptic cylinder (semi-axes a, b_ant) with a flat posterior wall at y = −post, height
//! 2h, rims rounded by r; optionally cut by the tilted superior endplate z ≤ h + s·(y + post).
struct Body {
  double a_in = 0, b_in = 0, post = 0, post_in = 0, h = 0, r = 0;
  bool wedge = false;
  double s = 0.0, inv_norm = 1.0;
  Aabb box;

  //! SDF of the cross-section shrunk by r (the body's outline is its r-offset).
  double section(double x, double y) const { return std::max(ellipse_sdf(x, y, a_in, b_in), -(y + post_in)); }
  double sdf(const Vec3& p) const {
    const double d2 = section(p.x(), p.y());
    const double dz = std::abs(p.z()) - (h - r);
    const double ox = std::max(d2, 0.0), oz = std::max(dz, 0.0);
    double d = std::min(std::max(d2, dz), 0.0) + std::sqrt(ox * ox + oz * oz) - r;
    if (wedge) d = std::max(d, (p.z() - h - s * (p.y() + post)) * inv_norm);
    return d;
  }
};

//! One vertebra's shape in its own frame.
struct Shape {
  Body body;
  std::vector<RoundedBox> bars;  // pedicles, lamina, spinous and transverse processes
  Aabb box;

  struct Eval {
    double v;      // vertebra SDF (exact when < cap, else ≥ cap)
    double body;   // body SDF (same rule)
    double other;  // min SDF of the other parts (same rule)
    PhantomRegion region;
  };
  //! Every SDF value below `cap` is exact; larger ones are reported as some value ≥ cap, so parts whose
  //! bounding box is farther than cap (or than the best part so far) are skipped.
  Eval eval(const Vec3& q, double cap) const {
    Eval e{cap, cap, cap, PhantomRegion::None};
    if (!body.box.cannot_beat(q, cap)) e.body = body.sdf(q);
    for (const RoundedBox& b : bars) {
      if (b.box.cannot_beat(q, e.other)) continue;
      const double d = b.sdf(q);
      if (d < e.other) {
        e.other = d;
        e.region = b.region;
      }
    }
    if (e.body <= e.other) {
      e.v = e.body;
      e.region = PhantomRegion::Body;
    } else {
      e.v = e.other;
    }
    return e;
  }
};

Mat3 frame(const Vec3& ex, const Vec3& ey) {
  Mat3 m;
  m.col(0) = ex.normalized();
  m.col(1) = ey.normalized();
  m.col(2) = m.col(0).cross(m.col(1));
  return m;
}

Shape build_shape(const VertebraDimensions& d) {
  Shape s;
  Body& b = s.body;
  const double a = d.body_width / 2;
  b.r = d.body_edge_radius;
  b.h = d.body_height / 2;
  b.a_in = a - b.r;
  b.b_in = d.body_anterior - b.r;
  b.post = d.body_posterior;
  b.post_in = d.body_posterior - b.r;
  b.wedge = d.body_anterior_height < d.body_height;
  if (b.wedge) {
    b.s = (d.body_anterior_height - d.body_height) / (d.body_anterior + d.body_posterior);
    b.inv_norm = 1.0 / std::sqrt(1.0 + b.s * b.s);
  }
  b.box.lo = Vec3(-a, -d.body_posterior, -b.h);
  b.box.hi = Vec3(a, d.body_anterior, b.h);
  s.box = b.box;

  const double r = d.part_edge_radius;
  const double px = d.canal_width / 2 + d.pedicle_width / 2;  // pedicle axis, x
  const double y_wall = -d.body_posterior;
  const double y_lamina = y_wall - d.canal_depth - d.lamina_thickness / 2;  // lamina centre line, y
  // Pedicles: from 6 mm inside the body to the lamina's centre line.
  const double y0 = y_wall + 6.0;
  for (int side : {-1, 1})
    s.bars.emplace_back(Vec3(side * px, (y0 + y_lamina) / 2, d.pedicle_z), Mat3::Identity(),
                        Vec3(d.pedicle_width / 2, (y0 - y_lamina) / 2, d.pedicle_height / 2), r,
                        PhantomRegion::Arch);
  // Lamina: closes the canal between the pedicles' outer faces.
  s.bars.emplace_back(Vec3(0, y_lamina, d.lamina_z), Mat3::Identity(),
                      Vec3(px + d.pedicle_width / 2, d.lamina_thickness / 2, d.lamina_height / 2), r,
                      PhantomRegion::Arch);
  // Spinous process: from the lamina's centre line, posterior and tilted inferior.
  {
    const double t = d.spinous_tilt_deg * kPi / 180;
    const Vec3 u(0, -std::cos(t), -std::sin(t));
    const double len = d.spinous_length + d.lamina_thickness / 2;
    s.bars.emplace_back(Vec3(0, y_lamina, d.lamina_z) + u * (len / 2), frame(u, Vec3::UnitX()),
                        Vec3(len / 2, d.spinous_width / 2, d.spinous_height / 2), r,
                        PhantomRegion::Processes);
  }
  // Transverse processes: from the pedicle–lamina junction, lateral and swept posterior.
  for (int side : {-1, 1}) {
    const double t = d.transverse_tilt_deg * kPi / 180;
    const Vec3 u(side * std::cos(t), -std::sin(t), 0);
    const Vec3 across = Vec3::UnitZ().cross(u);
    const double len = d.transverse_length + d.pedicle_width / 2;
    s.bars.emplace_back(Vec3(side * px, y_lamina + 1.0, d.pedicle_z) + u * (len / 2), frame(u, across),
                        Vec3(len / 2, d.transverse_thickness / 2, d.transverse_height / 2), r,
                        PhantomRegion::Processes);
  }
  for (const RoundedBox& bar : s.bars) s.box.add(bar.box);
  return s;
}

//! Volume and centroid of the body part, by exact column lengths on a 0.05 mm raster of the cross-section.
void body_moments(const Body& b, double a, double b_ant, double& volume, Vec3& centroid) {
  const double step = 0.05;
  const int nx = int(std::ceil(2 * a / step)), ny = int(std::ceil((b.post + b_ant) / step));
  double v = 0, mx = 0, my = 0, mz = 0;
  for (int jy = 0; jy < ny; ++jy) {
    const double y = -b.post + (jy + 0.5) * step;
    double rv = 0, rx = 0, rz = 0;
    for (int ix = 0; ix < nx; ++ix) {
      const double x = -a + (ix + 0.5) * step;
      const double d2 = b.section(x, y);
      if (d2 >= b.r) continue;
      const double e = std::max(d2, 0.0);
      const double half = b.h - b.r + std::sqrt(b.r * b.r - e * e);
      const double lo = -half;
      double hi = half;
      if (b.wedge) hi = std::min(hi, b.h + b.s * (y + b.post));
      if (hi <= lo) continue;
      const double len = hi - lo;
      rv += len;
      rx += x * len;
      rz += 0.5 * (lo + hi) * len;
    }
    v += rv;
    mx += rx;
    my += y * rv;
    mz += rz;
  }
  volume = v * step * step;
  centroid = Vec3(mx / v, my / v, mz / v);
}

struct Bands {
  double t1 = 0, t2 = 0, agreement = 0;
};

//! Distance thresholds T1 ≤ T2 that best separate body | arch | processes by distance from `centre` on the
//! shape's surface: area-weighted samples (|SDF| < ε on a 0.5 mm lattice, each standing for lattice³/2ε of
//! area), a 0.05 mm distance histogram per part, and the maximising pair (middle of the optimal plateau).
Bands design_bands(const Shape& shape, const Vec3& centre) {
  const double fine = 0.5, eps = 0.5, bin = 0.05;
  const int per = 4;  // fine samples per block edge
  const double block = fine * per;
  const Vec3 lo = shape.box.lo - Vec3::Constant(1.0) + Vec3(0.1234, 0.2345, 0.3456);  // off the parts' faces
  const Vec3 ext = shape.box.hi - lo + Vec3::Constant(1.0);
  const int nb[3] = {int(std::ceil(ext[0] / block)), int(std::ceil(ext[1] / block)),
                     int(std::ceil(ext[2] / block))};
  double max_d = 0;
  for (int c = 0; c < 8; ++c) {
    const Vec3 corner((c & 1) ? lo[0] + nb[0] * block : lo[0], (c & 2) ? lo[1] + nb[1] * block : lo[1],
                      (c & 4) ? lo[2] + nb[2] * block : lo[2]);
    max_d = std::max(max_d, (corner - centre).norm());
  }
  const int nbins = int(max_d / bin) + 2;
  // Counts per block layer, summed afterwards: integer sums, so the result is independent of scheduling.
  std::vector<std::vector<std::int64_t>> layers(static_cast<std::size_t>(nb[2]));
  const double skip =
      1.5 * 0.5 * block * std::sqrt(3.0) + eps;  // 1.5 = safety on the SDFs' Lipschitz constant
  tbb::parallel_for(tbb::blocked_range<int>(0, nb[2]), [&](const tbb::blocked_range<int>& range) {
    for (int bz = range.begin(); bz != range.end(); ++bz) {
      std::vector<std::int64_t> h(std::size_t(3 * nbins), 0);
      for (int by = 0; by < nb[1]; ++by)
        for (int bx = 0; bx < nb[0]; ++bx) {
          const Vec3 c = lo + Vec3(bx + 0.5, by + 0.5, bz + 0.5) * block;
          if (std::abs(shape.eval(c, skip + 1.0).v) > skip) continue;
          for (int fz = 0; fz < per; ++fz)
            for (int fy = 0; fy < per; ++fy)
              for (int fx = 0; fx < per; ++fx) {
                const Vec3 p =
                    lo + Vec3(bx * per + fx + 0.5, by * per + fy + 0.5, bz * per + fz + 0.5) * fine;
                const Shape::Eval e = shape.eval(p, eps + 1.0);
                if (std::abs(e.v) >= eps) continue;
                const int part = int(e.region) - 1;
                const int k = std::min(nbins - 1, int((p - centre).norm() / bin));
                ++h[std::size_t(part * nbins + k)];
              }
        }
      layers[std::size_t(bz)] = std::move(h);
    }
  });
  std::vector<std::int64_t> hist(std::size_t(3 * nbins), 0);
  for (const auto& h : layers)
    for (std::size_t i = 0; i < h.size(); ++i) hist[i] += h[i];
  // Cumulative counts below bin edge t (t = 0..nbins).
  std::vector<std::int64_t> cb(std::size_t(nbins + 1), 0), ca(cb), cp(cb);
  for (int t = 0; t < nbins; ++t) {
    cb[std::size_t(t + 1)] = cb[std::size_t(t)] + hist[std::size_t(t)];
    ca[std::size_t(t + 1)] = ca[std::size_t(t)] + hist[std::size_t(nbins + t)];
    cp[std::size_t(t + 1)] = cp[std::size_t(t)] + hist[std::size_t(2 * nbins + t)];
  }
  const std::int64_t total = cb.back() + ca.back() + cp.back();
  const std::int64_t p_total = cp.back();
  // agreement(t1, t2) = [cb − ca](t1) + [ca − cp](t2) + P, for t1 ≤ t2.
  auto g1 = [&](int t) { return cb[std::size_t(t)] - ca[std::size_t(t)]; };
  auto g2 = [&](int t) { return ca[std::size_t(t)] - cp[std::size_t(t)]; };
  std::vector<std::int64_t> best_g1(std::size_t(nbins + 1));
  std::int64_t run = std::numeric_limits<std::int64_t>::min();
  for (int t = 0; t <= nbins; ++t) best_g1[std::size_t(t)] = run = std::max(run, g1(t));
  std::int64_t best = std::numeric_limits<std::int64_t>::min();
  for (int t = 0; t <= nbins; ++t) best = std::max(best, best_g1[std::size_t(t)] + g2(t));
  // Middle of the first plateau of optimal T2, then of optimal T1 for it.
  auto plateau_mid = [&](auto&& score, int from, int to) {
    int first = -1, last = -1;
    for (int t = from; t <= to; ++t) {
      if (score(t) == best) {
        if (first < 0) first = t;
        last = t;
      } else if (first >= 0) {
        break;
      }
    }
    return 0.5 * (first + last);
  };
  const double t2_mid = plateau_mid([&](int t) { return best_g1[std::size_t(t)] + g2(t); }, 0, nbins);
  const int t2_edge = int(std::floor(t2_mid));
  const double t1_mid = plateau_mid([&](int t) { return g1(t) + g2(t2_edge); }, 0, t2_edge);
  Bands out;
  out.t1 = t1_mid * bin;
  out.t2 = t2_mid * bin;
  out.agreement = total > 0 ? double(best + p_total) / double(total) : 0.0;
  return out;
}

// ------------------------------------------------------------------------------------------------ noise

using internal::splitmix64;

// ------------------------------------------------------------------------------------------------ options

std::string num(double v) {
  return internal::format_number(v, "%.6g");
}

std::string upper_trim(const std::string& s) {
  std::string out;
  for (char c : s)
    if (!std::isspace(static_cast<unsigned char>(c)))
      out += char(std::toupper(static_cast<unsigned char>(c)));
  return out;
}

//! Index 0..4 of "L1".."L5". \throw InvalidInput naming the value and the option.
int vertebra_index(const std::string& name, const char* option) {
  const std::string n = upper_trim(name);
  for (int i = 0; i < kVertebrae; ++i)
    if (n == "L" + std::to_string(i + 1)) return i;
  throw InvalidInput(std::string("phantom: unknown vertebra '") + name + "' in " + option +
                     " (the spine phantom has L1, L2, L3, L4, L5)");
}

void check_grid_size(const Grid& g) {
  if (g.size() > kMaxPhantomVoxels)
    throw InvalidInput("phantom: grid " + g.dims_string() + " has " + std::to_string(g.size()) +
                       " voxels, more than the 2^27 allowed (use a coarser spacing)");
}

//! World box holding the whole phantom, and the body outline, for the fixed vertebra dimensions.
SpinePhantomLayout make_layout() {
  SpinePhantomLayout L;
  const Shape s = build_shape(VertebraDimensions{});
  const double top = L.pitch_mm * (kVertebrae - 1) / 2;  // L1 origin z; L3 at the world origin
  const double semi_x = std::max(-s.box.lo.x(), s.box.hi.x()) + kSoftMarginMm + L.fat_mm;
  const double yc = 0.5 * (s.box.lo.y() + s.box.hi.y());
  const double semi_y = 0.5 * (s.box.hi.y() - s.box.lo.y()) + kSoftMarginMm + L.fat_mm;
  L.torso_centre_mm = Vec3(0, yc, 0);
  L.torso_semi_x_mm = semi_x;
  L.torso_semi_y_mm = semi_y;
  L.fov_mm[0] = Vec3(-semi_x - kAirMarginMm, yc - semi_y - kAirMarginMm, -top + s.box.lo.z() - kDiscMarginMm);
  L.fov_mm[1] = Vec3(semi_x + kAirMarginMm, yc + semi_y + kAirMarginMm, top + s.box.hi.z() + kDiscMarginMm);
  return L;
}

const SpinePhantomLayout& layout_constant() {
  static const SpinePhantomLayout L = make_layout();
  return L;
}

}  // namespace

// ------------------------------------------------------------------------------------------------ model

struct SpinePhantomModel::Impl {
  SpinePhantomOptions options;
  Grid grid;
  SpinePhantomLayout layout;
  std::vector<PhantomVertebra> info;
  std::vector<Shape> shapes;  // per vertebra, local frame
  std::vector<Vec3> origins;  // world
  std::vector<Aabb> world_boxes;
  Body section;                   // cross-section of the discs (healthy body)
  double margin = 0;              // partial-volume decision distance, mm
  std::vector<Vec3> sub_offsets;  // world offsets of the sub-samples

  struct Probe {
    int vert = -1;
    Shape::Eval e{0, 0, 0, PhantomRegion::None};
    double disc = 0;
    double torso = 0;
  };

  //! Everything at p; `outline`, when given, holds the (disc, torso) SDFs at p, which depend on x, y only.
  Probe probe(const Vec3& p, double cap, const std::array<double, 2>* outline = nullptr) const {
    Probe r;
    r.e = Shape::Eval{cap, cap, cap, PhantomRegion::None};
    for (std::size_t i = 0; i < shapes.size(); ++i) {
      if (world_boxes[i].cannot_beat(p, r.e.v)) continue;
      const Shape::Eval e = shapes[i].eval(p - origins[i], r.e.v);
      if (e.v < r.e.v) {
        r.e = e;
        r.vert = int(i);
      }
    }
    if (outline) {
      r.disc = (*outline)[0];
      r.torso = (*outline)[1];
    } else {
      r.disc = disc_sdf(p);
      r.torso = torso_sdf(p);
    }
    return r;
  }

  double disc_sdf(const Vec3& p) const { return section.section(p.x(), p.y()) - section.r; }
  double torso_sdf(const Vec3& p) const {
    const Vec3& tc = layout.torso_centre_mm;
    return ellipse_sdf(p.x() - tc.x(), p.y() - tc.y(), layout.torso_semi_x_mm, layout.torso_semi_y_mm);
  }

  //! Mean HU over the sub-samples of the voxel centred at p (probe r). Only what can change within `margin`
  //! of p is evaluated again: the vertebrae whose box is that near, the disc and body outlines when near.
  double supersample(const Vec3& p, const Probe& r) const {
    const double m = margin;
    int cand[kVertebrae];
    int nc = 0;
    if (r.e.v < m)
      for (std::size_t i = 0; i < shapes.size(); ++i)
        if (!world_boxes[i].cannot_beat(p, m)) cand[nc++] = int(i);
    const bool outside = r.e.v > -m;
    const bool disc_varies = outside && std::abs(r.disc) < m;
    const bool torso_varies =
        outside && r.disc > -m && (std::abs(r.torso) < m || std::abs(r.torso + layout.fat_mm) < m);
    double sum = 0;
    for (const Vec3& off : sub_offsets) {
      const Vec3 q = p + off;
      Probe s;
      s.e = Shape::Eval{1e-9, 1e-9, 1e-9, PhantomRegion::None};
      for (int c = 0; c < nc; ++c) {
        const Shape::Eval e = shapes[std::size_t(cand[c])].eval(q - origins[std::size_t(cand[c])], s.e.v);
        if (e.v < s.e.v) {
          s.e = e;
          s.vert = cand[c];
        }
      }
      if (s.e.v >= 0) {
        s.disc = disc_varies ? disc_sdf(q) : r.disc;
        s.torso = torso_varies ? torso_sdf(q) : r.torso;
      }
      sum += hu(s);
    }
    return sum / double(sub_offsets.size());
  }

  PhantomTissue tissue(const Probe& r) const {
    if (r.e.v < 0)
      return r.e.v > -info[std::size_t(r.vert)].dims.cortical_thickness ? PhantomTissue::Cortical
                                                                        : PhantomTissue::Cancellous;
    if (r.disc < 0) return PhantomTissue::Disc;
    if (r.torso < -layout.fat_mm) return PhantomTissue::SoftTissue;
    if (r.torso < 0) return PhantomTissue::Fat;
    return PhantomTissue::Air;
  }

  double hu(const Probe& r) const {
    switch (tissue(r)) {
      case PhantomTissue::Cortical:
        return PhantomHU::cortical;
      case PhantomTissue::Cancellous: {
        const PhantomVertebra& v = info[std::size_t(r.vert)];
        return r.e.region == PhantomRegion::Body ? v.body_cancellous_hu : v.cancellous_hu;
      }
      case PhantomTissue::Disc:
        return PhantomHU::disc;
      case PhantomTissue::SoftTissue:
        return PhantomHU::soft_tissue;
      case PhantomTissue::Fat:
        return PhantomHU::fat;
      case PhantomTissue::Air:
        break;
    }
    return PhantomHU::air;
  }

  //! True when a tissue boundary may pass within `margin` of the point.
  bool near_boundary(const Probe& r) const {
    const double m = margin;
    if (std::abs(r.e.v) < m) return true;
    if (r.e.v < 0) {
      const PhantomVertebra& v = info[std::size_t(r.vert)];
      if (std::abs(r.e.v + v.dims.cortical_thickness) < m) return true;
      // The compacted body of a fractured vertebra meets the arch's cancellous bone where the body's SDF and
      // the other parts' SDF are equal; their difference is 2-Lipschitz.
      return v.body_cancellous_hu != v.cancellous_hu && r.e.v < -v.dims.cortical_thickness + m &&
             std::abs(r.e.body - r.e.other) < 2 * m;
    }
    if (std::abs(r.disc) < m) return true;
    if (r.disc < 0) return false;
    return std::abs(r.torso) < m || std::abs(r.torso + layout.fat_mm) < m;
  }
};

SpinePhantomModel::SpinePhantomModel(const SpinePhantomOptions& options) {
  auto impl = std::make_shared<Impl>();
  impl->options = options;
  const SpinePhantomOptions& o = impl->options;
  if (!std::isfinite(o.noise_hu) || o.noise_hu < 0)
    throw InvalidInput("phantom: noise must be a finite number of HU >= 0, not " + num(o.noise_hu));
  if (o.supersampling < 1 || o.supersampling > 5)
    throw InvalidInput("phantom: supersampling must be 1–5, not " + std::to_string(o.supersampling));
  bool osteoporotic[kVertebrae] = {}, fractured[kVertebrae] = {};
  for (const std::string& n : o.osteoporotic) osteoporotic[vertebra_index(n, "the osteoporotic list")] = true;
  for (const std::string& n : o.fractured) fractured[vertebra_index(n, "the fracture list")] = true;
  impl->layout = layout_constant();
  if (o.grid) {
    check_grid_size(*o.grid);
    impl->grid = *o.grid;
  } else {
    for (int d = 0; d < 3; ++d)
      if (!std::isfinite(o.spacing_mm[d]) || !(o.spacing_mm[d] > 0) || o.spacing_mm[d] > kMaxSpacingMm)
        throw InvalidInput("phantom: spacing must be finite and in (0, 5] mm along each axis, not " +
                           num(o.spacing_mm[d]) + " mm along axis " + std::to_string(d));
    impl->grid = spine_phantom_grid(o.spacing_mm.asDiagonal());
  }
  impl->options.grid = impl->grid;

  // Shapes: one healthy and (when needed) one fractured, with their ground truth.
  VertebraDimensions healthy_dims;
  VertebraDimensions fractured_dims;
  fractured_dims.body_anterior_height = kFractureAnteriorRatio * fractured_dims.body_height;
  struct Truth {
    Shape shape;
    double volume = 0;
    Vec3 centroid;
    Bands bands;
  };
  auto truth = [](const VertebraDimensions& d) {
    Truth t;
    t.shape = build_shape(d);
    body_moments(t.shape.body, d.body_width / 2, d.body_anterior, t.volume, t.centroid);
    t.bands = design_bands(t.shape, t.centroid);
    return t;
  };
  const Truth healthy = truth(healthy_dims);
  Truth broken;
  if (std::any_of(std::begin(fractured), std::end(fractured), [](bool b) { return b; }))
    broken = truth(fractured_dims);

  impl->section = healthy.shape.body;
  const double top = impl->layout.pitch_mm * (kVertebrae - 1) / 2;
  for (int i = 0; i < kVertebrae; ++i) {
    const Truth& t = fractured[i] ? broken : healthy;
    PhantomVertebra v;
    v.label = kFirstLabel + i;
    v.name = *label_name(v.label, LabelConvention::Verse);
    v.osteoporotic = osteoporotic[i];
    v.fractured = fractured[i];
    v.origin_mm = Vec3(0, 0, top - i * impl->layout.pitch_mm);
    v.body_centroid_mm = v.origin_mm + t.centroid;
    v.body_centroid_voxel = impl->grid.to_index(v.body_centroid_mm);
    v.body_volume_mm3 = t.volume;
    v.t1_mm = t.bands.t1;
    v.t2_mm = t.bands.t2;
    v.band_agreement = t.bands.agreement;
    v.cancellous_hu = v.osteoporotic ? PhantomHU::cancellous_osteoporotic : PhantomHU::cancellous;
    v.body_cancellous_hu = v.fractured ? v.cancellous_hu * kFractureCompaction : v.cancellous_hu;
    v.dims = fractured[i] ? fractured_dims : healthy_dims;
    impl->info.push_back(v);
    impl->shapes.push_back(t.shape);
    impl->origins.push_back(v.origin_mm);
    Aabb wb = t.shape.box;
    wb.lo += v.origin_mm;
    wb.hi += v.origin_mm;
    impl->world_boxes.push_back(wb);
  }

  // Partial volume: a voxel is sub-sampled when a tissue boundary may pass within `margin` of its centre,
  // the distance of its farthest sub-sample plus 0.1 mm for the approximate ellipse distances. Any other
  // voxel's sub-samples all lie in its centre's tissue, so its mean is the centre's value.
  const Mat3 l = impl->grid.linear();
  const int n = o.supersampling;
  double reach = 0;
  for (int sz = 0; sz < n; ++sz)
    for (int sy = 0; sy < n; ++sy)
      for (int sx = 0; sx < n; ++sx) {
        impl->sub_offsets.push_back(l *
                                    Vec3((sx + 0.5) / n - 0.5, (sy + 0.5) / n - 0.5, (sz + 0.5) / n - 0.5));
        reach = std::max(reach, impl->sub_offsets.back().norm());
      }
  impl->margin = reach + 0.1;
  impl_ = std::move(impl);
}

SpinePhantomModel::~SpinePhantomModel() = default;
SpinePhantomModel::SpinePhantomModel(const SpinePhantomModel&) = default;
SpinePhantomModel& SpinePhantomModel::operator=(const SpinePhantomModel&) = default;

const SpinePhantomOptions& SpinePhantomModel::options() const {
  return impl_->options;
}
const Grid& SpinePhantomModel::grid() const {
  return impl_->grid;
}
const std::vector<PhantomVertebra>& SpinePhantomModel::vertebrae() const {
  return impl_->info;
}
const SpinePhantomLayout& SpinePhantomModel::layout() const {
  return impl_->layout;
}

PhantomPoint SpinePhantomModel::evaluate(const Vec3& p) const {
  const Impl::Probe r = impl_->probe(p, 1e6);
  PhantomPoint out;
  out.sdf_mm = r.e.v;
  out.tissue = impl_->tissue(r);
  out.hu = impl_->hu(r);
  if (r.e.v < 0) {
    out.label = impl_->info[std::size_t(r.vert)].label;
    out.region = r.e.region;
  }
  return out;
}

SpinePhantom SpinePhantomModel::sample() const {
  const Impl& m = *impl_;
  const Grid& g = m.grid;
  SpinePhantom out;
  out.ct = ImageVolume(g);
  out.labels = LabelVolume(g);
  out.regions = Volume<std::uint8_t>(g);
  out.vertebrae = m.info;
  out.options = m.options;
  out.layout = m.layout;
  const std::int64_t nx = g.nx(), ny = g.ny();
  const double cap = m.margin + 1e-9;
  const double sigma = m.options.noise_hu;
  const std::uint64_t seed = splitmix64(m.options.seed);
  // When array axis 2 runs along world z (the default grid), the disc and body outlines are the same in every
  // slice: evaluate them once per (i, j).
  const Mat3 lin = g.linear();
  std::vector<std::array<double, 2>> outlines;
  if (lin(0, 2) == 0.0 && lin(1, 2) == 0.0) {
    outlines.resize(std::size_t(nx * ny));
    for (std::int64_t j = 0; j < ny; ++j)
      for (std::int64_t i = 0; i < nx; ++i) {
        const Vec3 p = g.to_world(i, j, 0);
        outlines[std::size_t(i + nx * j)] = {m.disc_sdf(p), m.torso_sdf(p)};
      }
  }
  tbb::parallel_for(
      tbb::blocked_range<std::int64_t>(0, g.nz()), [&](const tbb::blocked_range<std::int64_t>& range) {
        for (std::int64_t k = range.begin(); k != range.end(); ++k) {
          const std::size_t base = std::size_t(g.linear_index(0, 0, k));
          for (std::int64_t j = 0; j < ny; ++j)
            for (std::int64_t i = 0; i < nx; ++i) {
              const std::size_t idx = base + std::size_t(i + nx * j);
              const Vec3 p = g.to_world(i, j, k);
              const Impl::Probe r =
                  m.probe(p, cap, outlines.empty() ? nullptr : &outlines[std::size_t(i + nx * j)]);
              double value;
              if (m.near_boundary(r)) {
                value = m.supersample(p, r);
              } else {
                value = m.hu(r);
              }
              out.ct.data[idx] = float(value);
              if (r.e.v < 0) {
                out.labels.data[idx] = m.info[std::size_t(r.vert)].label;
                out.regions.data[idx] = std::uint8_t(r.e.region);
              }
            }
          // Noise and rounding to integer HU, one engine per slice.
          internal::PhantomRng rng(splitmix64(seed + std::uint64_t(k)));
          const std::size_t n = std::size_t(nx * ny);
          for (std::size_t q = 0; q < n; ++q) {
            double v = out.ct.data[base + q];
            if (sigma > 0) v += sigma * rng.normal();
            v = std::clamp(v, -32768.0, 32767.0);
            out.ct.data[base + q] =
                float(std::int32_t(v + (v < 0 ? -0.5 : 0.5)));  // round half away from zero
          }
        }
      });
  return out;
}

Grid spine_phantom_grid(const Mat3& linear) {
  if (!linear.allFinite() || !(std::abs(linear.determinant()) > 1e-12))
    throw InvalidInput("phantom: the grid's linear part is singular or not finite");
  const SpinePhantomLayout& L = layout_constant();
  const Vec3 c = 0.5 * (L.fov_mm[0] + L.fov_mm[1]);
  const Mat3 inv = linear.inverse();
  Vec3 half = Vec3::Zero();
  for (int k = 0; k < 8; ++k) {
    const Vec3 corner((k & 1) ? L.fov_mm[1].x() : L.fov_mm[0].x(),
                      (k & 2) ? L.fov_mm[1].y() : L.fov_mm[0].y(),
                      (k & 4) ? L.fov_mm[1].z() : L.fov_mm[0].z());
    half = half.cwiseMax((inv * (corner - c)).cwiseAbs());
  }
  // The field of view's centre sits at index (n − 1)/2 − δ, with a fixed fraction δ of a voxel, so that no
  // voxel centre lies exactly on one of the phantom's flat faces (at whole millimetres), where the inside
  // test would be a tie; one voxel more keeps the field of view covered.
  const Vec3 delta(0.31, 0.37, 0.43);
  Index3 dims;
  Vec3 centre_index;
  for (int d = 0; d < 3; ++d) {
    const double n = std::ceil(2 * half[d] - 1e-9) + 2;
    if (!(n < 1e7)) throw InvalidInput("phantom: grid spacing too small");
    dims[std::size_t(d)] = std::int64_t(n);
    centre_index[d] = 0.5 * (n - 1) - delta[d];
  }
  Mat4 a = Mat4::Identity();
  a.topLeftCorner<3, 3>() = linear;
  a.topRightCorner<3, 1>() = c - linear * centre_index;
  double voxels = double(dims[0]) * double(dims[1]) * double(dims[2]);
  if (voxels > double(kMaxPhantomVoxels))
    throw InvalidInput("phantom: grid " + std::to_string(dims[0]) + "x" + std::to_string(dims[1]) + "x" +
                       std::to_string(dims[2]) +
                       " would have more than the 2^27 voxels allowed (use a coarser spacing)");
  return Grid(dims, a);
}

SpinePhantom make_spine_phantom(const SpinePhantomOptions& options) {
  return SpinePhantomModel(options).sample();
}

std::vector<std::string> spine_phantom_files() {
  return {std::begin(kFiles), std::end(kFiles)};
}

// ------------------------------------------------------------------------------------------------ files

namespace {

using ojson = nlohmann::ordered_json;

ojson vec(const Vec3& v) {
  return ojson::array({v[0], v[1], v[2]});
}

ojson dims_json(const VertebraDimensions& d) {
  ojson j = ojson::object();
  j["body_width_mm"] = d.body_width;
  j["body_anterior_semi_axis_mm"] = d.body_anterior;
  j["body_posterior_wall_mm"] = d.body_posterior;
  j["body_height_mm"] = d.body_height;
  j["body_anterior_height_mm"] = d.body_anterior_height;
  j["body_edge_radius_mm"] = d.body_edge_radius;
  j["canal_width_mm"] = d.canal_width;
  j["canal_depth_mm"] = d.canal_depth;
  j["pedicle_width_mm"] = d.pedicle_width;
  j["pedicle_height_mm"] = d.pedicle_height;
  j["pedicle_z_mm"] = d.pedicle_z;
  j["lamina_thickness_mm"] = d.lamina_thickness;
  j["lamina_height_mm"] = d.lamina_height;
  j["lamina_z_mm"] = d.lamina_z;
  j["spinous_length_mm"] = d.spinous_length;
  j["spinous_tilt_deg"] = d.spinous_tilt_deg;
  j["spinous_width_mm"] = d.spinous_width;
  j["spinous_height_mm"] = d.spinous_height;
  j["transverse_length_mm"] = d.transverse_length;
  j["transverse_tilt_deg"] = d.transverse_tilt_deg;
  j["transverse_thickness_mm"] = d.transverse_thickness;
  j["transverse_height_mm"] = d.transverse_height;
  j["part_edge_radius_mm"] = d.part_edge_radius;
  j["cortical_thickness_mm"] = d.cortical_thickness;
  return j;
}

ojson phantom_json(const SpinePhantom& ph) {
  const SpinePhantomOptions& o = ph.options;
  const Grid& g = ph.ct.grid;
  ojson j = ojson::object();
  j["generator"] = std::string("osteomap ") + OSTEOMAP_VERSION + " phantom spine";
  j["seed"] = o.seed;
  j["spacing_mm"] = vec(g.spacing());
  j["noise_hu"] = o.noise_hu;
  j["supersampling"] = o.supersampling;
  j["osteoporotic"] = o.osteoporotic;
  j["fractured"] = o.fractured;
  ojson grid = ojson::object();
  grid["dims"] = ojson::array({g.nx(), g.ny(), g.nz()});
  ojson aff = ojson::array();
  for (int r = 0; r < 4; ++r)
    aff.push_back(ojson::array({g.index_to_world()(r, 0), g.index_to_world()(r, 1), g.index_to_world()(r, 2),
                                g.index_to_world()(r, 3)}));
  grid["index_to_world"] = aff;
  grid["axis_codes"] = axis_codes_string(axis_codes(g));
  j["grid"] = grid;
  ojson hu = ojson::object();
  hu["cortical"] = PhantomHU::cortical;
  hu["cancellous"] = PhantomHU::cancellous;
  hu["cancellous_osteoporotic"] = PhantomHU::cancellous_osteoporotic;
  hu["disc"] = PhantomHU::disc;
  hu["soft_tissue"] = PhantomHU::soft_tissue;
  hu["fat"] = PhantomHU::fat;
  hu["air"] = PhantomHU::air;
  j["hu"] = hu;
  ojson fr = ojson::object();
  fr["anterior_height_ratio"] = kFractureAnteriorRatio;
  fr["cancellous_compaction"] = kFractureCompaction;
  fr["model"] =
      "superior endplate tilted through the posterior-superior edge; body cancellous HU x compaction";
  j["fracture"] = fr;
  ojson lay = ojson::object();
  lay["pitch_mm"] = ph.layout.pitch_mm;
  lay["torso_centre_mm"] = vec(ph.layout.torso_centre_mm);
  lay["torso_semi_axes_mm"] = ojson::array({ph.layout.torso_semi_x_mm, ph.layout.torso_semi_y_mm});
  lay["fat_mm"] = ph.layout.fat_mm;
  lay["fov_min_mm"] = vec(ph.layout.fov_mm[0]);
  lay["fov_max_mm"] = vec(ph.layout.fov_mm[1]);
  j["layout"] = lay;
  ojson files = ojson::object();
  files["ct"] = kFiles[0];
  files["vertebra_mask"] = kFiles[1];
  files["region_mask"] = kFiles[2];
  files["centroids"] = kFiles[3];
  files["region_codes"] = ojson::object({{"1", "body"}, {"2", "arch"}, {"3", "processes"}});
  j["files"] = files;
  ojson verts = ojson::array();
  for (const PhantomVertebra& v : ph.vertebrae) {
    ojson e = ojson::object();
    e["label"] = v.label;
    e["name"] = v.name;
    e["osteoporotic"] = v.osteoporotic;
    e["fractured"] = v.fractured;
    e["origin_mm"] = vec(v.origin_mm);
    e["body_centroid_mm"] = vec(v.body_centroid_mm);
    e["body_centroid_voxel"] = vec(v.body_centroid_voxel);
    e["body_volume_mm3"] = v.body_volume_mm3;
    e["t1_mm"] = v.t1_mm;
    e["t2_mm"] = v.t2_mm;
    e["band_agreement"] = v.band_agreement;
    e["cancellous_hu"] = v.cancellous_hu;
    e["body_cancellous_hu"] = v.body_cancellous_hu;
    e["dimensions"] = dims_json(v.dims);
    verts.push_back(e);
  }
  j["vertebrae"] = verts;
  return j;
}

}  // namespace

std::string spine_phantom_truth_json(const SpinePhantom& ph) {
  return phantom_json(ph).dump(2) + "\n";
}

}  // namespace osteomap
