// Functional regions: the analytic KDE derivatives against finite differences, inflection points of Gaussian
// mixtures at their analytic positions, the T1–T3 rule, the spine phantom's true regions, and invariance
// under rigid motions and subdivision.
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <memory>
#include <random>
#include <vector>

#include "osteomap/algorithms/body_centroid.h"
#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/functional_regions.h"
#include "osteomap/algorithms/phantom.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"
#include "support.h"

using osteomap::BandwidthRule;
using osteomap::DensityCurve;
using osteomap::DensityThresholdOptions;
using osteomap::DensityThresholds;
using osteomap::DensityWeights;
using osteomap::FunctionalRegionsOptions;
using osteomap::FunctionalRegionsResult;
using osteomap::InvalidInput;
using osteomap::KernelDensity;
using osteomap::KernelDensityOptions;
using osteomap::Mesh;
using osteomap::PhantomRegion;
using osteomap::Point3;
using osteomap::SpinePhantom;
using osteomap::SpinePhantomModel;
using osteomap::SpinePhantomOptions;
using osteomap::Vec3;
using osteomap::Vector3;
using osteomap::VertexIndex;

namespace {

KernelDensityOptions fixed_h(double h) {
  KernelDensityOptions o;
  o.bandwidth = BandwidthRule::Fixed;
  o.fixed_bandwidth_mm = h;
  return o;
}

//! n deterministic "samples" of N(mu, sigma²): its quantiles at (i + ½)/n.
std::vector<double> normal_quantiles(double mu, double sigma, int n) {
  std::vector<double> out;
  for (int i = 0; i < n; ++i) {
    const double p = (i + 0.5) / n;
    // Inverse of the normal CDF by bisection on erfc (accurate to 1e-12).
    double lo = -10.0, hi = 10.0;
    for (int it = 0; it < 100; ++it) {
      const double m = 0.5 * (lo + hi);
      (0.5 * std::erfc(-m / std::sqrt(2.0)) < p ? lo : hi) = m;
    }
    out.push_back(mu + sigma * 0.5 * (lo + hi));
  }
  return out;
}

struct PhantomCase {
  SpinePhantomOptions options;
  SpinePhantom phantom;
  std::unique_ptr<SpinePhantomModel> model;
  std::map<int, std::shared_ptr<Mesh>> meshes;
};

const PhantomCase& phantom_case(const Vec3& spacing) {
  static std::vector<std::pair<Vec3, std::unique_ptr<PhantomCase>>> cache;
  for (auto& c : cache)
    if (c.first == spacing) return *c.second;
  auto pc = std::make_unique<PhantomCase>();
  pc->options.spacing_mm = spacing;
  pc->options.noise_hu = 0.0;
  pc->options.supersampling = 1;
  pc->model = std::make_unique<SpinePhantomModel>(pc->options);
  pc->phantom = pc->model->sample();
  for (auto& s : osteomap::extract_surfaces(pc->phantom.labels).surfaces) pc->meshes[s.label] = s.mesh;
  cache.emplace_back(spacing, std::move(pc));
  return *cache.back().second;
}

//! Area-weighted outward vertex normals.
std::vector<Vector3> vertex_normals(const Mesh& m) {
  std::vector<Vector3> n(m.num_vertices(), Vector3(0, 0, 0));
  for (auto f : m.faces()) {
    std::array<VertexIndex, 3> v{};
    int k = 0;
    for (VertexIndex u : CGAL::vertices_around_face(m.halfedge(f), m)) v[std::size_t(k++)] = u;
    const Vector3 fn = CGAL::cross_product(m.point(v[1]) - m.point(v[0]), m.point(v[2]) - m.point(v[0]));
    for (VertexIndex u : v) n[std::size_t(u)] = n[std::size_t(u)] + fn;
  }
  for (auto& x : n) {
    const double l = std::sqrt(x.squared_length());
    if (l > 0) x = x / l;
  }
  return n;
}

//! True region (1 body, 2 arch, 3 processes) under each vertex: the analytic phantom at the first point
//! inside this vertebra along the inward normal (0.25 … 3 mm), 0 when none is found.
std::vector<int> true_regions(const Mesh& m, const SpinePhantomModel& model, int label) {
  const auto nrm = vertex_normals(m);
  std::vector<int> out(m.num_vertices(), 0);
  for (VertexIndex v : m.vertices()) {
    const Point3& p = m.point(v);
    const Vector3& n = nrm[std::size_t(v)];
    for (double t = 0.25; t <= 3.0; t += 0.25) {
      const auto e = model.evaluate(Vec3(p.x() - t * n.x(), p.y() - t * n.y(), p.z() - t * n.z()));
      if (e.label == label && e.region != PhantomRegion::None) {
        out[std::size_t(v)] = int(e.region);
        break;
      }
    }
  }
  return out;
}

//! Each triangle split into 4 by its edge midpoints (same geometry, 4× the faces).
Mesh subdivide_midpoints(const Mesh& m) {
  Mesh out;
  std::vector<VertexIndex> vmap(m.num_vertices());
  for (VertexIndex v : m.vertices()) vmap[std::size_t(v)] = out.add_vertex(m.point(v));
  std::vector<VertexIndex> emap(m.num_edges());
  for (auto e : m.edges())
    emap[std::size_t(e)] =
        out.add_vertex(CGAL::midpoint(m.point(m.source(m.halfedge(e))), m.point(m.target(m.halfedge(e)))));
  for (auto f : m.faces()) {
    std::array<VertexIndex, 3> v{}, mid{};
    int k = 0;
    for (auto h : CGAL::halfedges_around_face(m.halfedge(f), m)) {
      v[std::size_t(k)] = vmap[std::size_t(m.source(h))];
      mid[std::size_t(k)] = emap[std::size_t(m.edge(h))];  // midpoint of v[k] → v[k+1]
      ++k;
    }
    out.add_face(v[0], mid[0], mid[2]);
    out.add_face(v[1], mid[1], mid[0]);
    out.add_face(v[2], mid[2], mid[1]);
    out.add_face(mid[0], mid[1], mid[2]);
  }
  return out;
}

}  // namespace

