// Evaluation driver (not a product part): runs analyse_followup with options that `osteomap followup` has no
// flags for yet, and writes what evaluate.py reads — meshes/<bone>.ply (every v: property), sites.csv and
// bones.csv in the columns of `osteomap followup`'s (the subset evaluate.py uses, plus the noise figures).
//
//   followup_sim_driver --baseline-image B --baseline-labels BL --followup-image F --followup-labels FL --out
//   DIR
//                       [--threads N] [--texture-change profile|absolute|signed] [--site-score
//                       evidence|product|epsilon]
//                       [--site-evidence Z] [--site-min-loss-z Z] [--site-threshold S] [--min-site-area MM2]
//                       [--site-peak-factor F] [--site-min-depth-voxels V]
//                       [--site-noise-quantile Q]
//                       [--site-extent-fraction F]
//                       [--site-epsilon E] [--evidence-gate-z Z] [--noise-exclusion MM] [--profile-depth
//                       MIN,MAX]
//                       [--profile-smoothing VOX] [--profile-margin MM] [--registration intensity|surface]
//                       [--fit-intensity] [--harmonise]
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <map>
#include <string>

#include "osteomap/algorithms/followup.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/labels.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/parallel.h"
#include "osteomap/io/atomic_file.h"
#include "osteomap/io/mesh_io.h"
#include "osteomap/io/nifti.h"
#include "osteomap/io/tables.h"

namespace fs = std::filesystem;
using namespace osteomap;

