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
#include <cctype>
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
#include "osteomap/algorithms/mask_noise.h"
#include "osteomap/algorithms/paper_regions.h"
#include "osteomap/algorithms/phantom.h"
#include "osteomap/algorithms/region_stability.h"
#include "osteomap/algorithms/trabecular.h"
#include "osteomap/algorithms/vertebra_regions.h"
#include "osteomap/core/labels.h"
#include "osteomap/core/mesh.h"
#include "osteomap/io/mesh_io.h"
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

//! The estimated body centroid (estimate_body_centroid, defaults); with OSTEOMAP_EVAL_CORE_CENTROID set, the
//! estimate before its refinement by the body region (refine off: the core's centroid), for the comparison.
Vec3 estimated_centroid(const LabelVolume& labels, int label) {
  BodyCentroidOptions o;
  o.refine = std::getenv("OSTEOMAP_EVAL_CORE_CENTROID") == nullptr;
  return estimate_body_centroid(labels, label, o).centroid_mm;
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

//! A real lumbar CT with expert subregions that is not in ../shared/data, for evaluation only (never in the
//! repository): TPTBox's tests/sample_ct (github.com/Hendrik-code/TPTBox, Apache-2.0; L2–L4, L3 whole,
//! 1.5 mm) in the folder OSTEOMAP_TPTBOX_CT. "" when unset.
std::string tptbox_ct_dir() {
  const char* d = std::getenv("OSTEOMAP_TPTBOX_CT");
  return d ? std::string(d) : std::string();
}

std::string confusion_text(const RegionAgreement& a) {
  // Rows: reference body, arch, processes; entries: % of the compared area given body / arch / processes.
  std::string out;
  for (int r = 0; r < 3; ++r) {
    char b[64];
    std::snprintf(
        b, sizeof b, "%s%.1f/%.1f/%.1f", r ? "; " : "", 100 * a.confusion_mm2[r][0] / a.compared_area_mm2,
        100 * a.confusion_mm2[r][1] / a.compared_area_mm2, 100 * a.confusion_mm2[r][2] / a.compared_area_mm2);
    out += b;
  }
  return out;
}

void agreement_row(const std::string& name, Mesh& mesh, const LabelVolume& labels, int label,
                   const LabelVolume& ref, const std::array<std::vector<int>, 3>& classes, const Vec3& c) {
  const Run p = run_paper(mesh, c);
  const RegionAgreement ap = region_agreement(mesh, p.regions, labels, label, ref, classes);
  const Run k = run_canal(mesh, labels, label, c);
  const RegionAgreement ak = region_agreement(mesh, k.regions, labels, label, ref, classes);
  if (const char* dir = std::getenv("OSTEOMAP_EVAL_MESHES")) {
    fs::create_directories(dir);
    std::string fn = name;
    for (char& ch : fn)
      if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
    io::write_mesh(std::string(dir) + "/" + fn + ".ply", mesh);
  }
  std::printf("| %s | %s %.1f %% (T %.1f / %.1f / %.1f) | %s %.1f %% | %s |\n", name.c_str(),
              p.status.c_str(), 100 * ap.agreement, p.thresholds[0], p.thresholds[1], p.thresholds[2],
              k.status.c_str(), 100 * ak.agreement, confusion_text(ak).c_str());
}

void evaluate_agreement(const std::string& data) {
  std::printf("\n### Agreement with reference regions (area-weighted, 3 classes)\n\n");
  std::printf(
      "| case | paper rule | canal method | canal: %% of the area, reference body / arch / processes rows, "
      "given body/arch/processes |\n|---|---|---|---|\n");
  for (const Vec3& sp : {Vec3(1, 1, 1), Vec3(0.5, 0.5, 1.0)}) {
    SpinePhantomOptions po;
    po.spacing_mm = sp;
    const SpinePhantom ph = make_spine_phantom(po);
    LabelVolume ref(ph.labels.grid);
    for (std::size_t i = 0; i < ref.data.size(); ++i) ref.data[i] = ph.regions.data[i];
    for (const auto& vt : ph.vertebrae) {
      auto mesh = surface_of(ph.labels, vt.label);
      for (int est = 0; est < 2; ++est) {
        const Vec3 c = est ? estimated_centroid(ph.labels, vt.label) : vt.body_centroid_mm;
        char name[128];
        std::snprintf(name, sizeof name, "phantom %gx%gx%g %s, %s centroid", sp[0], sp[1], sp[2],
                      vt.name.c_str(), est ? "estimated" : "true");
        agreement_row(name, *mesh, ph.labels, vt.label, ref, kPhantomClasses, c);
      }
    }
  }
  if (const std::string ct = tptbox_ct_dir(); !ct.empty()) {
    const LabelVolume vert = io::read_labels(ct + "/sub-ct_seg-vert_label-22_msk.nii.gz");
    const LabelVolume sub = io::read_labels(ct + "/sub-ct_seg-subreg_label-22_msk.nii.gz");
    for (const auto& [l, what] : std::vector<std::pair<int, const char*>>{{22, "L3"}, {23, "L4 (cut)"}}) {
      auto mesh = surface_of(vert, l);
      agreement_row(std::string("tptbox sample_ct ") + what + ", estimated centroid", *mesh, vert, l, sub,
                    kTptboxClasses, estimated_centroid(vert, l));
    }
  }
  if (data.empty()) {
    std::printf("(real data absent: C6 skipped)\n");
    return;
  }
  const LabelVolume vert = io::read_labels(data + "/tptbox_mri/sub-mri_seg-vert_label-6_msk.nii.gz");
  const LabelVolume sub = io::read_labels(data + "/tptbox_mri/sub-mri_seg-subreg_label-6_msk.nii.gz");
  auto mesh = surface_of(vert, 6);
  const Vec3 c = estimated_centroid(vert, 6);
  agreement_row("tptbox_mri C6, estimated centroid", *mesh, vert, 6, sub, kTptboxClasses, c);
}

// --- evaluation: plausibility on real vertebrae without reference
// -------------------------------------------

struct RealVertebra {
  std::string set, name;
  int label = 0;
  bool file_centroid = false;
  Vec3 centroid = Vec3::Zero();
};

struct RealSet {
  std::string tag;
  LabelVolume labels;
  std::vector<RealVertebra> vertebrae;
};

std::vector<RealSet> real_sets(const std::string& data) {
  std::vector<RealSet> out;
  if (const std::string ct = tptbox_ct_dir(); !ct.empty()) {
    RealSet s;
    s.tag = "tptbox_ct";
    s.labels = io::read_labels(ct + "/sub-ct_seg-vert_label-22_msk.nii.gz");
    s.vertebrae.push_back({s.tag, "L3", 22, false, estimated_centroid(s.labels, 22)});
    out.push_back(std::move(s));
  }
  if (data.empty()) return out;
  {
    RealSet s;
    s.tag = "verse004";
    s.labels = io::read_labels(data + "/verse/sub-verse004_seg-vert_msk.nii.gz");
    const auto ctd =
        io::read_verse_centroids(data + "/verse/sub-verse004_seg-subreg_ctd.json", s.labels.grid);
    for (const auto& c : ctd)
      s.vertebrae.push_back({s.tag, label_stem(c.label, LabelConvention::Verse), c.label, true, c.world_mm});
    out.push_back(std::move(s));
  }
  {
    RealSet s;
    s.tag = "totalseg";
    s.labels = io::read_labels(data + "/totalsegmentator/example_ct_vertebrae.nii.gz");
    for (int l = 31; l >= 27; --l)  // L1–L5 (T12 touches the volume's border, T11 is cut, S1 is no vertebra)
      s.vertebrae.push_back(
          {s.tag, label_stem(l, LabelConvention::TotalSeg), l, false, estimated_centroid(s.labels, l)});
    out.push_back(std::move(s));
  }
  {
    RealSet s;
    s.tag = "tptbox";
    s.labels = io::read_labels(data + "/tptbox_mri/sub-mri_seg-vert_label-6_msk.nii.gz");
    s.vertebrae.push_back({s.tag, "C6", 6, false, estimated_centroid(s.labels, 6)});
    out.push_back(std::move(s));
  }
  return out;
}

void evaluate_plausibility(const std::vector<RealSet>& sets) {
  std::printf("\n### Real vertebrae without reference: region area fractions (body / arch / processes)\n\n");
  std::printf(
      "| set | vertebra | centroid | paper: status, T1/T2/T3 mm, fractions | canal: status, fractions, R_b, "
      "r, t, canal area mm2, closing |\n|---|---|---|---|---|\n");
  for (const RealSet& s : sets)
    for (const RealVertebra& v : s.vertebrae) {
      auto mesh = surface_of(s.labels, v.label);
      const Run p = run_paper(*mesh, v.centroid);
      const auto fp = fractions(*mesh, p.regions);
      const VertebraRegionsResult k = vertebra_regions(*mesh, s.labels, v.label, v.centroid);
      const auto fk = fractions(*mesh, vertex_regions_of(*mesh));
      if (const char* dir = std::getenv("OSTEOMAP_EVAL_MESHES")) {
        fs::create_directories(dir);
        io::write_mesh(std::string(dir) + "/" + s.tag + "_" + v.name + ".ply", *mesh);
      }
      const auto& L = k.landmarks;
      std::printf(
          "| %s | %s | %s | %s, %.1f/%.1f/%.1f, %.2f/%.2f/%.2f | %s, %.2f/%.2f/%.2f, %.1f, %.1f, %.1f, %.0f, "
          "%d |\n",
          s.tag.c_str(), v.name.c_str(), v.file_centroid ? "file" : "estimated", p.status.c_str(),
          p.thresholds[0], p.thresholds[1], p.thresholds[2], fp[0], fp[1], fp[2], to_string(k.status), fk[0],
          fk[1], fk[2], L.body_radius_mm, L.ball_radius_mm, L.ring_thickness_mm, L.canal_area_mm2,
          L.closing_voxels);
    }
}

void evaluate_stability_measure(const std::vector<RealSet>& sets) {
  std::printf(
      "\n### The per-vertebra stability measure (region_stability, defaults: centroid +-1 mm, scale +-10 "
      "%%)\n\n");
  std::printf(
      "| set | vertebra | paper: stable, min agreement, max dT mm, worst | canal: stable, min agreement, max "
      "dT mm, "
      "worst |\n|---|---|---|---|\n");
  int ps = 0, ks = 0, pd = 0, kd = 0, n = 0;
  auto cell = [](const RegionStabilityResult& r) {
    char b[160];
    std::snprintf(b, sizeof b, "%s, %.1f %%, %.1f, %s", r.stable ? "stable" : "**unstable**",
                  100 * r.min_agreement, r.max_threshold_change_mm, r.worst.empty() ? "-" : r.worst.c_str());
    return std::string(b);
  };
  for (const RealSet& s : sets)
    for (const RealVertebra& v : s.vertebrae) {
      auto mesh = surface_of(s.labels, v.label);
      const auto p = region_stability(*mesh, s.labels, v.label, v.centroid, RegionMethod::Paper);
      const auto k = region_stability(*mesh, s.labels, v.label, v.centroid, RegionMethod::Canal);
      RegionStabilityOptions strict;
      strict.min_agreement = 0.95;
      strict.threshold_change_voxels = 0.0;
      ps += !region_stability(*mesh, s.labels, v.label, v.centroid, RegionMethod::Paper, strict).stable;
      ks += !region_stability(*mesh, s.labels, v.label, v.centroid, RegionMethod::Canal, strict).stable;
      pd += !p.stable;
      kd += !k.stable;
      ++n;
      std::printf("| %s | %s | %s | %s |\n", s.tag.c_str(), v.name.c_str(), cell(p).c_str(), cell(k).c_str());
    }
  std::printf(
      "\nUnstable with the defaults: paper %d/%d, canal %d/%d; with 95 %% and 1.5 mm: paper %d/%d, canal "
      "%d/%d\n",
      pd, n, kd, n, ps, n, ks, n);
}

// --- evaluation: stability --------------------------------------------------------------------------------

using SearchTraits = CGAL::Search_traits_adapter<std::size_t, CGAL::Pointer_property_map<Point3>::type,
                                                 CGAL::Search_traits_3<Kernel>>;
using Tree = CGAL::Orthogonal_k_neighbor_search<SearchTraits>;

//! Regions of `from` carried to the vertices of `to` by nearest vertex.
std::vector<int> transfer(const Mesh& from, const std::vector<int>& reg, const Mesh& to) {
  std::vector<Point3> pts;
  for (VertexIndex v : from.vertices()) pts.push_back(from.point(v));
  std::vector<std::size_t> ids(pts.size());
  for (std::size_t i = 0; i < ids.size(); ++i) ids[i] = i;
  auto ppmap = CGAL::make_property_map(pts);
  Tree::Tree tree(ids.begin(), ids.end(), Tree::Splitter(), SearchTraits(ppmap));
  Tree::Distance dist(ppmap);
  std::vector<int> out(to.num_vertices(), -1);
  for (VertexIndex v : to.vertices()) {
    Tree search(tree, to.point(v), 1, 0, true, dist);
    out[std::size_t(v)] = reg[search.begin()->first];
  }
  return out;
}

//! Nearest-neighbour resampling of a mask onto an isotropic grid of the same orientation and extent.
LabelVolume resample_labels(const LabelVolume& in, double spacing) {
  const Grid& g = in.grid;
  const Vec3 sp = g.spacing();
  Index3 dims{};
  Mat4 a = g.index_to_world();
  for (int k = 0; k < 3; ++k) {
    const double len = sp[k] * double(g.dims()[std::size_t(k)]);
    dims[std::size_t(k)] = std::max<std::int64_t>(1, std::int64_t(std::llround(len / spacing)));
    a.block<3, 1>(0, k) = g.linear().col(k) / sp[k] * spacing;
  }
  // Same outer box: the first voxel's outer corner stays where it was.
  const Vec3 corner = g.to_world(Vec3(-0.5, -0.5, -0.5));
  a.topRightCorner<3, 1>() = corner + a.topLeftCorner<3, 3>() * Vec3(0.5, 0.5, 0.5);
  LabelVolume out{Grid(dims, a)};
  for (std::int64_t k = 0; k < dims[2]; ++k)
    for (std::int64_t j = 0; j < dims[1]; ++j)
      for (std::int64_t i = 0; i < dims[0]; ++i) {
        const Index3 c = g.nearest_voxel(out.grid.to_world(i, j, k));
        if (g.contains(c[0], c[1], c[2])) out.at(i, j, k) = in.at(c[0], c[1], c[2]);
      }
  return out;
}

//! Seeds of each noise row: 2, or OSTEOMAP_EVAL_SEEDS (1 … 20).
std::uint64_t noise_seeds() {
  const char* e = std::getenv("OSTEOMAP_EVAL_SEEDS");
  const long n = e ? std::strtol(e, nullptr, 10) : 2;
  return std::uint64_t(std::clamp(n, 1L, 20L));
}

//! One-voxel boundary noise: every voxel of `label` with a 6-neighbour outside it, and every background
//! voxel with a 6-neighbour in it, flips (label ↔ background) with probability p.
LabelVolume boundary_noise(const LabelVolume& in, int label, double p, std::uint64_t seed) {
  LabelVolume out = in;
  std::mt19937_64 rng(seed);
  const Grid& g = in.grid;
  for (std::int64_t k = 0; k < g.nz(); ++k)
    for (std::int64_t j = 0; j < g.ny(); ++j)
      for (std::int64_t i = 0; i < g.nx(); ++i) {
        const int v = in.at(i, j, k);
        if (v != label && v != 0) continue;
        bool boundary = false;
        const int d[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
        for (const auto& e : d) {
          const std::int64_t a = i + e[0], b = j + e[1], c = k + e[2];
          const int w = g.contains(a, b, c) ? in.at(a, b, c) : 0;
          if ((v == label) != (w == label)) boundary = true;
        }
        if (!boundary) continue;
        const double u = double(rng() >> 11) * 0x1.0p-53;
        if (u < p) out.at(i, j, k) = v == label ? 0 : label;
      }
  return out;
}

//! Collected comparisons of one (set, perturbation) cell of the table, per method.
struct Tally {
  std::vector<double> dt, agree;
  int runs = 0, status_changes = 0;
  void add(const Run& base, const Run& pert, const std::vector<double>& tb, const std::vector<double>& tp,
           double agreement) {
    ++runs;
    if (base.status != pert.status) ++status_changes;
    for (std::size_t k = 0; k < tb.size(); ++k)
      if (std::isfinite(tb[k]) && std::isfinite(tp[k])) dt.push_back(std::abs(tb[k] - tp[k]));
    agree.push_back(agreement);
  }
  static double median(std::vector<double> v) {
    if (v.empty()) return std::nan("");
    std::sort(v.begin(), v.end());
    const std::size_t n = v.size();
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
  }
  std::string text() const {
    char b[200];
    const double mx = dt.empty() ? std::nan("") : *std::max_element(dt.begin(), dt.end());
    const double mn = agree.empty() ? std::nan("") : *std::min_element(agree.begin(), agree.end());
    std::snprintf(b, sizeof b, "%.2f / %.1f | %.1f / %.1f %% | %d/%d", median(dt), mx, 100 * median(agree),
                  100 * mn, status_changes, runs);
    return b;
  }
};

struct Subject {
  std::string name;
  std::shared_ptr<Mesh> mesh;
  Run paper, canal;
  VertebraRegionsResult canal_result;
};

Subject analyse(const std::string& name, const LabelVolume& labels, int label, const Vec3& c) {
  Subject s;
  s.name = name;
  s.mesh = surface_of(labels, label);
  s.paper = run_paper(*s.mesh, c);
  s.canal_result = vertebra_regions(*s.mesh, labels, label, c);
  s.canal.ok = s.canal_result.status == VertebraRegionsStatus::Ok;
  s.canal.status = to_string(s.canal_result.status);
  s.canal.regions = vertex_regions_of(*s.mesh);
  return s;
}

//! Compares a perturbed analysis with the unperturbed one (regions carried over by nearest vertex).
void compare(const Subject& base, const Subject& pert, Tally& tp, Tally& tk, bool verbose) {
  const std::vector<int> rp = transfer(*pert.mesh, pert.paper.regions, *base.mesh);
  const std::vector<int> rk = transfer(*pert.mesh, pert.canal.regions, *base.mesh);
  const double ap = region_agreement(*base.mesh, base.paper.regions, rp);
  const double ak = region_agreement(*base.mesh, base.canal.regions, rk);
  const std::vector<double> pb{base.paper.thresholds[0], base.paper.thresholds[1], base.paper.thresholds[2]};
  const std::vector<double> pp{pert.paper.thresholds[0], pert.paper.thresholds[1], pert.paper.thresholds[2]};
  tp.add(base.paper, pert.paper, pb, pp, ap);
  const auto kb = canal_thresholds(base.canal_result.landmarks, base.canal_result.landmarks);
  const auto kp = canal_thresholds(pert.canal_result.landmarks, base.canal_result.landmarks);
  tk.add(base.canal, pert.canal, kb, kp, ak);
  if (verbose)
    std::printf(
        "    %s: paper %s→%s T %.1f/%.1f/%.1f → %.1f/%.1f/%.1f agree %.1f %%; canal %s→%s "
        "front/t/wlo/whi %.1f/%.1f/%.1f/%.1f → %.1f/%.1f/%.1f/%.1f agree %.1f %%\n",
        pert.name.c_str(), base.paper.status.c_str(), pert.paper.status.c_str(), pb[0], pb[1], pb[2], pp[0],
        pp[1], pp[2], 100 * ap, base.canal.status.c_str(), pert.canal.status.c_str(), kb[0], kb[1], kb[2],
        kb[3], kp[0], kp[1], kp[2], kp[3], 100 * ak);
}

void evaluate_stability(const std::vector<RealSet>& sets, bool verbose) {
  std::printf("\n### Stability (median / max |ΔT| mm | median / min agreement | status changes / runs)\n\n");
  std::printf(
      "| set | perturbation | paper |ΔT| | paper agreement | paper status | canal |ΔT| | canal agreement | "
      "canal status |\n|---|---|---|---|---|---|---|---|\n");
  struct Case {
    std::string tag;
    LabelVolume labels;  // unperturbed
    std::vector<std::pair<std::string, int>> vertebrae;
    std::map<int, Vec3> file_centroids;      // fixed world centroids (VerSe); others estimated on each mask
    double resample_mm = 0;                  // the resampled spacing for (a)
    std::function<LabelVolume()> resampled;  // or a generator (the phantom sampled at another spacing)
    LabelVolume truth, resampled_truth;      // the phantom's true regions (empty for real data)
  };
  std::vector<Case> cases;
  {
    Case c;
    c.tag = "phantom 1.5 mm (fractured L2)";
    SpinePhantomOptions po;
    po.spacing_mm = Vec3::Constant(1.5);
    po.fractured = {"L2"};
    const SpinePhantom ph = make_spine_phantom(po);
    c.labels = ph.labels;
    c.truth = LabelVolume(ph.labels.grid);
    for (std::size_t i = 0; i < c.truth.data.size(); ++i) c.truth.data[i] = ph.regions.data[i];
    for (const auto& [l, n] :
         std::vector<std::pair<int, std::string>>{{20, "L1"}, {21, "L2"}, {22, "L3"}, {23, "L4"}, {24, "L5"}})
      c.vertebrae.push_back({n, l});
    {
      SpinePhantomOptions q;
      q.spacing_mm = Vec3::Constant(3.0);
      q.fractured = {"L2"};
      const SpinePhantom p3 = make_spine_phantom(q);
      c.resampled_truth = LabelVolume(p3.labels.grid);
      for (std::size_t i = 0; i < p3.regions.data.size(); ++i) c.resampled_truth.data[i] = p3.regions.data[i];
      const LabelVolume l3 = p3.labels;
      c.resampled = [l3] { return l3; };
    }
    c.resample_mm = 3.0;
    cases.push_back(std::move(c));
  }
  for (const RealSet& s : sets) {
    Case c;
    c.tag = s.tag;
    c.labels = s.labels;
    for (const RealVertebra& v : s.vertebrae) {
      c.vertebrae.push_back({v.name, v.label});
      if (v.file_centroid) c.file_centroids[v.label] = v.centroid;
    }
    c.resample_mm = s.tag == "totalseg" ? 1.5 : s.tag == "tptbox" || s.tag == "tptbox_ct" ? 3.0 : 1.5;
    const LabelVolume* lp = &s.labels;
    const double mm = c.resample_mm;
    c.resampled = [lp, mm] { return resample_labels(*lp, mm); };
    cases.push_back(std::move(c));
  }
  for (Case& c : cases) {
    auto centroid = [&](const LabelVolume& lab, int l) {
      auto it = c.file_centroids.find(l);
      return it != c.file_centroids.end() ? it->second : estimated_centroid(lab, l);
    };
    std::vector<Subject> base;
    for (const auto& [n, l] : c.vertebrae) base.push_back(analyse(n, c.labels, l, centroid(c.labels, l)));
    const bool has_truth = !c.truth.data.empty();
    // The truth's own agreement between the unperturbed and the perturbed surface: the floor that the
    // comparison of two surfaces by nearest vertex leaves to any method.
    auto truth_floor = [&](const Subject& b, const Subject& p, const LabelVolume& plab,
                           const LabelVolume& ptruth, int l, std::vector<double>& out) {
      if (!has_truth) return;
      const auto tb = reference_regions_at_vertices(*b.mesh, c.labels, l, c.truth, kPhantomClasses);
      const auto tp = reference_regions_at_vertices(*p.mesh, plab, l, ptruth, kPhantomClasses);
      out.push_back(region_agreement(*b.mesh, tb, transfer(*p.mesh, tp, *b.mesh)));
    };
    // The same floor without a truth: the unperturbed canal regions as a partition of space (its region
    // voxels) read at both surfaces' vertices and compared as the method's outputs are. What a method whose
    // regions did not move at all would score: the part of the disagreement that the surfaces' change makes.
    std::map<int, VertebraRegionVoxels> base_voxels;
    auto self_floor = [&](const Subject& b, const Subject& p, int l, std::vector<double>& out) {
      auto it = base_voxels.find(l);
      if (it == base_voxels.end())
        it = base_voxels.emplace(l, vertebra_region_voxels(c.labels, l, centroid(c.labels, l))).first;
      if (it->second.status != VertebraRegionsStatus::Ok) return;
      const auto rb = regions_at_vertices(*b.mesh, it->second);
      const auto rp = regions_at_vertices(*p.mesh, it->second);
      out.push_back(region_agreement(*b.mesh, rb, transfer(*p.mesh, rp, *b.mesh)));
    };
    auto floor_text = [&](const std::vector<double>& v, const char* what = "truth") {
      if (v.empty()) return std::string();
      char b[64];
      std::snprintf(b, sizeof b, " %s: %.1f / %.1f %%", what, 100 * Tally::median(v),
                    100 * *std::min_element(v.begin(), v.end()));
      return std::string(b);
    };
    // (a) resampling
    {
      Tally tp, tk;
      std::vector<double> fl, sf;
      const LabelVolume r = c.resampled();
      for (std::size_t i = 0; i < base.size(); ++i) {
        const int l = c.vertebrae[i].second;
        const Subject p = analyse(base[i].name + " resampled", r, l, centroid(r, l));
        compare(base[i], p, tp, tk, verbose);
        truth_floor(base[i], p, r, c.resampled_truth, l, fl);
        self_floor(base[i], p, l, sf);
      }
      std::printf("| %s | resampled to %g mm%s%s | %s | %s |\n", c.tag.c_str(), c.resample_mm,
                  floor_text(fl).c_str(), floor_text(sf, "unmoved canal regions").c_str(), tp.text().c_str(),
                  tk.text().c_str());
    }
    // (b) centroid moved by 1.5 mm along ±x, ±y, ±z
    {
      Tally tp, tk;
      for (std::size_t i = 0; i < base.size(); ++i) {
        const int l = c.vertebrae[i].second;
        const Vec3 c0 = centroid(c.labels, l);
        for (int a = 0; a < 3; ++a)
          for (int sgn : {1, -1}) {
            Vec3 cc = c0;
            cc[a] += 1.5 * sgn;
            Subject p;
            p.name = base[i].name + " centroid " + (sgn > 0 ? "+" : "-") + "xyz"[a];
            p.mesh = base[i].mesh;
            Mesh m = *base[i].mesh;
            p.paper = run_paper(m, cc);
            p.canal_result = vertebra_regions(m, c.labels, l, cc);
            p.canal.status = to_string(p.canal_result.status);
            p.canal.regions = vertex_regions_of(m);
            compare(base[i], p, tp, tk, verbose);
          }
      }
      std::printf("| %s | centroid ±1.5 mm (6 directions) | %s | %s |\n", c.tag.c_str(), tp.text().c_str(),
                  tk.text().c_str());
    }
    // (c) boundary noise
    for (double pr : {0.25, 0.5}) {
      Tally tp, tk;
      std::vector<double> fl, sf, dice;
      for (std::size_t i = 0; i < base.size(); ++i) {
        const int l = c.vertebrae[i].second;
        for (std::uint64_t seed = 1; seed <= noise_seeds(); ++seed) {
          const LabelVolume n = boundary_noise(c.labels, l, pr, seed * 7919 + std::uint64_t(l));
          dice.push_back(mask_agreement(c.labels, n, l).dice);
          const Subject p = analyse(base[i].name + " noise", n, l, centroid(n, l));
          compare(base[i], p, tp, tk, verbose);
          truth_floor(base[i], p, n, c.truth, l, fl);
          self_floor(base[i], p, l, sf);
        }
      }
      std::printf("| %s | boundary noise p = %.2f (%d seeds, Dice %.3f)%s%s | %s | %s |\n", c.tag.c_str(), pr,
                  int(noise_seeds()), Tally::median(dice), floor_text(fl).c_str(),
                  floor_text(sf, "unmoved canal regions").c_str(), tp.text().c_str(), tk.text().c_str());
    }
  }
}

// --- evaluation: trabecular density ------------------------------------------------------------------------

void trabecular_row(const std::string& set, const std::string& name, const ImageVolume& img,
                    const LabelVolume& lab, int label, const Vec3& c, const std::string& truth) {
  const TrabecularResult t = trabecular_density(img, lab, label, c);
  std::printf("| %s | %s | %s | %.1f | %.1f | %.1f | %lld | %.0f | %.0f | %s |\n", set.c_str(), name.c_str(),
              to_string(t.status), t.mean, t.median, t.std, (long long)t.voxels, t.volume_mm3,
              t.body_volume_mm3, truth.c_str());
}

void evaluate_trabecular(const std::string& data) {
  std::printf(
      "\n### Trabecular density (cancellous ROI of the body: >= 3 mm from its walls, >= 5 mm from the "
      "endplates)\n\n");
  std::printf(
      "| set | vertebra | status | mean | median | std | voxels | ROI mm3 | body mm3 | truth |\n"
      "|---|---|---|---|---|---|---|---|---|---|\n");
  {
    SpinePhantomOptions po;  // default grid 0.5 x 0.5 x 1 mm, noise 20 HU
    po.osteoporotic = {"L3", "L4"};
    po.fractured = {"L2", "L4"};
    const SpinePhantom ph = make_spine_phantom(po);
    for (const auto& vt : ph.vertebrae) {
      char truth[96];
      std::snprintf(truth, sizeof truth, "%.0f HU%s%s", vt.body_cancellous_hu,
                    vt.osteoporotic ? ", osteoporotic" : "", vt.fractured ? ", fractured" : "");
      trabecular_row("phantom 0.5x0.5x1, noise 20 HU", vt.name, ph.ct, ph.labels, vt.label,
                     estimated_centroid(ph.labels, vt.label), truth);
    }
  }
  if (const std::string dir = tptbox_ct_dir(); !dir.empty()) {
    const ImageVolume ct = io::read_image(dir + "/sub-ct_label-22_ct.nii.gz");
    const LabelVolume lab = io::read_labels(dir + "/sub-ct_seg-vert_label-22_msk.nii.gz");
    trabecular_row("tptbox sample_ct (1.5 mm)", "L3", ct, lab, 22, estimated_centroid(lab, 22),
                   "not in shared/");
  }
  if (data.empty()) return;
  {
    const ImageVolume ct = io::read_image(data + "/totalsegmentator/example_ct.nii.gz");
    const LabelVolume lab = io::read_labels(data + "/totalsegmentator/example_ct_vertebrae.nii.gz");
    for (int l = 32; l >= 26; --l)
      trabecular_row("totalseg example_ct (3 mm)", label_stem(l, LabelConvention::TotalSeg), ct, lab, l,
                     estimated_centroid(lab, l), l == 32 ? "touches the volume's top" : "");
  }
  {
    const ImageVolume ct = io::read_image(data + "/totalsegmentator/example_ct_dicom_converted.nii.gz");
    const LabelVolume lab = io::read_labels(data + "/totalsegmentator/example_seg_dicom.nii.gz");
    for (int l : {32, 33})
      trabecular_row("totalseg dicom (0.98x0.98x2 mm)", label_stem(l, LabelConvention::TotalSeg), ct, lab, l,
                     estimated_centroid(lab, l), "cut by the field of view");
  }
  {
    const ImageVolume mr = io::read_image(data + "/tptbox_mri/sub-mri_label-6_T2w.nii.gz");
    const LabelVolume lab = io::read_labels(data + "/tptbox_mri/sub-mri_seg-vert_label-6_msk.nii.gz");
    trabecular_row("tptbox T2w MRI (raw intensity)", "C6", mr, lab, 6, estimated_centroid(lab, 6), "");
  }
}

// --- speed -------------------------------------------------------------------------------------------------

struct SpeedCase {
  SpinePhantom ph;
  std::shared_ptr<Mesh> mesh;
  Vec3 c;
};

const SpeedCase& speed_case(int spacing_code) {
  static std::map<int, std::unique_ptr<SpeedCase>> cache;
  auto& slot = cache[spacing_code];
  if (!slot) {
    slot = std::make_unique<SpeedCase>();
    SpinePhantomOptions po;  // 1: 1 mm isotropic; 0: the default 0.5 x 0.5 x 1 mm
    if (spacing_code == 1) po.spacing_mm = Vec3(1, 1, 1);
    slot->ph = make_spine_phantom(po);
    slot->mesh = surface_of(slot->ph.labels, 22);
    slot->c = estimated_centroid(slot->ph.labels, 22);
  }
  return *slot;
}

void BM_paper_regions(benchmark::State& state) {
  const SpeedCase& s = speed_case(int(state.range(0)));
  Mesh m = *s.mesh;
  paper_regions(m, s.c);
  for (auto _ : state) benchmark::DoNotOptimize(paper_regions(m, s.c));
  state.counters["vertices"] = double(m.number_of_vertices());
}
BENCHMARK(BM_paper_regions)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_vertebra_regions(benchmark::State& state) {
  const SpeedCase& s = speed_case(int(state.range(0)));
  Mesh m = *s.mesh;
  vertebra_regions(m, s.ph.labels, 22, s.c);
  for (auto _ : state) benchmark::DoNotOptimize(vertebra_regions(m, s.ph.labels, 22, s.c));
  state.counters["vertices"] = double(m.number_of_vertices());
}
BENCHMARK(BM_vertebra_regions)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond)->UseRealTime();

//! estimate_body_centroid on the phantom's L3 at 1 mm: the core alone (Arg 0, refine off) and refined by the
//! canal method's body region (Arg 1, the default; it prepares the vertebra as vertebra_regions does).
void BM_body_centroid(benchmark::State& state) {
  const SpeedCase& s = speed_case(1);
  BodyCentroidOptions o;
  o.refine = state.range(0) != 0;
  for (auto _ : state) benchmark::DoNotOptimize(estimate_body_centroid(s.ph.labels, 22, o));
}
BENCHMARK(BM_body_centroid)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_trabecular_density(benchmark::State& state) {
  const SpeedCase& s = speed_case(int(state.range(0)));
  trabecular_density(s.ph.ct, s.ph.labels, 22, s.c);
  for (auto _ : state) benchmark::DoNotOptimize(trabecular_density(s.ph.ct, s.ph.labels, 22, s.c));
}
BENCHMARK(BM_trabecular_density)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_region_stability(benchmark::State& state) {
  const SpeedCase& s = speed_case(1);
  Mesh m = *s.mesh;
  const RegionMethod method = state.range(0) ? RegionMethod::Canal : RegionMethod::Paper;
  region_stability(m, s.ph.labels, 22, s.c, method);
  for (auto _ : state) benchmark::DoNotOptimize(region_stability(m, s.ph.labels, 22, s.c, method));
}
BENCHMARK(BM_region_stability)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

void print_landmarks(const char* what, const VertebraRegionsResult& r) {
  const auto& L = r.landmarks;
  std::printf(
      "%s: %s R_b %.2f r %.2f canal c %.1f,%.1f,%.1f front %.2f area %.0f vol %.0f t %.2f rays %lld w "
      "%.1f..%.1f "
      "closing %d voxels %lld/%lld/%lld\n",
      what, to_string(r.status), L.body_radius_mm, L.ball_radius_mm, L.canal_centre_mm[0],
      L.canal_centre_mm[1], L.canal_centre_mm[2], L.canal_front_mm, L.canal_area_mm2, L.canal_volume_mm3,
      L.ring_thickness_mm, (long long)L.ring_rays, L.arch_w_lo_mm, L.arch_w_hi_mm, L.closing_voxels,
      (long long)r.region_voxels[0], (long long)r.region_voxels[1], (long long)r.region_voxels[2]);
}

void evaluate_debug() {
  SpinePhantomOptions po;
  po.spacing_mm = Vec3::Constant(1.5);
  po.fractured = {"L2"};
  const SpinePhantom ph = make_spine_phantom(po);
  const int l = 21;
  const Vec3 c0 = estimated_centroid(ph.labels, l);
  auto mesh = surface_of(ph.labels, l);
  print_landmarks("base", vertebra_regions(*mesh, ph.labels, l, c0));
  Vec3 c = c0;
  c[2] -= 1.5;
  print_landmarks("centroid -z", vertebra_regions(*mesh, ph.labels, l, c));
  for (std::uint64_t seed = 1; seed <= 2; ++seed)
    for (double pr : {0.25, 0.5}) {
      const LabelVolume n = boundary_noise(ph.labels, l, pr, seed * 7919 + std::uint64_t(l));
      auto m = surface_of(n, l);
      char b[64];
      std::snprintf(b, sizeof b, "noise %.2f seed %d", pr, int(seed));
      print_landmarks(b, vertebra_regions(*m, n, l, estimated_centroid(n, l)));
    }
  SpinePhantomOptions q = po;
  q.spacing_mm = Vec3::Constant(3.0);
  const SpinePhantom p3 = make_spine_phantom(q);
  auto m3 = surface_of(p3.labels, l);
  print_landmarks("3 mm", vertebra_regions(*m3, p3.labels, l, estimated_centroid(p3.labels, l)));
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
    const bool verbose = std::getenv("OSTEOMAP_EVAL_VERBOSE") != nullptr;
    const std::string only = std::getenv("OSTEOMAP_EVAL_ONLY") ? std::getenv("OSTEOMAP_EVAL_ONLY") : "";
    if (only == "debug") {
      evaluate_debug();
      return 0;
    }
    if (only.empty() || only == "agreement") evaluate_agreement(data);
    const std::vector<RealSet> sets = real_sets(data);
    if (only.empty() || only == "plausibility") evaluate_plausibility(sets);
    if (only.empty() || only == "trabecular") evaluate_trabecular(data);
    if (only.empty() || only == "measure") evaluate_stability_measure(sets);
    if (only.empty() || only == "stability") evaluate_stability(sets, verbose);
    return 0;
  }
  int n = int(rest.size());
  benchmark::Initialize(&n, rest.data());
  benchmark::RunSpecifiedBenchmarks();
  return 0;
}