TEST_CASE("functional regions: analytic density derivatives match central differences", "[spine]") {
  std::vector<double> values, weights;
  for (double x : normal_quantiles(18.0, 3.0, 400)) values.push_back(x);
  for (double x : normal_quantiles(31.0, 4.0, 150)) values.push_back(x);
  for (double x : normal_quantiles(47.0, 5.0, 60)) values.push_back(x);
  for (std::size_t i = 0; i < values.size(); ++i) weights.push_back(0.5 + double((i * 7919) % 13) / 13.0);
  for (BandwidthRule rule : {BandwidthRule::Silverman, BandwidthRule::Scott}) {
    KernelDensityOptions o;
    o.bandwidth = rule;
    const KernelDensity kde(values, weights, o);
    INFO(osteomap::to_string(rule) << " h " << kde.bandwidth());
    const double dx = 1e-3 * kde.bandwidth();
    double max_df = 0.0, max_d2f = 0.0, err_df = 0.0, err_d2f = 0.0;
    double worst_rel_df = 0.0, worst_rel_d2f = 0.0;
    std::vector<std::array<double, 4>> samples;
    for (double x = 5.0; x <= 65.0; x += 0.37) {
      const auto e = kde.eval(x);
      CHECK(e[0] == kde.f(x));
      CHECK(e[1] == kde.df(x));
      CHECK(e[2] == kde.d2f(x));
      const double fd1 = (kde.f(x + dx) - kde.f(x - dx)) / (2 * dx);
      const double fd2 = (kde.df(x + dx) - kde.df(x - dx)) / (2 * dx);
      const double fd2f = (kde.f(x + dx) - 2 * kde.f(x) + kde.f(x - dx)) / (dx * dx);
      max_df = std::max(max_df, std::abs(e[1]));
      max_d2f = std::max(max_d2f, std::abs(e[2]));
      err_df = std::max(err_df, std::abs(fd1 - e[1]));
      err_d2f = std::max(err_d2f, std::abs(fd2 - e[2]));
      samples.push_back({e[1], fd1, e[2], fd2});
      (void)fd2f;
    }
    // Pointwise relative error where the derivative is not near one of its zeros.
    for (const auto& s : samples) {
      if (std::abs(s[0]) > 0.01 * max_df)
        worst_rel_df = std::max(worst_rel_df, std::abs(s[1] - s[0]) / std::abs(s[0]));
      if (std::abs(s[2]) > 0.01 * max_d2f)
        worst_rel_d2f = std::max(worst_rel_d2f, std::abs(s[3] - s[2]) / std::abs(s[2]));
    }
    INFO("sup-norm relative errors f' " << err_df / max_df << ", f'' " << err_d2f / max_d2f << "; pointwise "
                                        << worst_rel_df << ", " << worst_rel_d2f);
    CHECK(err_df / max_df < 1e-5);
    CHECK(err_d2f / max_d2f < 1e-5);
    CHECK(worst_rel_df < 1e-5);
    CHECK(worst_rel_d2f < 1e-5);
    // The second derivative by a second difference of f too (looser: cancellation).
    double err2 = 0.0;
    const double dx2 = 1e-2 * kde.bandwidth();
    for (double x = 5.0; x <= 65.0; x += 0.37)
      err2 = std::max(err2,
                      std::abs((kde.f(x + dx2) - 2 * kde.f(x) + kde.f(x - dx2)) / (dx2 * dx2) - kde.d2f(x)));
    CHECK(err2 / max_d2f < 1e-4);
    // The density integrates to 1.
    double integral = 0.0;
    for (double x = -40.0; x <= 120.0; x += 0.01) integral += kde.f(x) * 0.01;
    CHECK(integral == Approx(1.0).epsilon(1e-6));
  }
}

