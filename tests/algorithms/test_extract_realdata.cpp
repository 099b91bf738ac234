// extract_surfaces on real masks from ../shared/data (TotalSegmentator CT and MR, VerSe): every surface
// valid, volume near the voxel volume, voxel counts as in MANIFEST.json, every voxel centre on the right
// side. Skipped, with a warning, when the data are absent. OSTEOMAP_REALDATA_REPORT=1 prints the measured
// figures.
#include <CGAL/Side_of_triangle_mesh.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/mesh_checks.h"
#include "osteomap/core/mesh.h"
#include "osteomap/io/nifti.h"
#include "support.h"

using namespace osteomap;
using osteomap::test::report_enabled;
using osteomap::test::shared_file;

namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

//! Per-label voxel counts of `rel` listed in MANIFEST.json ({} when the manifest or the entry is absent).
std::map<int, std::int64_t> manifest_voxel_counts(const std::string& rel) {
  const std::string path = shared_file("MANIFEST.json");
  std::map<int, std::int64_t> out;
  if (path.empty()) return out;
  std::ifstream f(path);
  const nlohmann::json m = nlohmann::json::parse(f);
  for (const auto& e : m)
    if (e.value("path", "") == rel && e.contains("labels"))
      for (const auto& [k, v] : e["labels"].items()) out[std::stoi(k)] = v.get<std::int64_t>();
  return out;
}

//! Voxel counts of a label map.
std::map<int, std::int64_t> voxel_counts(const LabelVolume& v) {
  std::map<int, std::int64_t> out;
  for (const auto l : v.data)
    if (l != 0) ++out[l];
  return out;
}

//! Voxel centres, within the label's bounding box grown by 2 voxels, that are on the wrong side of the mesh.
std::int64_t misclassified_voxels(const Mesh& mesh, const LabelVolume& v, int label) {
  Index3 lo{v.grid.nx(), v.grid.ny(), v.grid.nz()}, hi{-1, -1, -1};
  for (std::int64_t k = 0; k < v.grid.nz(); ++k)
    for (std::int64_t j = 0; j < v.grid.ny(); ++j)
      for (std::int64_t i = 0; i < v.grid.nx(); ++i)
        if (v.at(i, j, k) == label) {
          const Index3 p{i, j, k};
          for (int a = 0; a < 3; ++a) {
            lo[std::size_t(a)] = std::min(lo[std::size_t(a)], p[std::size_t(a)]);
            hi[std::size_t(a)] = std::max(hi[std::size_t(a)], p[std::size_t(a)]);
          }
        }
  const CGAL::Side_of_triangle_mesh<Mesh, Kernel> side(mesh);
  std::int64_t bad = 0;
  for (std::int64_t k = std::max<std::int64_t>(0, lo[2] - 2); k <= std::min(v.grid.nz() - 1, hi[2] + 2); ++k)
    for (std::int64_t j = std::max<std::int64_t>(0, lo[1] - 2); j <= std::min(v.grid.ny() - 1, hi[1] + 2);
         ++j)
      for (std::int64_t i = std::max<std::int64_t>(0, lo[0] - 2); i <= std::min(v.grid.nx() - 1, hi[0] + 2);
           ++i) {
        const Vec3 w = v.grid.to_world(i, j, k);
        const auto s = side(Point3(w[0], w[1], w[2]));
        const bool want_in = v.at(i, j, k) == label;
        if ((want_in && s != CGAL::ON_BOUNDED_SIDE) || (!want_in && s != CGAL::ON_UNBOUNDED_SIDE)) ++bad;
      }
  return bad;
}

struct Expect {
  std::vector<int> labels;            //!< exactly these labels (empty: whatever the mask holds)
  double max_volume_diff_pct = -1.0;  //!< < 0: not checked, only reported
  bool check_voxel_sides = false;     //!< every voxel centre near the label on the right side
};

