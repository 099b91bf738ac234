// run_robustness against cases whose every figure is known (algorithms/robustness.h).
//
// Oracle. A digital ball B (voxels with |c − centre| ≤ R, 1 mm grid) in an image built in layers of the
// 26-neighbourhood (L∞) distance to it: −1 the voxels of B with a 26-neighbour outside it, −2 the layer
// under those, +1 the voxels outside B with a 26-neighbour in it, +2 the ring beyond. Every vertex of an
// extracted surface lies in a grid cube with corners on both sides (marching cubes), so its nearest inside
// voxel is in layer −1 and its nearest outside voxel in layer +1 (a voxel two L∞ steps away from the other
// side is farther than the cube's corners). Giving each layer its own grey level makes the internal and
// external values of every vertex exact, clean and noisy:
// - one 26-dilation: layer +1 becomes the noisy boundary layer and layer +2 the noisy outer ring;
// - one 26-erosion: layer −2 becomes the noisy boundary layer and layer −1 the noisy outer ring.
#include <catch2/catch.hpp>
#include <cmath>
#include <map>
#include <string>
#include <tuple>

#include "algorithms/layered_ball.h"
#include "osteomap/algorithms/phantom.h"
#include "osteomap/algorithms/robustness.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"

using namespace osteomap;
using namespace osteomap::test;

namespace {

//! (bone, criterion, metric) → value of one run.
using Key = std::tuple<int, std::string, std::string>;
std::map<Key, double> rows_of(const RobustnessResult& r, const std::string& model, double level) {
  std::map<Key, double> out;
  for (const auto& row : r.rows)
    if (row.model == model && row.level == level) out[{row.label, row.criterion, row.metric}] = row.value;
  return out;
}

RobustnessOptions one_sweep(MaskNoiseModel m, std::vector<double> levels) {
  RobustnessOptions o;
  o.sweeps = {{m, std::move(levels)}};
  o.criteria = {MapCriterion::Internal, MapCriterion::External};
  return o;
}

}  // namespace

TEST_CASE("robustness: one 26-dilation makes internal read the outer ring and external the ring beyond",
          "[robustness]") {
  const LabelVolume mask = ball();
  const ImageVolume img =
      layered_image(mask, {{-3, 1000}, {-2, 1000}, {-1, 1000}, {1, 0}, {2, 300}, {3, 300}});
  const RobustnessResult r = run_robustness(img, mask, one_sweep(MaskNoiseModel::Dilate26, {1.0}));
  const auto clean = rows_of(r, "clean", 0.0);
  CHECK(clean.at({1, "internal", "mean"}) == 1000.0);
  CHECK(clean.at({1, "external", "mean"}) == 0.0);
  const auto d = rows_of(r, "dilate26", 1.0);
  CHECK(d.at({1, "internal", "bias_mean"}) == Approx(-1000.0).margin(1e-9));
  CHECK(d.at({1, "external", "bias_mean"}) == Approx(300.0).margin(1e-9));
  CHECK(d.at({1, "internal", "dhu_median"}) == Approx(1000.0).margin(1e-6));
  CHECK(d.at({1, "internal", "dhu_p95"}) == Approx(1000.0).margin(1e-6));
  CHECK(d.at({1, "external", "dhu_p95"}) == Approx(300.0).margin(1e-6));
  CHECK(d.at({1, "", "lost"}) == 0.0);
  CHECK(d.at({1, "", "components"}) == 1.0);
  CHECK(d.at({1, "", "island_vertices"}) == 0.0);
  // Dice from the voxel counts: the dilated set contains the clean one.
  std::int64_t clean_voxels = 0, ring = 0;
  for (int k = 0; k < kN; ++k)
    for (int j = 0; j < kN; ++j)
      for (int i = 0; i < kN; ++i) {
        clean_voxels += mask.at(i, j, k) != 0;
        ring += layer(mask, i, j, k) == 1;
      }
  CHECK(d.at({1, "", "voxels"}) == double(clean_voxels + ring));
  CHECK(d.at({1, "", "dice"}) == Approx(2.0 * clean_voxels / double(2 * clean_voxels + ring)).epsilon(1e-12));
  CHECK(d.at({1, "", "hausdorff_mm"}) >= 1.0);
  CHECK(d.at({1, "", "hausdorff_mm"}) <= std::sqrt(3.0) + 1e-9);
  // The surface moved outward by about one voxel.
  CHECK(d.at({1, "", "match_dist_median_mm"}) > 0.5);
  CHECK(d.at({1, "", "match_dist_median_mm"}) < 1.5);
  // Per-vertex properties on the kept noisy mesh.
  REQUIRE(r.runs.size() == 1);
  REQUIRE(r.runs[0].bones.size() == 1);
  const Mesh& m = *r.runs[0].bones[0].mesh;
  const auto delta = m.property_map<VertexIndex, float>(std::string(prop::hu_delta_prefix) + "internal");
  const auto dist = m.property_map<VertexIndex, float>(prop::match_dist_mm);
  REQUIRE(delta.second);
  REQUIRE(dist.second);
  for (VertexIndex v : m.vertices()) REQUIRE(delta.first[v] == Approx(-1000.0f).margin(1e-3));
}

