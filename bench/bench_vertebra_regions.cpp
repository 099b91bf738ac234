// Vertebral regions (paper rule, canal method), trabecular density: speed (Google Benchmark) and, with
// `--evaluate`, the quality tables of bench/README.md (agreement with the phantom's truth and the TPTBox C6
// expert subregions, plausibility on VerSe and TotalSegmentator, stability under resampling, centroid
// moves and boundary noise, trabecular HU). Real data are read from ../shared/data (or $OSTEOMAP_SHARED_DATA)
// and skipped when absent.
#include <CGAL/Orthogonal_k_neighbor_search.h>
#include <CGAL/Search_traits_3.h>
#include <CGAL/Search_traits_adapter.h>
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "osteomap/algorithms/body_centroid.h"
#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/paper_regions.h"
#include "osteomap/algorithms/phantom.h"
#include "osteomap/algorithms/vertebra_regions.h"
#include "osteomap/core/labels.h"
#include "osteomap/core/mesh.h"
#include "osteomap/io/nifti.h"
#include "osteomap/io/verse.h"

using namespace osteomap;
namespace fs = std::filesystem;

namespace {

std::string shared_dir() {
  if (const char* e = std::getenv("OSTEOMAP_SHARED_DATA")) return e;
  for (const char* d : {"../shared/data", "../../shared/data", "/work/shared/data"})
    if (fs::is_directory(d)) return d;
  return {};
}

std::shared_ptr<Mesh> surface_of(const LabelVolume& labels, int label) {
  ExtractSurfacesOptions o;
  o.labels = {label};
  return extract_surfaces(labels, o).surfaces.at(0).mesh;
}

const std::array<std::vector<int>, 3> kTptboxClasses{{{49, 50}, {41}, {42, 43, 44, 45, 46, 47, 48}}};
const std::array<std::vector<int>, 3> kPhantomClasses{{{1}, {2}, {3}}};

//! One run of a method on one vertebra.
struct Run {
  bool ok = false;
  std::string status;
  std::vector<int> regions;
  std::vector<double> thresholds;  // paper: T1, T2, T3; canal: front, t, w_lo, w_hi
};

Run run_paper(Mesh& mesh, const Vec3& c, const PaperRuleOptions& o = {}) {
  const PaperRegionsResult r = paper_regions(mesh, c, o);
  Run out;
  out.ok = has_regions(r.density.status);
  out.status = to_string(r.density.status);
  out.regions = vertex_regions_of(mesh);
  out.thresholds = {r.density.t_mm[0], r.density.t_mm[1], r.density.t_mm[2]};
  return out;
}

Run run_canal(Mesh& mesh, const LabelVolume& labels, int label, const Vec3& c,
              const VertebraRegionsOptions& o = {}) {
  const VertebraRegionsResult r = vertebra_regions(mesh, labels, label, c, o);
  Run out;
  out.ok = r.status == VertebraRegionsStatus::Ok;
  out.status = to_string(r.status);
  out.regions = vertex_regions_of(mesh);
  const auto& L = r.landmarks;
  out.thresholds = {L.canal_front_mm, L.ring_thickness_mm, L.arch_w_lo_mm, L.arch_w_hi_mm};
  return out;
}

std::array<double, 3> fractions(const Mesh& mesh, const std::vector<int>& reg) {
  const auto a = vertex_areas(mesh);
  std::array<double, 3> f{};
  double tot = 0;
  for (std::size_t v = 0; v < a.size(); ++v) {
    tot += a[v];
    if (reg[v] >= 0) f[std::size_t(reg[v])] += a[v];
  }
  for (double& x : f) x /= tot;
  return f;
}

// --- evaluation: agreement --------------------------------------------------------------------------------

void agreement_row(const std::string& name, Mesh& mesh, const LabelVolume& labels, int label,
                   const LabelVolume& ref, const std::array<std::vector<int>, 3>& classes, const Vec3& c) {
  const Run p = run_paper(mesh, c);
  const RegionAgreement ap = region_agreement(mesh, p.regions, labels, label, ref, classes);
  const Run k = run_canal(mesh, labels, label, c);
  const RegionAgreement ak = region_agreement(mesh, k.regions, labels, label, ref, classes);
  const auto fr = fractions(mesh, k.regions);
  std::printf("| %s | %s %.1f %% (T %.1f / %.1f / %.1f) | %s %.1f %% | %.2f / %.2f / %.2f |\n", name.c_str(),
              p.status.c_str(), 100 * ap.agreement, p.thresholds[0], p.thresholds[1], p.thresholds[2],
              k.status.c_str(), 100 * ak.agreement, fr[0], fr[1], fr[2]);
}

void evaluate_agreement(const std::string& data) {
  std::printf("\n### Agreement with reference regions (area-weighted, 3 classes)\n\n");
  std::printf("| case | paper rule | canal method | canal fractions body/arch/proc |\n|---|---|---|---|\n");
  for (const Vec3& sp : {Vec3(1, 1, 1), Vec3(0.5, 0.5, 1.0)}) {
    SpinePhantomOptions po;
    po.spacing_mm = sp;
    const SpinePhantom ph = make_spine_phantom(po);
    LabelVolume ref(ph.labels.grid);
    for (std::size_t i = 0; i < ref.data.size(); ++i) ref.data[i] = ph.regions.data[i];
    for (const auto& vt : ph.vertebrae) {
      auto mesh = surface_of(ph.labels, vt.label);
      for (int est = 0; est < 2; ++est) {
        const Vec3 c = est ? estimate_body_centroid(ph.labels, vt.label).centroid_mm : vt.body_centroid_mm;
        char name[128];
        std::snprintf(name, sizeof name, "phantom %gx%gx%g %s, %s centroid", sp[0], sp[1], sp[2],
                      vt.name.c_str(), est ? "estimated" : "true");
        agreement_row(name, *mesh, ph.labels, vt.label, ref, kPhantomClasses, c);
      }
    }
  }
  if (data.empty()) {
    std::printf("(real data absent: C6 skipped)\n");
    return;
  }
  const LabelVolume vert = io::read_labels(data + "/tptbox_mri/sub-mri_seg-vert_label-6_msk.nii.gz");
  const LabelVolume sub = io::read_labels(data + "/tptbox_mri/sub-mri_seg-subreg_label-6_msk.nii.gz");
  auto mesh = surface_of(vert, 6);
  const Vec3 c = estimate_body_centroid(vert, 6).centroid_mm;
  agreement_row("tptbox_mri C6, estimated centroid", *mesh, vert, 6, sub, kTptboxClasses, c);
}

}  // namespace

int main(int argc, char** argv) {
  bool evaluate = false;
  std::vector<char*> rest;
  for (int i = 0; i < argc; ++i) {
    if (std::strcmp(argv[i], "--evaluate") == 0)
      evaluate = true;
    else
      rest.push_back(argv[i]);
  }
  if (evaluate) {
    const std::string data = shared_dir();
    evaluate_agreement(data);
    return 0;
  }
  int n = int(rest.size());
  benchmark::Initialize(&n, rest.data());
  benchmark::RunSpecifiedBenchmarks();
  return 0;
}
