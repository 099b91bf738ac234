// run_robustness on the real TotalSegmentator example (../shared/data; skipped when absent): the signed
// pattern a systematic segmentation error must show on real anatomy — a mask grown by half a voxel makes
// internal read soft tissue (its bone mean falls), a mask shrunk by half a voxel makes external read cortex
// (its mean rises); level 0 reproduces the clean run exactly.
#include <catch2/catch.hpp>
#include <cmath>
#include <map>
#include <string>

#include "osteomap/algorithms/robustness.h"
#include "osteomap/io/nifti.h"
#include "support.h"

using namespace osteomap;
using osteomap::test::shared_file;

TEST_CASE("robustness on the TotalSegmentator example: signed biases of a half-voxel offset (real data)",
          "[robustness][real]") {
  const std::string ct = shared_file("totalsegmentator/example_ct.nii.gz");
  const std::string seg = shared_file("totalsegmentator/example_ct_vertebrae.nii.gz");
  if (ct.empty() || seg.empty()) return;
  const ImageVolume image = io::read_image(ct);
  const LabelVolume labels = io::read_labels(seg);
  RobustnessOptions o;
  o.sweeps = {{MaskNoiseModel::SurfaceOffset, {-0.5, 0.0, 0.5}}};
  o.convention = LabelConvention::TotalSeg;
  o.labels = {28, 29, 30};  // L4, L3, L2: whole vertebrae inside the field of view
  o.keep_meshes = KeepMeshes::None;
  const RobustnessResult r = run_robustness(image, labels, o);
  REQUIRE(r.spine);
  std::map<std::tuple<double, int, std::string, std::string>, double> v;
  for (const auto& row : r.rows)
    if (row.model == "surface_offset") v[{row.level, row.label, row.criterion, row.metric}] = row.value;
  for (int l : o.labels) {
    INFO("label " << l);
    CHECK(v.at({0.0, l, "internal", "bias_mean"}) == 0.0);
    CHECK(v.at({0.0, l, "", "t1_delta_mm"}) == 0.0);
    CHECK(v.at({0.0, l, "", "region_agreement"}) == Approx(1.0).margin(1e-12));
    CHECK(v.at({0.5, l, "internal", "bias_mean"}) < -20.0);
    CHECK(v.at({-0.5, l, "external", "bias_mean"}) > 20.0);
    CHECK(v.at({0.5, l, "", "dice"}) < 1.0);
    CHECK(v.at({0.5, l, "", "lost"}) == 0.0);
  }
}