TEST_CASE(
    "robustness: one 26-erosion makes internal read the layer under the boundary, external the boundary",
    "[robustness]") {
  const LabelVolume mask = ball();
  const ImageVolume img = layered_image(mask, {{-3, 1000}, {-2, 1000}, {-1, 700}, {1, 0}, {2, 0}, {3, 0}});
  const RobustnessResult r = run_robustness(img, mask, one_sweep(MaskNoiseModel::Erode26, {1.0}));
  const auto clean = rows_of(r, "clean", 0.0);
  CHECK(clean.at({1, "internal", "mean"}) == 700.0);
  CHECK(clean.at({1, "external", "mean"}) == 0.0);
  const auto d = rows_of(r, "erode26", 1.0);
  CHECK(d.at({1, "internal", "bias_mean"}) == Approx(300.0).margin(1e-9));
  CHECK(d.at({1, "external", "bias_mean"}) == Approx(700.0).margin(1e-9));
  CHECK(d.at({1, "external", "dhu_median"}) == Approx(700.0).margin(1e-6));
}

TEST_CASE("robustness: level 0 reproduces the clean run exactly, for any thread count", "[robustness]") {
  const LabelVolume mask = ball();
  const ImageVolume img = layered_image(mask, {{-3, 900}, {-2, 800}, {-1, 700}, {1, 100}, {2, 50}, {3, 0}});
  RobustnessOptions o = one_sweep(MaskNoiseModel::BoundaryFlips, {0.0, 0.3});
  o.criteria = {MapCriterion::Euclidean, MapCriterion::Internal, MapCriterion::External};
  const RobustnessResult a = run_robustness(img, mask, o);
  const auto z = rows_of(a, "boundary_flips", 0.0);
  for (const char* c : {"euclidean", "internal", "external"}) {
    CHECK(z.at({1, c, "bias_mean"}) == 0.0);
    CHECK(z.at({1, c, "dhu_p95"}) == Approx(0.0).margin(1e-9));
  }
  CHECK(z.at({1, "", "dice"}) == 1.0);
  CHECK(z.at({1, "", "match_dist_p95_mm"}) == Approx(0.0).margin(1e-9));
  // Flips move the means (internal down, external up: soft-tissue voxels inside, bone outside).
  const auto f = rows_of(a, "boundary_flips", 0.3);
  CHECK(f.at({1, "", "dice"}) < 1.0);
  CHECK(f.at({1, "internal", "bias_mean"}) < 0.0);
  CHECK(f.at({1, "external", "bias_mean"}) > 0.0);

  o.parallel = false;
  const RobustnessResult b = run_robustness(img, mask, o);
  REQUIRE(a.rows.size() == b.rows.size());
  for (std::size_t i = 0; i < a.rows.size(); ++i) {
    INFO(a.rows[i].metric << " " << a.rows[i].criterion);
    CHECK(a.rows[i].metric == b.rows[i].metric);
    CHECK(
        ((std::isnan(a.rows[i].value) && std::isnan(b.rows[i].value)) || a.rows[i].value == b.rows[i].value));
  }
}

TEST_CASE("robustness: islands and cavities are counted and their vertices classified", "[robustness]") {
  const LabelVolume mask = ball();
  const ImageVolume img = layered_image(mask, {{-3, 300}, {-2, 300}, {-1, 1000}, {1, 0}, {2, 0}, {3, 0}});
  RobustnessOptions o = one_sweep(MaskNoiseModel::Islands, {2.0});
  o.sweeps.push_back({MaskNoiseModel::Cavities, {1.0}});
  const RobustnessResult r = run_robustness(img, mask, o);
  const auto isl = rows_of(r, "islands", 2.0);
  CHECK(isl.at({1, "", "components"}) >= 2.0);
  CHECK(isl.at({1, "", "island_vertices"}) > 0.0);
  CHECK(isl.at({1, "", "cavity_vertices"}) == 0.0);
  const auto cav = rows_of(r, "cavities", 1.0);
  CHECK(cav.at({1, "", "components"}) == 2.0);
  CHECK(cav.at({1, "", "cavities"}) == 1.0);
  CHECK(cav.at({1, "", "cavity_vertices"}) > 0.0);
  CHECK(cav.at({1, "", "island_vertices"}) == 0.0);
  // The outer surface's boundary layer is untouched: internal still reads it at every surface vertex.
  CHECK(cav.at({1, "internal", "dhu_median"}) == Approx(0.0).margin(1e-6));
}