namespace {

[[noreturn]] void usage(const std::string& why) {
  std::cerr << "followup_sim_driver: " << why
            << "\n(see the comment at the top of followup_sim_driver.cpp)\n";
  std::exit(2);
}

double number(const std::string& flag, const std::string& v) {
  std::size_t used = 0;
  double x = 0;
  try {
    x = std::stod(v, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != v.size() || used == 0) usage(flag + ": not a number: " + v);
  return x;
}

}  // namespace

int main(int argc, char** argv) {
  std::map<std::string, std::string> a;
  for (int i = 1; i < argc; ++i) {
    const std::string k = argv[i];
    if (k.rfind("--", 0) != 0) usage("unexpected argument " + k);
    if (k == "--fit-intensity" || k == "--harmonise") {
      a[k] = "1";
      continue;
    }
    if (i + 1 >= argc) usage(k + " needs a value");
    a[k] = argv[++i];
  }
  for (const char* k :
       {"--baseline-image", "--baseline-labels", "--followup-image", "--followup-labels", "--out"})
    if (!a.count(k)) usage(std::string(k) + " is required");
  FollowupOptions o;
  int threads = 0;
  for (const auto& [k, v] : a) {
    if (k == "--threads")
      threads = int(number(k, v));
    else if (k == "--texture-change")
      o.texture_change = v == "profile"    ? TextureChange::Profile
                         : v == "absolute" ? TextureChange::Absolute
                         : v == "signed"   ? TextureChange::Signed
                                           : (usage(k + ": " + v), TextureChange::Profile);
    else if (k == "--site-score")
      o.site_score = v == "evidence"  ? SiteScore::Evidence
                     : v == "product" ? SiteScore::Product
                     : v == "epsilon" ? SiteScore::Epsilon
                                      : (usage(k + ": " + v), SiteScore::Evidence);
    else if (k == "--site-evidence")
      o.site_evidence = number(k, v);
    else if (k == "--site-min-loss-z")
      o.site_min_loss_z = number(k, v);
    else if (k == "--site-peak-factor")
      o.site_peak_factor = number(k, v);
    else if (k == "--site-min-depth-voxels")
      o.site_min_depth_voxels = number(k, v);
    else if (k == "--site-noise-quantile")
      o.site_noise_quantile = number(k, v);
    else if (k == "--site-extent-fraction")
      o.site_extent_fraction = number(k, v);
    else if (k == "--site-epsilon")
      o.site_epsilon = number(k, v);
    else if (k == "--site-threshold")
      o.site_threshold = number(k, v);
    else if (k == "--min-site-area")
      o.min_site_area_mm2 = number(k, v);
    else if (k == "--evidence-gate-z")
      o.evidence_gate_z = number(k, v);
    else if (k == "--noise-exclusion")
      o.noise_exclusion_mm = number(k, v);
    else if (k == "--profile-smoothing")
      o.profile.smoothing_sigma_vox = number(k, v);
    else if (k == "--profile-margin")
      o.profile.other_bone_margin_mm = number(k, v);
    else if (k == "--profile-depth") {
      const auto c = v.find(',');
      if (c == std::string::npos) usage(k + ": expected MIN,MAX");
      o.profile.depth_min_mm = number(k, v.substr(0, c));
      o.profile.depth_max_mm = number(k, v.substr(c + 1));
    } else if (k == "--registration") {
      if (v != "intensity" && v != "surface") usage(k + ": " + v);
      o.intensity_refinement = v == "intensity";
    } else if (k == "--fit-intensity")
      o.intensity.fit_intensity_map = true;
    else if (k == "--harmonise")
      o.harmonise = true;
    else if (k == "--baseline-image" || k == "--baseline-labels" || k == "--followup-image" ||
             k == "--followup-labels" || k == "--out") {
    } else
      usage("unknown option " + k);
  }
  try {
    ThreadLimit limit(threads);
    const ImageVolume bi = io::read_image(a["--baseline-image"]);
    const LabelVolume bl = io::read_labels(a["--baseline-labels"]);
    const ImageVolume fi = io::read_image(a["--followup-image"]);
    const LabelVolume fl = io::read_labels(a["--followup-labels"]);
    const FollowupResult r = analyse_followup(bi, bl, fi, fl, o);
    const fs::path dir(a["--out"]);
    io::ensure_directory(dir.string());
    io::ensure_directory((dir / "meshes").string());
    io::CsvTable bt({"label", "name", "status", "sites", "loss_median_mm", "loss_sigma_mm", "tex_median",
                     "tex_sigma", "noise_vertices", "tex_change_missing", "max_evidence",
                     "evidence_noise_quantile", "site_peak_threshold", "vertices"});
    io::CsvTable st({"label", "name", "site", "area_mm2", "max_depth_mm", "volume_mm3", "centroid_x_mm",
                     "centroid_y_mm", "centroid_z_mm", "mean_score", "max_score", "vertices"});
    for (const auto& b : r.bones) {
      const std::string stem = label_stem(b.label, LabelConvention::Wrist);
      bt.row()
          .add(b.label)
          .add(stem)
          .add(describe_outcome(b.status, b.reason))
          .add(static_cast<long long>(b.sites.size()))
          .add(b.loss_noise.median, 5)
          .add(b.loss_noise.sigma, 5)
          .add(b.texture_noise.median, 5)
          .add(b.texture_noise.sigma, 5)
          .add(static_cast<long long>(b.loss_noise.vertices))
          .add(static_cast<long long>(b.tex_change_missing))
          .add(b.max_evidence, 3)
          .add(b.evidence_noise_quantile, 3)
          .add(b.site_peak_threshold, 3)
          .add(static_cast<long long>(b.followup_surface.vertices));
      for (const auto& s : b.sites)
        st.row()
            .add(b.label)
            .add(stem)
            .add(s.id)
            .add(s.area_mm2, 3)
            .add(s.max_depth_mm, 3)
            .add(s.volume_mm3, 3)
            .add(s.centroid_mm[0], 3)
            .add(s.centroid_mm[1], 3)
            .add(s.centroid_mm[2], 3)
            .add(s.mean_score, 4)
            .add(s.max_score, 4)
            .add(static_cast<long long>(s.vertices));
      if (b.followup) io::write_mesh((dir / "meshes" / (stem + ".ply")).string(), *b.followup);
    }
    bt.write((dir / "bones.csv").string());
    st.write((dir / "sites.csv").string());
  } catch (const Error& e) {
    std::cerr << "followup_sim_driver: " << e.what() << "\n";
    return 2;
  }
  return 0;
}