TEST_CASE("functional regions: inflection points of Gaussian mixtures at their analytic positions",
          "[spine]") {
  SECTION("a KDE of one point per component is the mixture itself: inflections at mu ± h") {
    const std::vector<double> mu{10.0, 40.0, 75.0};
    const double h = 1.5;
    const KernelDensity kde(mu, {3.0, 1.0, 0.5}, fixed_h(h));
    const auto x = kde.inflection_points();
    REQUIRE(x.size() == 6);
    for (std::size_t k = 0; k < 3; ++k) {
      CHECK(x[2 * k] == Approx(mu[k] - h).margin(1e-8));
      CHECK(x[2 * k + 1] == Approx(mu[k] + h).margin(1e-8));
    }
  }
  SECTION("quantile samples of well-separated normals: inflections at mu ± sqrt(sigma² + h²)") {
    std::vector<double> values;
    const std::vector<std::array<double, 3>> comp{{15.0, 2.0, 600}, {40.0, 3.0, 300}, {70.0, 2.5, 200}};
    for (const auto& c : comp)
      for (double x : normal_quantiles(c[0], c[1], int(c[2]))) values.push_back(x);
    const KernelDensity kde(values, {}, fixed_h(1.2));
    const double h = kde.bandwidth();
    const auto x = kde.inflection_points();
    INFO("h " << h);
    REQUIRE(x.size() == 6);
    for (std::size_t k = 0; k < 3; ++k) {
      const double s = std::sqrt(comp[k][1] * comp[k][1] + h * h);
      // Quantile samples of finitely many points are slightly narrower than the normal: 2% of s.
      CHECK(x[2 * k] == Approx(comp[k][0] - s).margin(0.02 * s));
      CHECK(x[2 * k + 1] == Approx(comp[k][0] + s).margin(0.02 * s));
    }
  }
}

