// map_texture on real CT from ../shared/data (TotalSegmentator): the lumbar vertebrae of example_ct (3 mm)
// and T12 of the DICOM-converted CT (0.98×0.98×2 mm). Oracles: the mask itself (every internal voxel belongs
// to the vertebra, every external voxel does not, since the surfaces enclose exactly the label's voxel
// centres), the order internal > euclidean > external of the mean HU at a bone surface, and every vertex
// within the image getting a value. Skipped, with a warning, when the data are absent.
// OSTEOMAP_REALDATA_REPORT=1 prints the measured means.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/map_texture.h"
#include "osteomap/core/labels.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"
#include "osteomap/io/nifti.h"
#include "support.h"

using namespace osteomap;
using osteomap::test::report_enabled;
using osteomap::test::shared_file;

namespace {

//! Mean image value over the voxels of a label.
double voxel_mean(const ImageVolume& img, const LabelVolume& labels, int label) {
  double s = 0;
  std::int64_t n = 0;
  for (std::size_t t = 0; t < labels.data.size(); ++t)
    if (labels.data[t] == label) {
      s += double(img.data[t]);
      ++n;
    }
  return n ? s / double(n) : std::nan("");
}

struct Checked {
  MapTextureResult result;
  std::int64_t in_volume = 0;   // vertices within the image
  std::int64_t unmapped = 0;    // of those, vertices missing a value for some criterion
  std::int64_t wrong_side = 0;  // internal voxels not of the label + external voxels of the label
};

//! Maps the three criteria onto one label's surface and checks it against the mask.
Checked map_and_check(Mesh mesh, const ImageVolume& img, const LabelVolume& labels, int label) {
  Checked c;
  c.result = map_texture(mesh, img);  // auto inside test: exact on these closed surfaces
  REQUIRE(c.result.stats.size() == 3);
  CHECK(c.result.inside_method == InsideMethod::Exact);
  const auto st = mesh.property_map<VertexIndex, int>(prop::map_status).first;
  const auto vi = mesh.property_map<VertexIndex, int>(prop::voxel_internal).first;
  const auto vx = mesh.property_map<VertexIndex, int>(prop::voxel_external).first;
  const auto he = mesh.property_map<VertexIndex, float>(prop::hu_euclidean).first;
  const auto hi = mesh.property_map<VertexIndex, float>(prop::hu_internal).first;
  const auto hx = mesh.property_map<VertexIndex, float>(prop::hu_external).first;
  for (auto v : mesh.vertices()) {
    if (st[v] & kMapOutsideVolume) {
      CHECK(std::isnan(he[v]));
      continue;
    }
    ++c.in_volume;
    c.unmapped += st[v] != kMapOk || std::isnan(he[v]) || std::isnan(hi[v]) || std::isnan(hx[v]);
    if (vi[v] >= 0) c.wrong_side += labels.data[std::size_t(vi[v])] != label;
    if (vx[v] >= 0) c.wrong_side += labels.data[std::size_t(vx[v])] == label;
  }
  CHECK(c.in_volume + c.result.vertices_outside_volume == c.result.vertices);
  return c;
}

}  // namespace

TEST_CASE("map_texture on TotalSegmentator example_ct: lumbar vertebrae L5-L1", "[realdata][map]") {
  const std::string ct = shared_file("totalsegmentator/example_ct.nii.gz");
  const std::string seg = shared_file("totalsegmentator/example_ct_vertebrae.nii.gz");
  if (ct.empty() || seg.empty()) return;
  const ImageVolume img = io::read_image(ct);
  const LabelVolume labels = io::read_labels(seg);
  REQUIRE(img.grid.same_as(labels.grid));
  ExtractSurfacesOptions eo;
  eo.labels = {27, 28, 29, 30, 31};
  const auto surfaces = extract_surfaces(labels, eo).surfaces;
  REQUIRE(surfaces.size() == 5);
  for (const auto& s : surfaces) {
    const std::string name = label_name(s.label, LabelConvention::TotalSeg).value_or("?");
    INFO(name << " (label " << s.label << ")");
    const Checked c = map_and_check(*s.mesh, img, labels, s.label);
    const auto& sE = c.result.stats[0];
    const auto& sI = c.result.stats[1];
    const auto& sX = c.result.stats[2];
    INFO("means: internal " << sI.mean << ", euclidean " << sE.mean << ", external " << sX.mean);
    CHECK(c.result.vertices_outside_volume == 0);  // the lumbar spine lies well within the field of view
    CHECK(c.unmapped == 0);                        // every vertex within the image gets every value
    CHECK(c.wrong_side == 0);
    CHECK(sI.mean > sX.mean);
    CHECK(sE.mean > sX.mean);
    CHECK(sE.mean < sI.mean);
    if (report_enabled())
      std::printf(
          "example_ct %s: %lld vertices, mean HU internal %.1f, euclidean %.1f, external %.1f; voxels %.1f\n",
          name.c_str(), static_cast<long long>(c.result.vertices), sI.mean, sE.mean, sX.mean,
          voxel_mean(img, labels, s.label));
  }
}

TEST_CASE("map_texture on the DICOM-converted CT: T12", "[realdata][map]") {
  const std::string ct = shared_file("totalsegmentator/example_ct_dicom_converted.nii.gz");
  const std::string seg = shared_file("totalsegmentator/example_seg_dicom.nii.gz");
  if (ct.empty() || seg.empty()) return;
  const ImageVolume img = io::read_image(ct);
  const LabelVolume labels = io::read_labels(seg);
  REQUIRE(img.grid.same_as(labels.grid));
  const int t12 = 32;
  // The data README: mean HU of T12 ≈ 267 (over its voxels).
  const double vmean = voxel_mean(img, labels, t12);
  CHECK(vmean == Approx(267.0).margin(10.0));
  ExtractSurfacesOptions eo;
  eo.labels = {t12};
  const auto surfaces = extract_surfaces(labels, eo).surfaces;
  REQUIRE(surfaces.size() == 1);
  const Checked c = map_and_check(*surfaces[0].mesh, img, labels, t12);
  const auto& sE = c.result.stats[0];
  const auto& sI = c.result.stats[1];
  const auto& sX = c.result.stats[2];
  INFO("T12 means: internal " << sI.mean << ", euclidean " << sE.mean << ", external " << sX.mean
                              << "; voxels " << vmean << "; " << c.result.vertices_outside_volume << " of "
                              << c.result.vertices << " vertices outside the image");
  CHECK(c.in_volume > 1000);
  CHECK(c.unmapped == 0);
  CHECK(c.wrong_side == 0);
  CHECK(sI.mean > sX.mean);
  CHECK(sE.mean > sX.mean);
  CHECK(sE.mean < sI.mean);
  // The surface samples the cortex, denser than the vertebra's mean over all its voxels.
  CHECK(sI.mean > vmean);
  if (report_enabled())
    std::printf(
        "dicom T12: %lld vertices (%lld outside the image), mean HU internal %.1f (median %.1f), euclidean "
        "%.1f (median %.1f), external %.1f; voxel mean %.1f\n",
        static_cast<long long>(c.result.vertices), static_cast<long long>(c.result.vertices_outside_volume),
        sI.mean, sI.median, sE.mean, sE.median, sX.mean, vmean);
}