//! Extracts every label of `rel` with default options and checks each surface.
void check_real_mask(const std::string& rel, const Expect& expect) {
  const std::string path = shared_file(rel);
  if (path.empty()) return;
  const auto t0 = std::chrono::steady_clock::now();
  io::NiftiInfo info;
  const LabelVolume labels = io::read_labels(path, &info);
  const double t_read = seconds_since(t0);

  // Voxel counts as listed in the manifest (computed there with nibabel, independently of our reader).
  const auto counts = voxel_counts(labels);
  const auto manifest = manifest_voxel_counts(rel);
  if (!manifest.empty()) CHECK(counts == manifest);
  if (!expect.labels.empty()) {
    std::vector<int> present;
    for (const auto& [l, n] : counts) present.push_back(l);
    REQUIRE(present == expect.labels);
  }

  const auto t1 = std::chrono::steady_clock::now();
  const ExtractSurfacesResult res = extract_surfaces(labels);
  const double t_extract = seconds_since(t1);
  REQUIRE(res.surfaces.size() == counts.size());

  if (report_enabled())
    std::printf(
        "\n%s (%s, %s, affine %s, %s voxels): read %.2f s, extract_surfaces %.2f s\n"
        "  label  voxels    faces  volume_mm3  voxel_mm3   diff%%  genus comp  check%s\n",
        rel.c_str(), info.datatype_name.c_str(), labels.grid.dims_string().c_str(),
        info.affine_source.c_str(), labels.grid.linear().determinant() < 0 ? "det<0" : "det>0", t_read,
        t_extract, expect.check_voxel_sides ? "  wrong-side voxels" : "");
  double worst = 0.0;
  int worst_label = 0;
  double t_check = 0.0;
  for (const LabelSurface& s : res.surfaces) {
    INFO(rel << ": label " << s.label);
    CHECK(s.stats.voxels == counts.at(s.label));
    const auto tc = std::chrono::steady_clock::now();
    const MeshCheckReport rep = check_mesh(*s.mesh);
    t_check += seconds_since(tc);
    INFO(rep.describe());
    CHECK(rep.valid());
    CHECK(rep.closed());
    CHECK(rep.non_manifold_vertices == 0);
    CHECK(rep.outward);
    CHECK(!rep.self_intersecting);
    CHECK(rep.degenerate_faces == 0);
    const double diff = 100.0 * (s.stats.volume_mm3 - s.stats.voxel_volume_mm3) / s.stats.voxel_volume_mm3;
    INFO("volume " << s.stats.volume_mm3 << " mm3, voxel volume " << s.stats.voxel_volume_mm3 << " mm3, diff "
                   << diff << " %, iso-level " << s.iso_level);
    CHECK(s.stats.voxel_volume_mm3 == Approx(double(counts.at(s.label)) * labels.grid.voxel_volume()));
    if (expect.max_volume_diff_pct >= 0) CHECK(std::abs(diff) <= expect.max_volume_diff_pct);
    if (std::abs(diff) > std::abs(worst)) {
      worst = diff;
      worst_label = s.label;
    }
    std::int64_t wrong = -1;
    if (expect.check_voxel_sides) {
      wrong = misclassified_voxels(*s.mesh, labels, s.label);
      CHECK(wrong == 0);
    }
    if (report_enabled())
      std::printf("  %5d %7lld %8lld %11.1f %10.1f %7.3f %6d %4d  %s%s\n", s.label,
                  static_cast<long long>(s.stats.voxels), static_cast<long long>(s.stats.faces),
                  s.stats.volume_mm3, s.stats.voxel_volume_mm3, diff, s.stats.genus, s.stats.components,
                  rep.describe().c_str(), wrong >= 0 ? ("  " + std::to_string(wrong)).c_str() : "");
  }
  if (report_enabled())
    std::printf("  worst volume difference %.3f %% (label %d); check_mesh %.2f s in total\n", worst,
                worst_label, t_check);
}

std::vector<int> range(int a, int b) {
  std::vector<int> v;
  for (int l = a; l <= b; ++l) v.push_back(l);
  return v;
}

}  // namespace

TEST_CASE("extract_surfaces on real data: TotalSegmentator CT vertebrae 26-33 (3 mm RAS)",
          "[realdata][extract]") {
  Expect e;
  e.labels = range(26, 33);  // S1, L5 ... L1, T12, T11
  e.max_volume_diff_pct = 3.0;
  e.check_voxel_sides = true;
  check_real_mask("totalsegmentator/example_ct_vertebrae.nii.gz", e);
}

TEST_CASE("extract_surfaces on real data: VerSe float64 mask 16-24 (PIR oblique affine)",
          "[realdata][extract]") {
  Expect e;
  e.labels = range(16, 24);  // T9 ... L5
  e.max_volume_diff_pct = 3.0;
  e.check_voxel_sides = true;
  check_real_mask("verse/sub-verse004_seg-vert_msk.nii.gz", e);
}

TEST_CASE("extract_surfaces on real data: full TotalSegmentator segmentation (61 labels)",
          "[realdata][extract]") {
  Expect e;  // every label valid; the volume difference is reported, not bounded (thin ribs, tiny structures)
  check_real_mask("totalsegmentator/example_seg_fast_force_split.nii.gz", e);
}

TEST_CASE("extract_surfaces on real data: TotalSegmentator MR mask (LPS)", "[realdata][extract]") {
  Expect e;
  check_real_mask("totalsegmentator/example_seg_mr.nii.gz", e);
}

TEST_CASE("extract_surfaces on real data: TotalSegmentator DICOM-grid mask (LAS with det < 0)",
          "[realdata][extract]") {
  Expect e;
  check_real_mask("totalsegmentator/example_seg_dicom.nii.gz", e);
}