TEST_CASE("functional regions: the T1-T3 rule on synthetic densities", "[spine]") {
  const double h = 1.5;
  DensityThresholdOptions o;
  o.kde = fixed_h(h);
  SECTION("three separated modes: T_k on the falling flank of each, mu_k + h") {
    const DensityThresholds r = osteomap::density_thresholds({15.0, 30.0, 45.0}, {5.0, 2.0, 1.0}, o);
    REQUIRE(r.status == osteomap::ThresholdStatus::Ok);
    CHECK(r.inflections.size() == 6);
    CHECK(r.first_mode_mm == Approx(15.0).margin(1e-6));
    CHECK(r.t_mm[0] == Approx(16.5).margin(1e-6));
    CHECK(r.t_mm[1] == Approx(31.5).margin(1e-6));
    CHECK(r.t_mm[2] == Approx(46.5).margin(1e-6));
    CHECK(r.bandwidth_mm == h);
    CHECK(r.curve.d_mm.size() >= 2049);
    CHECK(r.curve.f.size() == r.curve.d_mm.size());
    CHECK(r.curve.d2f.size() == r.curve.d_mm.size());
  }
  SECTION("a small wiggle on a flank does not add a threshold") {
    // A weak component on the first mode's falling flank makes extra inflection points but no new step.
    const DensityThresholds clean = osteomap::density_thresholds({15.0, 30.0, 45.0}, {5.0, 2.0, 1.0}, o);
    const DensityThresholds r =
        osteomap::density_thresholds({15.0, 19.5, 30.0, 45.0}, {5.0, 0.3, 2.0, 1.0}, o);
    std::string infl;
    for (const auto& p : r.inflections)
      infl += std::to_string(p.d_mm) + " (" + std::to_string(p.prominence) + ") ";
    INFO("inflections " << infl);
    CHECK(r.inflections.size() > 6);
    REQUIRE(r.status == osteomap::ThresholdStatus::Ok);
    CHECK(r.t_mm[1] == Approx(clean.t_mm[1]).margin(0.05));
    CHECK(r.t_mm[2] == Approx(clean.t_mm[2]).margin(0.05));
    CHECK(r.t_mm[0] == Approx(clean.t_mm[0]).margin(0.3));
  }
  SECTION("a shoulder (no valley between two flanks) still gives a threshold") {
    std::vector<double> v, w;
    for (double x = 10.0; x <= 20.0; x += 0.1) v.push_back(x), w.push_back(1.0);  // body plateau
    for (double x = 20.1; x <= 32.0; x += 0.1) v.push_back(x), w.push_back(0.3);  // arch shoulder
    for (double x = 32.1; x <= 50.0; x += 0.1) v.push_back(x), w.push_back(0.1);  // processes
    o.kde = fixed_h(1.0);
    const DensityThresholds r = osteomap::density_thresholds(v, w, o);
    REQUIRE(r.status == osteomap::ThresholdStatus::Ok);
    CHECK(r.t_mm[0] == Approx(20.05).margin(0.2));
    CHECK(r.t_mm[1] == Approx(32.05).margin(0.2));
    CHECK(r.t_mm[2] == Approx(50.0).margin(0.2));
  }
  SECTION("one mode: fewer than three, NaN thresholds, no exception") {
    const DensityThresholds r = osteomap::density_thresholds({20.0}, {}, o);
    CHECK(r.status == osteomap::ThresholdStatus::FewerThan3Inflections);
    CHECK(r.inflections.size() == 2);
    CHECK(std::isnan(r.t_mm[0]));
    CHECK(std::isnan(r.t_mm[1]));
    CHECK(std::isnan(r.t_mm[2]));
  }
  SECTION("bad input throws InvalidInput") {
    CHECK_THROWS_AS(osteomap::density_thresholds({}, {}, o), InvalidInput);
    CHECK_THROWS_AS(osteomap::density_thresholds({1.0, 2.0}, {1.0}, o), InvalidInput);
    CHECK_THROWS_AS(osteomap::density_thresholds({1.0, NAN}, {}, o), InvalidInput);
    CHECK_THROWS_AS(osteomap::density_thresholds({1.0, 2.0}, {1.0, -1.0}, o), InvalidInput);
    CHECK_THROWS_AS(osteomap::density_thresholds({1.0, 2.0}, {0.0, 0.0}, o), InvalidInput);
    CHECK_THROWS_AS(osteomap::KernelDensity({3.0, 3.0}, {}), InvalidInput);  // zero spread, Silverman
    CHECK_THROWS_AS(osteomap::KernelDensity({3.0, 4.0}, {}, fixed_h(0.0)), InvalidInput);
    DensityThresholdOptions bad = o;
    bad.grid_step_mm = 0.0;
    CHECK_THROWS_AS(osteomap::density_thresholds({1.0, 2.0}, {}, bad), InvalidInput);
    double mm = 0.0;
    CHECK(osteomap::parse_bandwidth("scott", &mm) == BandwidthRule::Scott);
    CHECK(osteomap::parse_bandwidth("2.5", &mm) == BandwidthRule::Fixed);
    CHECK(mm == 2.5);
    CHECK_THROWS_AS(osteomap::parse_bandwidth("-1", &mm), InvalidInput);
    CHECK(osteomap::parse_density_weights("vertex") == DensityWeights::Vertex);
    CHECK_THROWS_AS(osteomap::parse_density_weights("faces"), InvalidInput);
  }
}

