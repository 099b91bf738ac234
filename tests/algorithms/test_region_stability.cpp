// Stability of the regions (region_stability.h) and the stability bars of issue 10 where they are met: the
// phantom and real vertebrae under 1.5 mm moves of the centroid, the per-vertebra measure, and the paper
// rule's known instability on VerSe sub-verse004 L5 (T2 25.0 → 44.6 mm with a 1–2 mm centroid move).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

#include "osteomap/algorithms/body_centroid.h"
#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/mask_noise.h"
#include "osteomap/algorithms/phantom.h"
#include "osteomap/algorithms/region_stability.h"
#include "osteomap/algorithms/vertebra_regions.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/mesh.h"
#include "osteomap/io/nifti.h"
#include "osteomap/io/verse.h"
#include "support.h"

using namespace osteomap;

namespace {

Mesh surface(const LabelVolume& lab, int label) {
  ExtractSurfacesOptions eo;
  eo.labels = {label};
  return *extract_surfaces(lab, eo).surfaces.at(0).mesh;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

const SpinePhantom& phantom() {
  static const SpinePhantom ph = [] {
    SpinePhantomOptions po;
    po.spacing_mm = Vec3(1, 1, 1);
    po.noise_hu = 0.0;
    po.supersampling = 1;
    po.fractured = {"L2"};
    return make_spine_phantom(po);
  }();
  return ph;
}

}  // namespace

TEST_CASE("region stability: runs, names, the mesh left as the unperturbed run", "[spine][stability]") {
  const SpinePhantom& ph = phantom();
  const auto& vt = ph.vertebrae[2];
  for (RegionMethod m : {RegionMethod::Canal, RegionMethod::Paper}) {
    Mesh mesh = surface(ph.labels, vt.label);
    const RegionStabilityResult r = region_stability(mesh, ph.labels, vt.label, vt.body_centroid_mm, m);
    INFO(to_string(m) << ": stable " << r.stable << ", min agreement " << r.min_agreement << ", max |dT| "
                      << r.max_threshold_change_mm << ", worst " << r.worst);
    REQUIRE(r.runs.size() == 8);
    CHECK(r.status == "ok");
    CHECK(r.status_changes == 0);
    for (const auto& run : r.runs) {
      CHECK(run.agreement >= r.min_agreement);
      CHECK(run.agreement <= 1.0);
    }
    // The phantom is stable under 1 mm moves and a 10 % change of the method's scale.
    CHECK(r.stable);
    // The mesh carries the unperturbed regions.
    Mesh fresh = surface(ph.labels, vt.label);
    if (m == RegionMethod::Canal)
      vertebra_regions(fresh, ph.labels, vt.label, vt.body_centroid_mm);
    else
      paper_regions(fresh, vt.body_centroid_mm);
    CHECK(vertex_regions_of(mesh) == vertex_regions_of(fresh));
  }
  CHECK(parse_region_method("paper") == RegionMethod::Paper);
  CHECK_THROWS_AS(parse_region_method("inflection"), InvalidInput);
  RegionStabilityOptions bad;
  bad.scale_change = 0.7;
  Mesh mesh = surface(ph.labels, vt.label);
  CHECK_THROWS_AS(region_stability(mesh, ph.labels, vt.label, vt.body_centroid_mm, RegionMethod::Paper, bad),
                  InvalidInput);
}

TEST_CASE("region stability: centroid moved by 1.5 mm in 6 directions, phantom (bars)",
          "[spine][stability]") {
  // Issue 10's bars: median |ΔT| <= 1.5 mm and median agreement with the unperturbed regions >= 95 %.
  const SpinePhantom& ph = phantom();
  for (RegionMethod m : {RegionMethod::Canal, RegionMethod::Paper}) {
    std::vector<double> dt, agree;
    for (const auto& vt : ph.vertebrae) {
      RegionStabilityOptions o;
      o.centroid_shift_mm = 1.5;
      Mesh mesh = surface(ph.labels, vt.label);
      const RegionStabilityResult r = region_stability(mesh, ph.labels, vt.label, vt.body_centroid_mm, m, o);
      for (std::size_t k = 0; k < 6; ++k) {
        agree.push_back(r.runs[k].agreement);
        dt.push_back(r.runs[k].max_threshold_change_mm);
      }
    }
    INFO(to_string(m) << ": median max|dT| " << median(dt) << " mm, median agreement " << median(agree));
    CHECK(median(dt) <= 1.5);
    CHECK(median(agree) >= 0.95);
  }
}

TEST_CASE("region stability: VerSe sub-verse004, centroid moves (bars) and the paper rule's L5",
          "[spine][stability][realdata]") {
  const std::string mp = test::shared_file("verse/sub-verse004_seg-vert_msk.nii.gz");
  const std::string cp = test::shared_file("verse/sub-verse004_seg-subreg_ctd.json");
  if (mp.empty() || cp.empty()) return;
  const LabelVolume lab = io::read_labels(mp);
  const auto ctd = io::read_verse_centroids(cp, lab.grid);
  std::vector<double> agree;
  for (const auto& c : ctd) {
    Mesh mesh = surface(lab, c.label);
    RegionStabilityOptions o;
    o.centroid_shift_mm = 1.5;
    const RegionStabilityResult r = region_stability(mesh, lab, c.label, c.world_mm, RegionMethod::Canal, o);
    CHECK(r.status == "ok");
    for (std::size_t k = 0; k < 6; ++k) agree.push_back(r.runs[k].agreement);
    if (c.label == 24) {  // L5
      Mesh m5 = surface(lab, 24);
      const RegionStabilityResult p = region_stability(m5, lab, 24, c.world_mm, RegionMethod::Paper);
      INFO("paper rule on L5: max |dT| " << p.max_threshold_change_mm << " mm, min agreement "
                                         << p.min_agreement);
      CHECK_FALSE(p.stable);
      CHECK(p.max_threshold_change_mm > 5.0);
    }
  }
  INFO("canal method, 9 vertebrae x 6 moves: median agreement " << median(agree));
  CHECK(median(agree) >= 0.95);
}

namespace {

//! The canal method's regions of space (its region cells read at the clean surface's vertices) and its
//! thresholds, for a perturbed mask against the clean one: issue 10's stability under perturbations of the
//! mask, with the comparison's own floor removed (both runs are read at the same vertices).
struct Moved {
  double agreement = 0.0;
  double max_dt_mm = 0.0;
};
Moved compare(const Mesh& clean_mesh, const VertebraRegionVoxels& clean, const VertebraRegionVoxels& moved) {
  REQUIRE(clean.status == VertebraRegionsStatus::Ok);
  REQUIRE(moved.status == VertebraRegionsStatus::Ok);
  Moved m;
  m.agreement = region_agreement(clean_mesh, regions_at_vertices(clean_mesh, clean),
                                 regions_at_vertices(clean_mesh, moved));
  const std::vector<double> a = canal_thresholds(clean.landmarks, clean.landmarks);
  const std::vector<double> b = canal_thresholds(moved.landmarks, clean.landmarks);
  for (std::size_t k = 0; k < a.size(); ++k) m.max_dt_mm = std::max(m.max_dt_mm, std::abs(a[k] - b[k]));
  return m;
}

VertebraRegionVoxels canal_voxels(const LabelVolume& lab, int label, const VertebraRegionsOptions& o = {}) {
  return vertebra_region_voxels(lab, label, estimate_body_centroid(lab, label).centroid_mm, o);
}

//! Median agreement and |ΔT| of the canal method under one-voxel boundary flips (p, seeds 1 and 2) of each
//! label, with the analysis grid of `o`.
std::pair<double, double> under_noise(const LabelVolume& lab, const std::vector<int>& labels, double p,
                                      const VertebraRegionsOptions& o) {
  std::vector<double> agree, dt;
  for (int l : labels) {
    const Mesh mesh = surface(lab, l);
    const VertebraRegionVoxels clean = canal_voxels(lab, l, o);
    for (std::uint64_t seed : {1u, 2u}) {
      MaskNoiseOptions no;
      no.level = p;
      no.seed = seed;
      no.labels = {l};
      const LabelVolume noisy = perturb_mask(lab, no).mask;
      const Moved m = compare(mesh, clean, canal_voxels(noisy, l, o));
      agree.push_back(m.agreement);
      dt.push_back(m.max_dt_mm);
    }
  }
  return {median(agree), median(dt)};
}

}  // namespace

TEST_CASE("region stability: one-voxel boundary noise, phantom (bars; the mask's own voxels fall short)",
          "[spine][stability]") {
  // Issue 10 part 2 (c): every boundary voxel flips with p = 0.5. On the smoothed analysis grid (default) the
  // regions keep >= 95 % of the area and the thresholds move by <= 1.5 mm (median); on the mask's own voxels
  // (analysis_spacing_mm = 0, the method before) a one-voxel dent thins the ring and the regions move.
  const SpinePhantom& ph = phantom();
  std::vector<int> labels;
  for (const auto& vt : ph.vertebrae) labels.push_back(vt.label);
  const auto now = under_noise(ph.labels, labels, 0.5, {});
  VertebraRegionsOptions native;
  native.analysis_spacing_mm = 0.0;
  const auto before = under_noise(ph.labels, labels, 0.5, native);
  INFO("analysis grid: median agreement " << now.first << ", median max|dT| " << now.second
                                          << " mm; the mask's own voxels: " << before.first << ", "
                                          << before.second << " mm");
  CHECK(now.first >= 0.95);
  CHECK(now.second <= 1.5);
  CHECK(before.first < now.first);
}

TEST_CASE("region stability: the phantom sampled at 1.5 and at 3 mm (bar)", "[spine][stability]") {
  // Issue 10 part 2 (a): the same anatomy on two grids. Both runs' region cells are read at the 1.5 mm
  // surface's vertices.
  auto make = [](double s) {
    SpinePhantomOptions po;
    po.spacing_mm = Vec3(s, s, s);
    po.noise_hu = 0.0;
    po.supersampling = 1;
    po.fractured = {"L2"};
    return make_spine_phantom(po);
  };
  const SpinePhantom fine = make(1.5), coarse = make(3.0);
  std::vector<double> agree, dt;
  for (const auto& vt : fine.vertebrae) {
    const Mesh mesh = surface(fine.labels, vt.label);
    const Moved m = compare(mesh, canal_voxels(fine.labels, vt.label), canal_voxels(coarse.labels, vt.label));
    INFO(vt.name << ": agreement " << m.agreement << ", max|dT| " << m.max_dt_mm << " mm");
    CHECK(m.agreement >= 0.93);
    agree.push_back(m.agreement);
    dt.push_back(m.max_dt_mm);
  }
  INFO("median agreement " << median(agree) << ", median max|dT| " << median(dt) << " mm");
  CHECK(median(agree) >= 0.95);
  CHECK(median(dt) <= 1.5);
}

TEST_CASE("region stability: one-voxel boundary noise on VerSe sub-verse004 (bars)",
          "[spine][stability][realdata]") {
  const std::string vp = test::shared_file("verse/sub-verse004_seg-vert_msk.nii.gz");
  if (!vp.empty()) {
    const LabelVolume lab = io::read_labels(vp);
    std::vector<int> labels;
    for (int l = 16; l <= 24; ++l) labels.push_back(l);  // T9–L5
    const auto r = under_noise(lab, labels, 0.5, {});
    INFO("VerSe T9-L5, p = 0.5: median agreement " << r.first << ", median max|dT| " << r.second << " mm");
    CHECK(r.first >= 0.95);
    CHECK(r.second <= 1.5);
  }
}
