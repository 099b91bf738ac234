// Warnings of analyse_spine (issue 15 part 3): a given centroid far from its vertebra, and thresholds T_k
// that the paper's rule takes from another inflection when the bandwidth changes by ±10 %.
#include <catch2/catch.hpp>
#include <string>

#include "osteomap/algorithms/phantom.h"
#include "osteomap/algorithms/spine.h"
#include "osteomap/io/nifti.h"
#include "support.h"

using namespace osteomap;

namespace {

bool has_warning(const VertebraAnalysis& v, const std::string& part) {
  for (const auto& w : v.warnings)
    if (w.find(part) != std::string::npos) return true;
  return false;
}

const SpinePhantom& phantom_2mm() {
  static const SpinePhantom p = [] {
    SpinePhantomOptions o;
    o.spacing_mm = Vec3(2, 2, 2);
    o.seed = 4;
    return make_spine_phantom(o);
  }();
  return p;
}

}  // namespace

TEST_CASE("spine warnings: a centroid of another vertebra is flagged, the true one is not", "[spine]") {
  const SpinePhantom& ph = phantom_2mm();
  SpineOptions o;
  o.only = {21, 22};
  o.stability = false;
  o.centroids_mm[21] = ph.vertebrae[1].body_centroid_mm;  // L2's own body centroid
  o.centroids_mm[22] = ph.vertebrae[1].body_centroid_mm;  // L3 given L2's: 32 mm (one pitch) away
  const SpineAnalysis a = analyse_spine(ph.ct, ph.labels, o);
  REQUIRE(a.vertebrae.size() == 2);
  CHECK_FALSE(has_warning(a.vertebrae[0], "centroid"));
  CHECK(has_warning(a.vertebrae[1], "outside the vertebra's voxels"));
  CHECK(has_warning(a.vertebrae[1], "from the thickest part of the vertebra"));
  // Estimated centroids are never flagged as given ones.
  SpineOptions e;
  e.only = {22};
  e.stability = false;
  const SpineAnalysis b = analyse_spine(ph.ct, ph.labels, e);
  CHECK_FALSE(has_warning(b.vertebrae[0], "centroid"));
}

TEST_CASE("spine warnings: the check can be switched off and never fires on the phantom's T1, T2",
          "[spine]") {
  const SpinePhantom& ph = phantom_2mm();
  SpineOptions o;
  o.stability = false;
  const SpineAnalysis a = analyse_spine(ph.ct, ph.labels, o);
  for (const auto& v : a.vertebrae) {
    INFO(v.name);
    CHECK_FALSE(has_warning(v, "T1 "));
    CHECK_FALSE(has_warning(v, "T2 "));
  }
  o.bandwidth_check = 0.0;
  o.centroids_mm[20] = ph.vertebrae[4].body_centroid_mm;
  const SpineAnalysis b = analyse_spine(ph.ct, ph.labels, o);
  for (const auto& v : b.vertebrae) CHECK_FALSE(has_warning(v, "bandwidth"));
}

TEST_CASE(
    "spine warnings: the TotalSegmentator example's L4 T3, which moves with the bandwidth, is flagged "
    "(real data)",
    "[spine][real]") {
  const std::string ct = test::shared_file("totalsegmentator/example_ct.nii.gz");
  const std::string seg = test::shared_file("totalsegmentator/example_ct_vertebrae.nii.gz");
  if (ct.empty() || seg.empty()) return;
  SpineOptions o;
  o.convention = LabelConvention::TotalSeg;
  o.stability = false;
  // L4. From the core centroid its T2/T3 were 48.4/66.5 mm on this mask and 38.2/48.8 mm on it resampled
  // to 1.5 mm (issue 10); from the body region's centroid they are 37.8/46.9 mm here and 37.1/46.9 mm
  // resampled (bench/README.md), and T3 still takes another inflection at bandwidth × 1.1 (64.8 mm).
  o.only = {28};
  const SpineAnalysis a = analyse_spine(io::read_image(ct), io::read_labels(seg), o);
  REQUIRE(a.vertebrae.size() == 1);
  CHECK(has_warning(a.vertebrae[0], "T3 46.9 mm"));
  CHECK_FALSE(has_warning(a.vertebrae[0], "T2 "));
  CHECK_FALSE(has_warning(a.vertebrae[0], "T1 "));
}