TEST_CASE("functional regions: bandwidth rules follow scipy's weighted gaussian_kde", "[spine]") {
  const std::vector<double> v{1.0, 2.0, 4.0, 7.0, 11.0};
  const std::vector<double> w{1.0, 2.0, 1.0, 3.0, 1.0};
  double sw = 0, sw2 = 0, mean = 0;
  for (std::size_t i = 0; i < v.size(); ++i) sw += w[i], sw2 += w[i] * w[i], mean += w[i] * v[i];
  mean /= sw;
  double var = 0;
  for (std::size_t i = 0; i < v.size(); ++i) var += w[i] * (v[i] - mean) * (v[i] - mean);
  var /= sw - sw2 / sw;  // numpy.cov(aweights=w, ddof=1)
  const double neff = sw * sw / sw2;
  const KernelDensity sil(v, w);
  KernelDensityOptions so;
  so.bandwidth = BandwidthRule::Scott;
  const KernelDensity sco(v, w, so);
  CHECK(sil.effective_sample_size() == Approx(neff));
  CHECK(sil.weighted_std() == Approx(std::sqrt(var)));
  CHECK(sil.bandwidth() == Approx(std::sqrt(var) * std::pow(neff * 0.75, -0.2)));
  CHECK(sco.bandwidth() == Approx(std::sqrt(var) * std::pow(neff, -0.2)));
}

