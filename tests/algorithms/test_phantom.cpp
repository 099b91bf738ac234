// The spine phantom: option checks, determinism, volumes against independent integration, grey levels,
// partial volume, ground truth (centroids, regions, fracture), the distance-band design, files and the CLI.
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "osteomap/algorithms/phantom.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/parallel.h"
#include "osteomap/io/nifti.h"
#include "osteomap/io/phantom_io.h"
#include "osteomap/io/verse.h"
#include "support.h"

using Catch::Matchers::Contains;
using osteomap::Grid;
using osteomap::Index3;
using osteomap::InvalidInput;
using osteomap::Mat3;
using osteomap::PhantomHU;
using osteomap::PhantomRegion;
using osteomap::PhantomTissue;
using osteomap::PhantomVertebra;
using osteomap::SpinePhantom;
using osteomap::SpinePhantomModel;
using osteomap::SpinePhantomOptions;
using osteomap::Vec3;
using osteomap::test::TempDir;
namespace io = osteomap::io;

namespace {

SpinePhantomOptions coarse(double mm = 1.0) {
  SpinePhantomOptions o;
  o.spacing_mm = Vec3::Constant(mm);
  return o;
}

//! The default phantom (0.5 × 0.5 × 1 mm), generated once for the tests that need full resolution.
const SpinePhantom& default_phantom() {
  static const SpinePhantom ph = osteomap::make_spine_phantom();
  return ph;
}

const PhantomVertebra& vertebra(const SpinePhantom& ph, const std::string& name) {
  for (const PhantomVertebra& v : ph.vertebrae)
    if (v.name == name) return v;
  FAIL("no vertebra " << name);
  return ph.vertebrae.front();
}

std::int64_t count_label(const SpinePhantom& ph, int label) {
  return std::count(ph.labels.data.begin(), ph.labels.data.end(), label);
}

//! True when every voxel of the (2r+1)³ cube around (i, j, k) has this label and region.
bool interior(const SpinePhantom& ph, std::int64_t i, std::int64_t j, std::int64_t k, int label, int region,
              int r) {
  const Grid& g = ph.labels.grid;
  for (std::int64_t dk = -r; dk <= r; ++dk)
    for (std::int64_t dj = -r; dj <= r; ++dj)
      for (std::int64_t di = -r; di <= r; ++di) {
        if (!g.contains(i + di, j + dj, k + dk)) return false;
        if (ph.labels.at(i + di, j + dj, k + dk) != label) return false;
        if (region && ph.regions.at(i + di, j + dj, k + dk) != region) return false;
      }
  return true;
}

struct Stats {
  std::int64_t n = 0;
  double sum = 0, sum2 = 0;
  void add(double x) {
    ++n;
    sum += x;
    sum2 += x * x;
  }
  double mean() const { return sum / double(n); }
  double sd() const { return std::sqrt(std::max(0.0, sum2 / double(n) - mean() * mean())); }
};

//! Fraction of a vertebra's boundary voxels (in the label, with a 6-neighbour outside it) whose distance band
//! from the body centroid ([0,T1) body, [T1,T2) arch, ≥ T2 processes) equals their true region.
double band_fraction(const SpinePhantom& ph, const PhantomVertebra& v, std::int64_t* boundary = nullptr) {
  const Grid& g = ph.labels.grid;
  std::int64_t n = 0, ok = 0;
  for (std::int64_t k = 0; k < g.nz(); ++k)
    for (std::int64_t j = 0; j < g.ny(); ++j)
      for (std::int64_t i = 0; i < g.nx(); ++i) {
        if (ph.labels.at(i, j, k) != v.label) continue;
        bool edge = false;
        const int d[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
        for (const auto& o : d) {
          const std::int64_t a = i + o[0], b = j + o[1], c = k + o[2];
          if (!g.contains(a, b, c) || ph.labels.at(a, b, c) != v.label) edge = true;
        }
        if (!edge) continue;
        const double dist = (g.to_world(i, j, k) - v.body_centroid_mm).norm();
        const int band = dist < v.t1_mm ? 1 : dist < v.t2_mm ? 2 : 3;
        ++n;
        if (band == ph.regions.at(i, j, k)) ++ok;
      }
  if (boundary) *boundary = n;
  return n ? double(ok) / double(n) : 0.0;
}

}  // namespace

TEST_CASE("phantom: options are validated", "[phantom]") {
  auto bad = [](SpinePhantomOptions o, const std::string& what) {
    CHECK_THROWS_WITH(SpinePhantomModel(o), Contains(what));
  };
  SpinePhantomOptions o;
  o.spacing_mm = Vec3(0.5, 0.0, 1.0);
  bad(o, "spacing");
  o.spacing_mm = Vec3(0.5, -1.0, 1.0);
  bad(o, "spacing");
  o.spacing_mm = Vec3(0.5, std::nan(""), 1.0);
  bad(o, "spacing");
  o.spacing_mm = Vec3(0.5, 0.5, std::numeric_limits<double>::infinity());
  bad(o, "spacing");
  o.spacing_mm = Vec3(6.0, 1.0, 1.0);
  bad(o, "spacing");
  o.spacing_mm = Vec3::Constant(0.1);  // over 2^27 voxels
  bad(o, "2^27");
  o = SpinePhantomOptions();
  o.noise_hu = -1;
  bad(o, "noise");
  o.noise_hu = std::nan("");
  bad(o, "noise");
  o = SpinePhantomOptions();
  o.osteoporotic = {"L3", "L7"};
  bad(o, "'L7'");
  o = SpinePhantomOptions();
  o.fractured = {"T12"};
  bad(o, "'T12'");
  o = SpinePhantomOptions();
  o.supersampling = 0;
  bad(o, "supersampling");
  o = SpinePhantomOptions();
  o.grid = Grid::axis_aligned({1024, 1024, 1024}, Vec3::Constant(0.1));
  bad(o, "2^27");
  // Names are case-insensitive; 5 mm is allowed.
  o = coarse(5.0);
  o.osteoporotic = {"l3", " L4"};
  const SpinePhantomModel m(o);
  CHECK(m.vertebrae()[2].osteoporotic);
  CHECK(m.vertebrae()[3].osteoporotic);
  CHECK_FALSE(m.vertebrae()[0].osteoporotic);
}

TEST_CASE("phantom: layout, labels and default grid", "[phantom]") {
  const SpinePhantomModel m;
  const Grid& g = m.grid();
  REQUIRE(m.vertebrae().size() == 5);
  for (int i = 0; i < 5; ++i) {
    const PhantomVertebra& v = m.vertebrae()[std::size_t(i)];
    CHECK(v.label == 20 + i);
    CHECK(v.name == "L" + std::to_string(i + 1));
    if (i > 0) CHECK(v.origin_mm.z() < m.vertebrae()[std::size_t(i - 1)].origin_mm.z());  // L1 on top (+z)
  }
  // Axis-aligned RAS, affine = diag(spacing), spine centred in the grid.
  CHECK(io::axis_codes_string(io::axis_codes(g)) == "RAS");
  CHECK(g.linear().isApprox(Vec3(0.5, 0.5, 1.0).asDiagonal().toDenseMatrix()));
  const Vec3 centre =
      g.to_world(Vec3(0.5 * double(g.nx() - 1), 0.5 * double(g.ny() - 1), 0.5 * double(g.nz() - 1)));
  CHECK(std::abs(centre.x()) < 0.5);  // centred to within a voxel
  CHECK(std::abs(centre.z()) < 1.0);
  CHECK(g.size() < 12'000'000);
  // The whole phantom is inside the field of view and the grid: air in the corners.
  CHECK(m.evaluate(g.to_world(0, 0, 0)).tissue == PhantomTissue::Air);
  CHECK(m.evaluate(g.to_world(g.nx() - 1, g.ny() - 1, g.nz() - 1)).tissue == PhantomTissue::Air);
  CHECK(m.evaluate(m.vertebrae()[2].body_centroid_mm).tissue == PhantomTissue::Cancellous);
  // Tissues along the midline, anterior → posterior through L3's body, canal and spinous process.
  const Vec3 o = m.vertebrae()[2].origin_mm;
  CHECK(m.evaluate(o + Vec3(0, 22, 0)).tissue == PhantomTissue::SoftTissue);
  CHECK(m.evaluate(o + Vec3(0, 16.5, 0)).tissue == PhantomTissue::Cortical);
  CHECK(m.evaluate(o + Vec3(0, -20, 0)).tissue == PhantomTissue::SoftTissue);    // spinal canal
  CHECK(m.evaluate(o + Vec3(0, -33.75, 2.75)).region == PhantomRegion::Arch);    // lamina
  CHECK(m.evaluate(o + Vec3(0, -45, -2)).region == PhantomRegion::Processes);    // spinous
  CHECK(m.evaluate(o + Vec3(25, -40, 5.5)).region == PhantomRegion::Processes);  // transverse
  CHECK(m.evaluate(o + Vec3(0, 0, 16)).tissue == PhantomTissue::Disc);
  const Vec3 outline = m.layout().torso_centre_mm + Vec3(0, m.layout().torso_semi_y_mm, o.z());
  CHECK(m.evaluate(outline - Vec3(0, 3, 0)).tissue == PhantomTissue::Fat);
  CHECK(m.evaluate(outline - Vec3(0, 9, 0)).tissue == PhantomTissue::SoftTissue);
  CHECK(m.evaluate(outline + Vec3(0, 1, 0)).tissue == PhantomTissue::Air);
}

TEST_CASE("phantom: the same seed gives identical voxels for any thread count", "[phantom]") {
  SpinePhantomOptions o = coarse(1.0);
  o.seed = 7;
  o.fractured = {"L2"};
  SpinePhantom a, b;
  {
    osteomap::ThreadLimit one(1);
    a = osteomap::make_spine_phantom(o);
  }
  {
    osteomap::ThreadLimit two(2);
    b = osteomap::make_spine_phantom(o);
  }
  const SpinePhantom c = osteomap::make_spine_phantom(o);
  // (Comparisons of whole voxel arrays are parenthesised so that Catch does not print millions of values.)
  CHECK((a.ct.data == b.ct.data));
  CHECK((a.labels.data == b.labels.data));
  CHECK((a.regions.data == b.regions.data));
  CHECK((a.ct.data == c.ct.data));
  o.seed = 8;
  const SpinePhantom d = osteomap::make_spine_phantom(o);
  CHECK((d.labels.data == a.labels.data));  // geometry does not depend on the seed
  std::int64_t differ = 0;
  for (std::size_t i = 0; i < a.ct.data.size(); ++i) differ += a.ct.data[i] != d.ct.data[i];
  CHECK(differ > std::int64_t(a.ct.data.size() / 2));
  // Noise statistics in the air of the grid's corner columns (−1000 HU, far from the body outline): σ = 20.
  Stats air;
  for (std::int64_t k = 0; k < a.ct.grid.nz(); ++k)
    for (std::int64_t j = 0; j < 10; ++j)
      for (std::int64_t i = 0; i < 10; ++i) air.add(a.ct.at(i, j, k));
  REQUIRE(air.n > 10000);
  CHECK(std::abs(air.mean() - PhantomHU::air) < 4 * 20.0 / std::sqrt(double(air.n)));
  CHECK(std::abs(air.sd() - 20.0) < 0.6);
  // Values are integer HU.
  CHECK(std::all_of(a.ct.data.begin(), a.ct.data.end(), [](float v) { return v == std::round(v); }));
}

TEST_CASE("phantom: label volumes match an independent Monte-Carlo integration", "[phantom]") {
  SpinePhantomOptions o = coarse(1.0);
  o.fractured = {"L4"};
  const SpinePhantomModel m(o);
  const SpinePhantom ph = m.sample();
  std::mt19937_64 rng(12345);
  for (const PhantomVertebra& v : ph.vertebrae) {
    // Box around the vertebra, within ±16 mm (half the pitch) of its origin along z.
    const Vec3 lo = v.origin_mm + Vec3(-40, -70, -16), hi = v.origin_mm + Vec3(40, 22, 16);
    std::uniform_real_distribution<double> ux(lo.x(), hi.x()), uy(lo.y(), hi.y()), uz(lo.z(), hi.z());
    const int n = 400000;
    int in = 0;
    for (int s = 0; s < n; ++s) in += m.evaluate(Vec3(ux(rng), uy(rng), uz(rng))).label == v.label;
    const double box = (hi - lo).prod();
    const double mc = box * in / n;
    const double mc_err = box * std::sqrt(double(in) * (n - in) / n) / n;
    const double vox = double(count_label(ph, v.label)) * ph.labels.grid.voxel_volume();
    INFO(v.name << ": voxels " << vox << " mm3, Monte-Carlo " << mc << " ± " << mc_err << " mm3");
    CHECK(std::abs(vox - mc) < 0.02 * mc);
    CHECK(mc > 25000);  // a lumbar-sized vertebra
    CHECK(mc < 60000);
  }
}

TEST_CASE("phantom: body volume and centroid against the part formulas", "[phantom]") {
  SpinePhantomOptions o = coarse(2.0);
  o.fractured = {"L2"};
  const SpinePhantomModel m(o);
  const PhantomVertebra& v = m.vertebrae()[0];  // healthy L1
  const osteomap::VertebraDimensions& d = v.dims;
  // Rounded cylinder = Minkowski sum of the cross-section shrunk by r (area A, perimeter P, straight
  // height H) with a ball of radius r (Steiner): V = A(H + 2r) + (P r + π r²) H + P π r²/2 + 4/3 π r³.
  const double r = d.body_edge_radius, a = d.body_width / 2 - r, b = d.body_anterior - r,
               cut = d.body_posterior - r;
  const double H = d.body_height - 2 * r;
  // Shrunk section: ellipse (a, b) with y ≥ −cut. Area and perimeter by fine integration of the ellipse arc.
  double area = 0, perim = 0;
  const int n = 200000;
  double prev_x = 0, prev_y = 0;
  bool have_prev = false;
  for (int s = 0; s <= n; ++s) {
    const double t = 2 * M_PI * s / n;
    double x = a * std::cos(t), y = b * std::sin(t);
    if (y < -cut) {
      y = -cut;  // on the cut line
      x = std::clamp(x, -a * std::sqrt(1 - cut * cut / (b * b)), a * std::sqrt(1 - cut * cut / (b * b)));
    }
    if (have_prev) {
      perim += std::hypot(x - prev_x, y - prev_y);
      area += 0.5 * (prev_x * y - x * prev_y);
    }
    prev_x = x;
    prev_y = y;
    have_prev = true;
  }
  const double steiner = area * (H + 2 * r) + (perim * r + M_PI * r * r) * H + perim * M_PI * r * r / 2 +
                         4.0 / 3.0 * M_PI * r * r * r;
  INFO("body volume " << v.body_volume_mm3 << " mm3, Steiner formula " << steiner << " mm3");
  CHECK(std::abs(v.body_volume_mm3 - steiner) < 0.01 * steiner);
  // Healthy body: symmetric in x and z.
  const Vec3 c = v.body_centroid_mm - v.origin_mm;
  CHECK(std::abs(c.x()) < 1e-6);
  CHECK(std::abs(c.z()) < 1e-6);
  CHECK(std::abs(c.y()) < 2.0);
  // Fractured L2: lower volume, centroid shifted down and back.
  const PhantomVertebra& f = m.vertebrae()[1];
  REQUIRE(f.fractured);
  const Vec3 cf = f.body_centroid_mm - f.origin_mm;
  CHECK(f.body_volume_mm3 < 0.85 * v.body_volume_mm3);
  CHECK(f.body_volume_mm3 > 0.6 * v.body_volume_mm3);
  CHECK(cf.z() < c.z() - 1.0);
  CHECK(cf.y() < c.y() - 0.5);
  CHECK(std::abs(cf.x()) < 1e-6);
  CHECK(f.dims.body_anterior_height == Approx(0.55 * f.dims.body_height));
}

TEST_CASE("phantom: cancellous and cortical grey levels", "[phantom]") {
  SpinePhantomOptions o = coarse(1.0);
  o.osteoporotic = {"L3", "L4"};
  o.fractured = {"L2", "L4"};
  o.seed = 3;
  const SpinePhantom noisy = osteomap::make_spine_phantom(o);
  o.noise_hu = 0;
  const SpinePhantom clean = osteomap::make_spine_phantom(o);
  const Grid& g = clean.labels.grid;
  const std::map<std::string, double> expected = {
      {"L1", 220.0}, {"L2", 350.0}, {"L3", 90.0}, {"L4", 90.0 * 350.0 / 220.0}, {"L5", 220.0}};
  for (const PhantomVertebra& v : clean.vertebrae) {
    CHECK(v.body_cancellous_hu == Approx(expected.at(v.name)));
    Stats s;
    std::int64_t exact = 0;
    for (std::int64_t k = 3; k < g.nz() - 3; ++k)
      for (std::int64_t j = 3; j < g.ny() - 3; ++j)
        for (std::int64_t i = 3; i < g.nx() - 3; ++i) {
          if (clean.labels.at(i, j, k) != v.label || clean.regions.at(i, j, k) != 1) continue;
          if (!interior(clean, i, j, k, v.label, 1, 3)) continue;
          s.add(noisy.ct.at(i, j, k));
          exact += clean.ct.at(i, j, k) == float(std::round(v.body_cancellous_hu));
        }
    INFO(v.name << ": " << s.n << " interior body voxels, mean " << s.mean() << " HU, sd " << s.sd());
    REQUIRE(s.n > 2000);
    CHECK(exact == s.n);  // without noise, exactly the tissue value
    CHECK(std::abs(s.mean() - std::round(v.body_cancellous_hu)) < 4 * 20.0 / std::sqrt(double(s.n)) + 0.5);
    CHECK(std::abs(s.sd() - 20.0) < 1.5);
  }
}

TEST_CASE("phantom: cortical voxels and partial volume", "[phantom]") {
  // Default resolution; noise-free copy for exact checks.
  SpinePhantomOptions o;
  o.noise_hu = 0;
  const SpinePhantomModel m(o);
  const SpinePhantom clean = m.sample();
  const SpinePhantom& noisy = default_phantom();
  const Grid& g = clean.ct.grid;
  const Mat3 l = g.linear();
  std::vector<Vec3> subs;
  for (int z = 0; z < 3; ++z)
    for (int y = 0; y < 3; ++y)
      for (int x = 0; x < 3; ++x) subs.push_back(l * Vec3((x - 1) / 3.0, (y - 1) / 3.0, (z - 1) / 3.0));
  // Voxels whose every sub-sample is cortical bone: exactly 1000 HU (+ noise).
  Stats cortical, centre_cortical;
  std::mt19937_64 rng(5);
  std::uniform_int_distribution<std::int64_t> pick(0, g.size() - 1);
  int pv_checked = 0, pv_bad = 0;
  std::int64_t exact_cortical = 0;
  for (std::int64_t idx = 0; idx < g.size(); idx += 7) {
    if (clean.labels.data[std::size_t(idx)] == 0) continue;
    const Index3 ijk = g.index3(idx);
    const Vec3 p = g.to_world(ijk[0], ijk[1], ijk[2]);
    if (m.evaluate(p).tissue != PhantomTissue::Cortical) continue;
    centre_cortical.add(noisy.ct.data[std::size_t(idx)]);
    bool all = true;
    for (const Vec3& s : subs) all = all && m.evaluate(p + s).tissue == PhantomTissue::Cortical;
    if (!all) continue;
    cortical.add(noisy.ct.data[std::size_t(idx)]);
    exact_cortical += clean.ct.data[std::size_t(idx)] == 1000.0f;
  }
  CHECK(exact_cortical == cortical.n);
  INFO("fully cortical voxels " << cortical.n << ", mean " << cortical.mean()
                                << " HU; voxels with a cortical centre " << centre_cortical.n << ", mean "
                                << centre_cortical.mean() << " HU");
  REQUIRE(cortical.n > 300);
  CHECK(std::abs(cortical.mean() - 1000.0) < 4 * 20.0 / std::sqrt(double(cortical.n)) + 0.5);
  CHECK(centre_cortical.mean() > 500.0);  // a 1 mm shell on 0.5×0.5×1 mm voxels: partial volume lowers it
  CHECK(centre_cortical.mean() < 1000.0);
  // Every voxel is the mean of its 27 sub-samples (voxels skipped as "far from boundaries" included).
  for (int s = 0; s < 60000; ++s) {
    std::int64_t idx = pick(rng);
    if (s % 2 == 0) {  // half of them near bone
      while (clean.labels.data[std::size_t(idx)] == 0) idx = pick(rng);
    }
    const Index3 ijk = g.index3(idx);
    const Vec3 p = g.to_world(ijk[0], ijk[1], ijk[2]);
    double sum = 0;
    for (const Vec3& sub : subs) sum += m.evaluate(p + sub).hu;
    ++pv_checked;
    if (std::abs(clean.ct.data[std::size_t(idx)] - std::round(sum / 27.0)) > 1.0) ++pv_bad;
  }
  CHECK(pv_checked == 60000);
  CHECK(pv_bad == 0);
}

TEST_CASE("phantom: the centroid truth lies in the body", "[phantom]") {
  SpinePhantomOptions o = coarse(1.0);
  o.fractured = {"L2"};
  const SpinePhantom ph = osteomap::make_spine_phantom(o);
  const Grid& g = ph.labels.grid;
  for (const PhantomVertebra& v : ph.vertebrae) {
    CHECK((g.to_world(v.body_centroid_voxel) - v.body_centroid_mm).norm() < 1e-9);
    const Index3 n = g.nearest_voxel(v.body_centroid_mm);
    REQUIRE(g.contains(n[0], n[1], n[2]));
    CHECK(ph.labels.at(n[0], n[1], n[2]) == v.label);
    CHECK(ph.regions.at(n[0], n[1], n[2]) == 1);
    // Deep inside: the 5×5×5 neighbourhood is body too.
    CHECK(interior(ph, n[0], n[1], n[2], v.label, 1, 2));
    // The region-1 voxels' centroid is near the body centroid (pedicle roots inside the body excepted).
    Vec3 sum = Vec3::Zero();
    std::int64_t cnt = 0;
    for (std::int64_t idx = 0; idx < g.size(); ++idx)
      if (ph.labels.data[std::size_t(idx)] == v.label && ph.regions.data[std::size_t(idx)] == 1) {
        const Index3 ijk = g.index3(idx);
        sum += g.to_world(ijk[0], ijk[1], ijk[2]);
        ++cnt;
      }
    INFO(v.name << ": region-1 centroid " << (sum / double(cnt)).transpose() << " vs truth "
                << v.body_centroid_mm.transpose());
    CHECK((sum / double(cnt) - v.body_centroid_mm).norm() < 1.0);
  }
}

TEST_CASE("phantom: a fractured body is shorter anteriorly than posteriorly", "[phantom]") {
  SpinePhantomOptions o = coarse(1.0);
  o.fractured = {"L2"};
  const SpinePhantom ph = osteomap::make_spine_phantom(o);
  const Grid& g = ph.labels.grid;
  auto height = [&](const PhantomVertebra& v, double y) {
    const Index3 c = g.nearest_voxel(v.origin_mm + Vec3(0, y, 0));
    std::int64_t n = 0;
    for (std::int64_t k = 0; k < g.nz(); ++k)
      n += ph.labels.at(c[0], c[1], k) == v.label && ph.regions.at(c[0], c[1], k) == 1;
    return double(n) * g.spacing()[2];
  };
  const PhantomVertebra& l1 = vertebra(ph, "L1");
  const PhantomVertebra& l2 = vertebra(ph, "L2");
  const double l1_ant = height(l1, 10), l1_post = height(l1, -10);
  const double l2_ant = height(l2, 10), l2_post = height(l2, -10);
  INFO("L1 height anterior " << l1_ant << " posterior " << l1_post << "; L2 anterior " << l2_ant
                             << " posterior " << l2_post);
  CHECK(std::abs(l1_ant - l1_post) <= 1.0);
  CHECK(l2_ant < 0.8 * l2_post);
  CHECK(l2_post >= l1_post - 3.0);  // the posterior wall keeps (nearly) its height
  CHECK(count_label(ph, l2.label) < count_label(ph, l1.label));
  // Clearly different in body HU; the thresholds move less (the posterior wall keeps its height).
  INFO("T1 healthy " << l1.t1_mm << " fractured " << l2.t1_mm << "; T2 " << l1.t2_mm << " / " << l2.t2_mm);
  CHECK(l2.body_cancellous_hu > l1.body_cancellous_hu + 100);
  CHECK(l2.body_volume_mm3 < 0.85 * l1.body_volume_mm3);
}

TEST_CASE("phantom: distance bands from the body centroid match the true regions", "[phantom]") {
  SpinePhantomOptions fine;
  fine.fractured = {"L2"};
  const SpinePhantom* phantoms[2];
  const SpinePhantom ph_default = osteomap::make_spine_phantom(fine);
  const SpinePhantom ph_coarse = osteomap::make_spine_phantom(coarse(1.0));
  phantoms[0] = &ph_default;
  phantoms[1] = &ph_coarse;
  for (const SpinePhantom* ph : phantoms) {
    for (const PhantomVertebra& v : ph->vertebrae) {
      std::int64_t n = 0;
      const double f = band_fraction(*ph, v, &n);
      INFO(v.name << (v.fractured ? " (fractured)" : "") << " spacing "
                  << ph->labels.grid.spacing().transpose() << ": T1 " << v.t1_mm << " T2 " << v.t2_mm
                  << ", boundary voxels " << n << ", band fraction " << f << ", surface-area agreement "
                  << v.band_agreement);
      CHECK(n > 1000);
      if (!v.fractured) {
        CHECK(f >= 0.92);
        CHECK(v.band_agreement >= 0.92);
      }
      CHECK(v.t1_mm < v.t2_mm);
    }
  }
}

TEST_CASE("phantom: oblique and permuted grids sample the same world phantom", "[phantom]") {
  const SpinePhantom ras = osteomap::make_spine_phantom(coarse(1.0));
  const Mat3 rot =
      (Eigen::AngleAxisd(0.17, Vec3::UnitZ()) * Eigen::AngleAxisd(0.09, Vec3::UnitX())).toRotationMatrix();
  Mat3 pir;  // axis 0 → posterior, 1 → inferior, 2 → right
  pir << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  for (const Mat3& lin : {Mat3(rot), Mat3(pir), Mat3(rot * pir)}) {
    SpinePhantomOptions o;
    o.grid = osteomap::spine_phantom_grid(lin);
    const SpinePhantom ph = osteomap::make_spine_phantom(o);
    INFO("grid " << ph.labels.grid.dims_string() << ", axis codes "
                 << io::axis_codes_string(io::axis_codes(ph.labels.grid)));
    CHECK(ph.labels.grid.same_as(*o.grid));
    if (lin == pir) CHECK(io::axis_codes_string(io::axis_codes(ph.labels.grid)) == "PIR");
    for (const PhantomVertebra& v : ph.vertebrae) {
      const double a = double(count_label(ph, v.label)), b = double(count_label(ras, v.label));
      CHECK(std::abs(a - b) < 0.02 * b);
      CHECK((ph.labels.grid.to_world(v.body_centroid_voxel) - v.body_centroid_mm).norm() < 1e-9);
      const Index3 nv = ph.labels.grid.nearest_voxel(v.body_centroid_mm);
      CHECK(ph.regions.at(nv[0], nv[1], nv[2]) == 1);
      CHECK(band_fraction(ph, v) >= 0.92);
    }
  }
}

TEST_CASE("phantom: files are written atomically and read back", "[phantom]") {
  SpinePhantomOptions o = coarse(2.0);
  o.seed = 11;
  o.fractured = {"L2"};
  o.osteoporotic = {"L4"};
  const SpinePhantom ph = osteomap::make_spine_phantom(o);
  TempDir dir("phantom");
  osteomap::io::write_spine_phantom(ph, dir.str("out"));
  for (const std::string& f : osteomap::spine_phantom_files())
    CHECK(osteomap::test::fs::exists(dir.str("out/" + f)));
  // Nothing else (no temporary files left behind).
  CHECK(std::distance(osteomap::test::fs::directory_iterator(dir.str("out")), {}) == 5);

  io::NiftiInfo info;
  const osteomap::ImageVolume ct = io::read_image(dir.str("out/phantom_ct.nii.gz"), &info);
  CHECK(info.datatype_name == "INT16");
  CHECK(ct.grid.same_as(ph.ct.grid, 1e-5));
  CHECK((ct.data == ph.ct.data));
  const osteomap::LabelVolume mask = io::read_labels(dir.str("out/phantom_seg-vert_msk.nii.gz"), &info);
  CHECK(info.datatype_name == "INT16");
  CHECK((mask.data == ph.labels.data));
  const osteomap::LabelVolume regions = io::read_labels(dir.str("out/phantom_seg-regions_msk.nii.gz"), &info);
  CHECK(info.datatype_name == "UINT8");
  REQUIRE(regions.data.size() == ph.regions.data.size());
  CHECK(std::equal(regions.data.begin(), regions.data.end(), ph.regions.data.begin()));
  const auto ctd = io::read_verse_centroids(dir.str("out/phantom_seg-subreg_ctd.json"), ct.grid);
  REQUIRE(ctd.size() == 5);
  for (std::size_t i = 0; i < 5; ++i) {
    CHECK(ctd[i].label == ph.vertebrae[i].label);
    CHECK((ctd[i].world_mm - ph.vertebrae[i].body_centroid_mm).norm() < 1e-4);
  }
  std::ifstream jf(dir.str("out/phantom.json"));
  const nlohmann::json j = nlohmann::json::parse(jf);
  CHECK(j["seed"].get<std::uint64_t>() == 11);
  CHECK(j["noise_hu"].get<double>() == 20.0);
  CHECK(j["grid"]["axis_codes"] == "RAS");
  REQUIRE(j["vertebrae"].size() == 5);
  CHECK(j["vertebrae"][1]["name"] == "L2");
  CHECK(j["vertebrae"][1]["fractured"] == true);
  CHECK(j["vertebrae"][3]["osteoporotic"] == true);
  CHECK(j["vertebrae"][0]["t1_mm"].get<double>() == ph.vertebrae[0].t1_mm);
  CHECK(j["vertebrae"][0]["dimensions"]["body_width_mm"].get<double>() == 40.0);
  CHECK(j["hu"]["cortical"].get<double>() == 1000.0);
}

TEST_CASE("phantom: osteomap phantom spine", "[phantom][cli]") {
  TempDir dir("phantom_cli");
  const std::string log = dir.str("log.txt");
  auto read = [](const std::string& path) {
    std::ifstream f(path);
    return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  };
  REQUIRE(osteomap::test::run_osteomap("--quiet phantom spine --out " + dir.str("a") +
                                           " --spacing 2 --seed 5 --fracture L2 --osteoporotic L3,L4",
                                       log) == 0);
  const std::string out = read(log);
  CHECK_THAT(out, Contains("wrote"));
  CHECK_THAT(out, Contains("phantom_ct.nii.gz"));
  for (const std::string& f : osteomap::spine_phantom_files())
    CHECK(osteomap::test::fs::exists(dir.str("a/" + f)));
  // Same seed → byte-identical CT file, whatever the thread count.
  REQUIRE(osteomap::test::run_osteomap("--quiet --threads 1 phantom spine --out " + dir.str("b") +
                                           " --spacing 2 --seed 5 --fracture L2 --osteoporotic L3,L4",
                                       log) == 0);
  CHECK(read(dir.str("a/phantom_ct.nii.gz")) == read(dir.str("b/phantom_ct.nii.gz")));
  CHECK(read(dir.str("a/phantom.json")) == read(dir.str("b/phantom.json")));
  // Bad options: exit 2, one line naming the problem.
  const std::pair<std::string, std::string> bad[] = {
      {"--spacing 0", "spacing"},      {"--spacing 1,x,1", "--spacing"}, {"--spacing 1,1", "--spacing"},
      {"--noise -3", "noise"},         {"--seed -1", "--seed"},          {"--fracture L7", "'L7'"},
      {"--osteoporotic L2,C3", "'C3'"}};
  for (const auto& [args, what] : bad) {
    INFO(args);
    CHECK(osteomap::test::run_osteomap("phantom spine --out " + dir.str("c") + " " + args, log) == 2);
    const std::string msg = read(log);
    CHECK_THAT(msg, Contains(what));
    CHECK(std::count(msg.begin(), msg.end(), '\n') == 1);
  }
  CHECK(osteomap::test::run_osteomap("phantom spine --spacing 2", log) == 2);  // --out is required
}