TEST_CASE("robustness: a label erased by the noise is reported lost", "[robustness]") {
  LabelVolume mask = ball();
  // A second, one-voxel-thick label far from the ball: one 6-erosion erases it.
  for (int i = 2; i < 6; ++i) mask.at(i, 2, 2) = 2;
  const ImageVolume img(mask.grid, 100.0f);
  const RobustnessResult r = run_robustness(img, mask, one_sweep(MaskNoiseModel::Erode6, {1.0}));
  const auto d = rows_of(r, "erode6", 1.0);
  CHECK(d.at({2, "", "lost"}) == 1.0);
  CHECK(d.at({1, "", "lost"}) == 0.0);
  REQUIRE(r.runs.size() == 1);
  bool noted = false;
  for (const auto& n : r.runs[0].notes) noted |= n.find("label_2") != std::string::npos;
  CHECK(noted);
}

TEST_CASE("robustness: bad options are refused before any work", "[robustness]") {
  const LabelVolume mask = ball();
  const ImageVolume img(mask.grid, 0.0f);
  RobustnessOptions o;
  o.sweeps.clear();
  CHECK_THROWS_AS(run_robustness(img, mask, o), InvalidInput);
  o = one_sweep(MaskNoiseModel::BoundaryFlips, {1.5});
  CHECK_THROWS_AS(run_robustness(img, mask, o), InvalidInput);
  o = one_sweep(MaskNoiseModel::BoundaryFlips, {0.1});
  o.labels = {7};
  CHECK_THROWS_AS(run_robustness(img, mask, o), InvalidInput);
  o = one_sweep(MaskNoiseModel::BoundaryFlips, {0.1});
  o.criteria = {MapCriterion::Normal};
  CHECK_THROWS_AS(run_robustness(img, mask, o), InvalidInput);
  CHECK_THROWS_AS(parse_noise_sweep("nonsense:1"), InvalidInput);
  CHECK_THROWS_AS(parse_noise_sweep("dilate6:1,x"), InvalidInput);
  CHECK(parse_noise_sweep("surface_offset:-1,0.5").levels == std::vector<double>{-1.0, 0.5});
  CHECK(parse_noise_sweep("dilate6").levels == default_noise_levels(MaskNoiseModel::Dilate6));
}

TEST_CASE("robustness: on the spine phantom, thresholds, regions and centroids are compared per vertebra",
          "[robustness][slow]") {
  SpinePhantomOptions po;
  po.spacing_mm = Vec3(1.0, 1.0, 1.0);
  const SpinePhantom ph = make_spine_phantom(po);
  RobustnessOptions o = one_sweep(MaskNoiseModel::Dilate6, {0.0, 1.0});
  o.convention = LabelConvention::Verse;
  o.labels = {20, 22};
  const RobustnessResult r = run_robustness(ph.ct, ph.labels, o);
  CHECK(r.spine);
  const auto clean = rows_of(r, "clean", 0.0);
  const auto z = rows_of(r, "dilate6", 0.0);
  const auto d = rows_of(r, "dilate6", 1.0);
  for (int l : {20, 22}) {
    INFO("label " << l);
    for (const char* t : {"t1", "t2"}) {
      CHECK(std::isfinite(clean.at({l, "", std::string(t) + "_mm"})));
      CHECK(z.at({l, "", std::string(t) + "_delta_mm"}) == 0.0);
      CHECK(z.at({l, "", std::string(t) + "_drift_mm"}) == 0.0);
      CHECK(z.at({l, "", std::string(t) + "_slip"}) == 0.0);
      // A one-voxel dilation moves every distance to the centroid outward by about a voxel.
      CHECK(std::abs(d.at({l, "", std::string(t) + "_delta_mm"})) < 6.0);
    }
    CHECK(z.at({l, "", "region_agreement"}) == Approx(1.0).margin(1e-12));
    CHECK(z.at({l, "", "centroid_shift_mm"}) == 0.0);
    CHECK(z.at({l, "", "status_changed"}) == 0.0);
    CHECK(z.at({l, "", "trabecular_bias"}) == 0.0);
    CHECK(d.at({l, "", "region_agreement"}) > 0.5);
    CHECK(d.at({l, "internal", "bias_mean"}) < -100.0);  // internal now reads soft tissue, not cortex
    CHECK(d.at({l, "", "centroid_shift_mm"}) < 3.0);
  }
  // Only the listed vertebrae are compared.
  for (const auto& row : r.rows) CHECK((row.label == 20 || row.label == 22));
}