namespace {

//! Area fraction of each vertebra of the phantom whose region agrees with the truth, with the true or the
//! estimated body centroid.
void check_phantom_regions(const Vec3& spacing, bool estimated) {
  const PhantomCase& pc = phantom_case(spacing);
  for (const auto& vt : pc.phantom.vertebrae) {
    Mesh mesh = *pc.meshes.at(vt.label);
    const Vec3 c = estimated ? osteomap::estimate_body_centroid(pc.phantom.labels, vt.label).centroid_mm
                             : vt.body_centroid_mm;
    const FunctionalRegionsResult r = osteomap::functional_regions(mesh, c);
    const auto& d = r.density;
    const auto area = osteomap::vertex_areas(mesh);
    const auto truth = true_regions(mesh, *pc.model, vt.label);
    auto reg = mesh.property_map<VertexIndex, int>(osteomap::prop::region).first;
    auto dist = mesh.property_map<VertexIndex, float>(osteomap::prop::dist_centroid_mm).first;
    double total = 0, agree = 0, unknown = 0;
    std::array<double, 3> agree_r{}, total_r{};
    for (VertexIndex v : mesh.vertices()) {
      const double a = area[std::size_t(v)];
      total += a;
      const int t = truth[std::size_t(v)];
      if (t == 0) {
        unknown += a;
        continue;
      }
      total_r[std::size_t(t - 1)] += a;
      if (reg[v] == t - 1) {
        agree += a;
        agree_r[std::size_t(t - 1)] += a;
      }
      CHECK(std::abs(dist[v] - (Vec3(mesh.point(v).x(), mesh.point(v).y(), mesh.point(v).z()) - c).norm()) <
            1e-4);
    }
    std::string infl;
    for (const auto& p : d.inflections)
      infl += std::to_string(p.d_mm) +
              (p.significant        ? "* "
               : p.falling_steepest ? "c "
                                    : " ") +
              (p.falling_steepest ? "(" + std::to_string(p.prominence) + ", f " + std::to_string(p.f) +
                                        ", f' " + std::to_string(p.df) + ") "
                                  : "");
    const double frac = agree / total;
    INFO("spacing " << spacing.transpose() << (estimated ? ", estimated" : ", true") << " centroid, "
                    << vt.name << ": status " << d.status << ", h " << d.bandwidth_mm << " mm, mode "
                    << d.first_mode_mm << ", T " << d.t_mm[0] << " / " << d.t_mm[1] << " / " << d.t_mm[2]
                    << " (design " << vt.t1_mm << " / " << vt.t2_mm << "); area agreement " << frac
                    << " (body " << agree_r[0] / total_r[0] << ", arch " << agree_r[1] / total_r[1]
                    << ", processes " << agree_r[2] / total_r[2] << "; no truth " << unknown / total
                    << "; design bands " << vt.band_agreement
                    << ")\n inflections (* chosen-eligible, c candidate): " << infl);
    REQUIRE(d.status == osteomap::ThresholdStatus::Ok);
    CHECK(d.t_mm[0] < d.t_mm[1]);
    CHECK(d.t_mm[1] < d.t_mm[2]);
    CHECK(frac >= 0.90);
    CHECK(r.region_area_mm2[0] + r.region_area_mm2[1] + r.region_area_mm2[2] == Approx(total));
    CHECK(r.region_vertices[0] + r.region_vertices[1] + r.region_vertices[2] ==
          std::int64_t(mesh.number_of_vertices()));
  }
}

}  // namespace

TEST_CASE("functional regions: the spine phantom's true regions, from the true centroid", "[spine]") {
  check_phantom_regions(Vec3(1, 1, 1), false);
}

TEST_CASE("functional regions: the spine phantom's true regions, from the estimated centroid", "[spine]") {
  check_phantom_regions(Vec3(1, 1, 1), true);
}

TEST_CASE("functional regions: the spine phantom's true regions at 0.5 x 0.5 x 1 mm", "[spine][slow]") {
  check_phantom_regions(Vec3(0.5, 0.5, 1.0), false);
  check_phantom_regions(Vec3(0.5, 0.5, 1.0), true);
}

TEST_CASE("functional regions: invariant under rigid motions and midpoint subdivision", "[spine]") {
  const PhantomCase& pc = phantom_case(Vec3(1, 1, 1));
  const auto& vt = pc.phantom.vertebrae[2];
  Mesh base = *pc.meshes.at(vt.label);
  const FunctionalRegionsResult r0 = osteomap::functional_regions(base, vt.body_centroid_mm);
  REQUIRE(r0.density.status == osteomap::ThresholdStatus::Ok);

  SECTION("rigid motion") {
    const Eigen::Matrix3d rot = Eigen::AngleAxisd(1.1, Vec3(0.3, -0.5, 0.8).normalized()).toRotationMatrix();
    const Vec3 tr(123.4, -56.7, 89.0);
    Mesh moved = base;
    for (VertexIndex v : moved.vertices()) {
      const Point3& p = moved.point(v);
      const Vec3 q = rot * Vec3(p.x(), p.y(), p.z()) + tr;
      moved.point(v) = Point3(q.x(), q.y(), q.z());
    }
    const FunctionalRegionsResult r1 = osteomap::functional_regions(moved, rot * vt.body_centroid_mm + tr);
    REQUIRE(r1.density.status == osteomap::ThresholdStatus::Ok);
    for (int k = 0; k < 3; ++k)
      CHECK(std::abs(r1.density.t_mm[std::size_t(k)] - r0.density.t_mm[std::size_t(k)]) < 0.5);
    INFO("rigid motion: T changes " << r1.density.t_mm[0] - r0.density.t_mm[0] << ", "
                                    << r1.density.t_mm[1] - r0.density.t_mm[1] << ", "
                                    << r1.density.t_mm[2] - r0.density.t_mm[2] << " mm");
  }
  SECTION("midpoint subdivision (area weights)") {
    Mesh fine = subdivide_midpoints(base);
    REQUIRE(fine.number_of_faces() == 4 * base.number_of_faces());
    const FunctionalRegionsResult r1 = osteomap::functional_regions(fine, vt.body_centroid_mm);
    REQUIRE(r1.density.status == osteomap::ThresholdStatus::Ok);
    INFO("subdivision: T changes " << r1.density.t_mm[0] - r0.density.t_mm[0] << ", "
                                   << r1.density.t_mm[1] - r0.density.t_mm[1] << ", "
                                   << r1.density.t_mm[2] - r0.density.t_mm[2] << " mm");
    for (int k = 0; k < 3; ++k)
      CHECK(std::abs(r1.density.t_mm[std::size_t(k)] - r0.density.t_mm[std::size_t(k)]) < 0.5);
  }
  SECTION("midpoint subdivision, fixed bandwidth (area weights)") {
    // Silverman's h depends on n_eff, which grows with the vertex count; with h fixed only the weights
    // change.
    FunctionalRegionsOptions o;
    o.density.kde = fixed_h(r0.density.bandwidth_mm);
    Mesh coarse = base, fine = subdivide_midpoints(base);
    const FunctionalRegionsResult a = osteomap::functional_regions(coarse, vt.body_centroid_mm, o);
    const FunctionalRegionsResult b = osteomap::functional_regions(fine, vt.body_centroid_mm, o);
    REQUIRE(a.density.status == osteomap::ThresholdStatus::Ok);
    REQUIRE(b.density.status == osteomap::ThresholdStatus::Ok);
    INFO("subdivision, fixed h " << a.density.bandwidth_mm << " mm: T changes "
                                 << b.density.t_mm[0] - a.density.t_mm[0] << ", "
                                 << b.density.t_mm[1] - a.density.t_mm[1] << ", "
                                 << b.density.t_mm[2] - a.density.t_mm[2] << " mm");
    for (int k = 0; k < 3; ++k)
      CHECK(std::abs(b.density.t_mm[std::size_t(k)] - a.density.t_mm[std::size_t(k)]) < 0.1);
  }
  SECTION("per-vertex weights run too") {
    FunctionalRegionsOptions o;
    o.weights = DensityWeights::Vertex;
    Mesh m = base;
    const FunctionalRegionsResult a = osteomap::functional_regions(m, vt.body_centroid_mm, o);
    INFO("vertex weights: status " << a.density.status << ", T " << a.density.t_mm[0] << " / "
                                   << a.density.t_mm[1] << " / " << a.density.t_mm[2]);
    CHECK(a.density.effective_sample_size == Approx(double(m.number_of_vertices())));
  }
}

TEST_CASE("functional regions: input checks and the fewer-than-three status on a mesh", "[spine]") {
  Mesh empty;
  CHECK_THROWS_AS(osteomap::functional_regions(empty, Vec3::Zero()), InvalidInput);
  // A single triangle far from the centroid: three distances, one mode → status, v:region −1, no throw.
  Mesh tri;
  const auto a = tri.add_vertex(Point3(10, 0, 0)), b = tri.add_vertex(Point3(0, 10, 0)),
             c = tri.add_vertex(Point3(0, 0, 11));
  tri.add_face(a, b, c);
  CHECK_THROWS_AS(osteomap::functional_regions(tri, Vec3(NAN, 0, 0)), InvalidInput);
  FunctionalRegionsOptions o;
  o.weights = DensityWeights::Vertex;
  const auto r = osteomap::functional_regions(tri, Vec3::Zero(), o);
  CHECK(r.density.status == osteomap::ThresholdStatus::FewerThan3Inflections);
  auto reg = tri.property_map<VertexIndex, int>(osteomap::prop::region);
  REQUIRE(reg.second);
  for (VertexIndex v : tri.vertices()) CHECK(reg.first[v] == -1);
  const auto areas = osteomap::vertex_areas(tri);
  const double total =
      0.5 *
      std::sqrt(
          CGAL::cross_product(tri.point(b) - tri.point(a), tri.point(c) - tri.point(a)).squared_length());
  CHECK(areas[0] + areas[1] + areas[2] == Approx(total));
}

TEST_CASE("functional regions: the stepped-kernel curve equals eval at every sample", "[spine]") {
  // Oracle: KernelDensity::eval at each sample, one exp per value. The curve steps the Gaussian along
  // blocks of 64 samples (recurrence) where step/h <= 0.25 and calls eval elsewhere; both must agree within
  // 1e-12 of the largest |value| of each curve (the summation of 3000 terms alone rounds at ~1e-13), on a
  // bimodal weighted sample, for several h/step ratios (either side of 0.25), grids shorter than, equal to
  // and longer than one block, and 1 or many threads.
  std::mt19937 rng(7);
  std::normal_distribution<double> a(20.0, 3.0), b(45.0, 6.0);
  std::uniform_real_distribution<double> w(0.2, 2.0);
  std::vector<double> values, weights;
  for (int i = 0; i < 3000; ++i) {
    values.push_back(i % 3 ? a(rng) : b(rng));
    weights.push_back(w(rng));
  }
  for (const double h : {0.05, 0.2, 1.0, 2.5}) {
    KernelDensityOptions o;
    o.bandwidth = BandwidthRule::Fixed;
    o.fixed_bandwidth_mm = h;
    const KernelDensity kde(values, weights, o);
    for (const double step : {0.01, 0.05, 0.3}) {
      for (const std::int64_t n : {std::int64_t(1), std::int64_t(64), std::int64_t(3000)}) {
        const double lo = kde.min_value() - 3.0 * h;
        for (const bool parallel : {false, true}) {
          const DensityCurve c = kde.sample(lo, step, n, parallel);
          REQUIRE(c.f.size() == std::size_t(n));
          std::array<double, 3> scale{0, 0, 0}, err{0, 0, 0};
          for (std::int64_t j = 0; j < n; ++j) {
            const double x = lo + step * double(j);
            CHECK(c.d_mm[std::size_t(j)] == x);
            const auto e = kde.eval(x);
            const std::array<double, 3> got{c.f[std::size_t(j)], c.df[std::size_t(j)], c.d2f[std::size_t(j)]};
            for (int k = 0; k < 3; ++k) {
              scale[k] = std::max(scale[k], std::abs(e[k]));
              err[k] = std::max(err[k], std::abs(got[k] - e[k]));
            }
          }
          INFO("h " << h << " step " << step << " n " << n);
          for (int k = 0; k < 3; ++k) {
            INFO("derivative " << k << ": error / scale " << err[k] / scale[k]);
            CHECK(err[k] <= 1e-12 * scale[k]);
          }
        }
      }
    }
  }
  const KernelDensity kde(values, weights);
  CHECK_THROWS_AS(kde.sample(0.0, 0.0, 10), InvalidInput);
  CHECK_THROWS_AS(kde.sample(0.0, 0.1, 0), InvalidInput);
  // The same bytes for any thread count.
  const DensityCurve one = kde.sample(0.0, 0.02, 5000, false), many = kde.sample(0.0, 0.02, 5000, true);
  CHECK(one.f == many.f);
  CHECK(one.d2f == many.d2f);
}
