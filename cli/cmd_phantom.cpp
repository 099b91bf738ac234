// `osteomap phantom spine`: the built-in lumbar spine phantom (CT, masks, centroids, ground truth).
// `osteomap phantom wrist`: the built-in wrist phantom (baseline and follow-up MRI, masks, erosion truth).
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "commands.h"
#include "osteomap/algorithms/phantom.h"
#include "osteomap/algorithms/wrist_phantom.h"
#include "osteomap/core/errors.h"
#include "osteomap/io/phantom_io.h"
#include "osteomap/io/provenance.h"

namespace osteomap::cli {

namespace {

struct SpineArgs {
  std::string out;
  std::string seed = "1";
  std::string spacing = "0.5,0.5,1.0";
  double noise = 20.0;
  std::vector<std::string> osteoporotic;
  std::vector<std::string> fracture;
};

//! A non-negative integer below 2^64. \throw InvalidInput naming the text.
std::uint64_t parse_seed(const std::string& text) {
  const std::string bad = "--seed '" + text + "': expected a non-negative integer";
  if (text.empty() || text.size() > 20 || text.find_first_not_of("0123456789") != std::string::npos)
    throw InvalidInput(bad);
  try {
    return std::stoull(text);
  } catch (const std::exception&) {
    throw InvalidInput(bad);
  }
}

//! "0.5,0.5,1.0" or "1" (isotropic). \throw InvalidInput naming the text.
Vec3 parse_spacing(const std::string& text) {
  std::vector<double> v;
  std::stringstream ss(text);
  std::string item;
  const std::string bad = "--spacing '" + text + "': expected three numbers in mm, e.g. 0.5,0.5,1.0 (or one)";
  while (std::getline(ss, item, ',')) {
    std::size_t used = 0;
    double x = 0;
    try {
      x = std::stod(item, &used);
    } catch (const std::exception&) {
      throw InvalidInput(bad);
    }
    while (used < item.size() && std::isspace(static_cast<unsigned char>(item[used]))) ++used;
    if (used != item.size()) throw InvalidInput(bad);
    v.push_back(x);
  }
  if (v.size() == 1) return Vec3::Constant(v[0]);
  if (v.size() != 3) throw InvalidInput(bad);
  return Vec3(v[0], v[1], v[2]);
}

std::string fmt(double x, int decimals = 1) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, x);
  return buf;
}

void run_spine(const SpineArgs& a, const io::Invocation& inv) {
  io::RunRecorder rec("phantom spine", inv);
  rec.job_field("out_dir", a.out);
  rec.stage("sample");
  SpinePhantomOptions o;
  o.seed = parse_seed(a.seed);
  o.spacing_mm = parse_spacing(a.spacing);
  o.noise_hu = a.noise;
  o.osteoporotic = a.osteoporotic;
  o.fractured = a.fracture;
  const auto t0 = std::chrono::steady_clock::now();
  const SpinePhantomModel model(o);  // validates the options
  const Grid& g = model.grid();
  progress("phantom spine: sampling " + g.dims_string() + " voxels (seed " + std::to_string(o.seed) +
           ", noise " + fmt(o.noise_hu) + " HU)");
  const SpinePhantom ph = model.sample();
  const auto t1 = std::chrono::steady_clock::now();
  progress("phantom spine: sampled in " + fmt(std::chrono::duration<double>(t1 - t0).count(), 2) +
           " s; writing " + a.out);
  io::write_spine_phantom(ph, a.out, &rec);
  progress("phantom spine: written in " +
           fmt(std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count(), 2) + " s");

  const Vec3 sp = g.spacing();
  std::cout << "phantom spine: grid " << g.dims_string() << " voxels, spacing " << fmt(sp[0], 3) << " x "
            << fmt(sp[1], 3) << " x " << fmt(sp[2], 3) << " mm, seed " << o.seed << ", noise "
            << fmt(o.noise_hu) << " HU\n";
  for (const PhantomVertebra& v : ph.vertebrae) {
    std::string state = v.fractured && v.osteoporotic ? "osteoporotic, fractured"
                        : v.fractured                 ? "fractured"
                        : v.osteoporotic              ? "osteoporotic"
                                                      : "healthy";
    std::cout << "  " << v.name << " (label " << v.label << "): " << state << ", body centroid ("
              << fmt(v.body_centroid_mm[0]) << ", " << fmt(v.body_centroid_mm[1]) << ", "
              << fmt(v.body_centroid_mm[2]) << ") mm, T1 " << fmt(v.t1_mm, 2) << " mm, T2 " << fmt(v.t2_mm, 2)
              << " mm, body cancellous " << fmt(v.body_cancellous_hu, 0) << " HU\n";
  }
  for (const std::string& f : spine_phantom_files())
    std::cout << "wrote " << (std::filesystem::path(a.out) / f).string() << "\n";
  std::cout << "wrote " << (std::filesystem::path(a.out) / "summary.json").string() << "\n";
}

struct WristArgs {
  std::string out;
  std::string seed = "1";
  std::string spacing = "0.4,0.4,0.8";
  int erosions = 4;
  double noise = 0.02;
  std::string noise_model = "rician";
  bool healing = true;
  int oedema = 0;
};

void run_wrist(const WristArgs& a, const io::Invocation& inv) {
  io::RunRecorder rec("phantom wrist", inv);
  rec.job_field("out_dir", a.out);
  rec.stage("sample");
  WristPhantomOptions o;
  o.seed = parse_seed(a.seed);
  o.spacing_mm = parse_spacing(a.spacing);
  o.erosions = a.erosions;
  o.noise_sigma = a.noise;
  o.healing = a.healing;
  o.oedema = a.oedema;
  if (a.noise_model == "rician")
    o.noise_model = WristNoiseModel::Rician;
  else if (a.noise_model == "gaussian")
    o.noise_model = WristNoiseModel::Gaussian;
  else
    throw InvalidInput("--noise-model '" + a.noise_model + "': expected rician or gaussian");
  const auto t0 = std::chrono::steady_clock::now();
  const WristPhantomModel model(o);  // validates the options
  const Grid& g = model.grid();
  progress("phantom wrist: sampling two exams of " + g.dims_string() + " voxels (seed " +
           std::to_string(o.seed) + ", " + a.noise_model + " noise " + fmt(o.noise_sigma, 3) + ")");
  const WristPhantom ph = model.sample();
  const auto t1 = std::chrono::steady_clock::now();
  progress("phantom wrist: sampled in " + fmt(std::chrono::duration<double>(t1 - t0).count(), 2) +
           " s; writing " + a.out);
  io::write_wrist_phantom(ph, a.out, &rec);
  progress("phantom wrist: written in " +
           fmt(std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count(), 2) + " s");

  const Vec3 sp = g.spacing();
  std::cout << "phantom wrist: grid " << g.dims_string() << " voxels, spacing " << fmt(sp[0], 3) << " x "
            << fmt(sp[1], 3) << " x " << fmt(sp[2], 3) << " mm, seed " << o.seed << ", " << a.noise_model
            << " noise " << fmt(o.noise_sigma, 3) << "\n";
  for (const WristPhantomBone& b : ph.bones)
    std::cout << "  " << b.name << " (label " << b.label << "): " << fmt(b.volume_mm3, 0) << " mm3, moved "
              << fmt(b.rotation_deg, 2) << " deg / " << fmt(b.translation_mm, 2) << " mm, "
              << (b.sites.empty() ? std::string("no site") : std::to_string(b.sites.size()) + " site(s)")
              << "\n";
  for (std::size_t k = 0; k < ph.sites.size(); ++k) {
    const WristErosionSite& s = ph.sites[k];
    std::cout << "  site " << k << (s.healing ? " (healing)" : "") << ": "
              << ph.bones[std::size_t(s.bone - 1)].name << ", centre (" << fmt(s.centre_mm[0]) << ", "
              << fmt(s.centre_mm[1]) << ", " << fmt(s.centre_mm[2]) << ") mm, radius " << fmt(s.radius_mm, 2)
              << " mm, depth " << fmt(s.depth_mm, 2) << " mm";
    if (s.healing) std::cout << " (baseline " << fmt(s.baseline_depth_mm, 2) << " mm)";
    std::cout << ", cavity " << fmt(s.cavity_volume_mm3) << " mm3\n";
  }
  for (std::size_t k = 0; k < ph.oedema_sites.size(); ++k) {
    const WristOedemaSite& s = ph.oedema_sites[k];
    std::cout << "  oedema " << k << ": " << ph.bones[std::size_t(s.bone - 1)].name << ", centre ("
              << fmt(s.centre_mm[0]) << ", " << fmt(s.centre_mm[1]) << ", " << fmt(s.centre_mm[2])
              << ") mm, radius " << fmt(s.radius_mm, 2) << " mm, " << fmt(s.depth_mm, 2) << " mm deep, "
              << fmt(s.volume_mm3) << " mm3\n";
  }
  for (const std::string& f : wrist_phantom_files())
    std::cout << "wrote " << (std::filesystem::path(a.out) / f).string() << "\n";
  std::cout << "wrote " << (std::filesystem::path(a.out) / "summary.json").string() << "\n";
}

}  // namespace

void add_phantom_command(CLI::App& app) {
  auto* phantom =
      app.add_subcommand("phantom", "Generate synthetic data with exact ground truth (spine, wrist)");
  phantom->require_subcommand(1);

  auto args = std::make_shared<SpineArgs>();
  auto* spine = phantom->add_subcommand(
      "spine",
      "Lumbar spine L1-L5 (VerSe labels 20-24): CT in HU, vertebra mask, functional regions (1 body, 2 arch, "
      "3 processes), VerSe centroid file and phantom.json with every parameter and the ground truth");
  spine->add_option("--out", args->out, "Output folder (created if needed)")->required();
  spine
      ->add_option("--seed", args->seed,
                   "Noise seed (integer >= 0); the same seed gives byte-identical files")
      ->capture_default_str();
  spine
      ->add_option("--spacing", args->spacing,
                   "Voxel size x,y,z in mm, each in (0, 5] (one value = isotropic)")
      ->capture_default_str();
  spine->add_option("--noise", args->noise, "Standard deviation of the Gaussian noise, HU (>= 0)")
      ->capture_default_str();
  spine->add_option("--osteoporotic", args->osteoporotic, "Osteoporotic vertebrae, e.g. L3,L4")
      ->delimiter(',');
  spine->add_option("--fracture", args->fracture, "Vertebrae with a wedge compression fracture, e.g. L2")
      ->delimiter(',');
  spine->callback([args, spine] { run_spine(*args, invocation(*spine)); });

  auto wargs = std::make_shared<WristArgs>();
  auto* wrist = phantom->add_subcommand(
      "wrist",
      "Wrist (15 bones: 1-8 carpals, 9 radius, 10 ulna, 11-15 metacarpal bases): a baseline and a follow-up "
      "T1-like MRI in [0, 1] with label masks, per-bone rigid motions, erosions at known sites, the eroded- "
      "and healed-voxel "
      "truth and wrist_phantom.json with every parameter and the ground truth (world mm)");
  wrist->add_option("--out", wargs->out, "Output folder (created if needed)")->required();
  wrist
      ->add_option(
          "--seed", wargs->seed,
          "Seed of motions, sites and noise (integer >= 0); the same seed gives byte-identical files")
      ->capture_default_str();
  wrist
      ->add_option("--spacing", wargs->spacing,
                   "Voxel size x,y,z in mm, each in (0, 2] (one value = isotropic)")
      ->capture_default_str();
  wrist->add_option("--erosions", wargs->erosions, "Erosion sites in the follow-up (0-12)")
      ->capture_default_str();
  wrist->add_option("--noise", wargs->noise, "Standard deviation of the noise, intensity units in [0, 0.25]")
      ->capture_default_str();
  wrist->add_option("--noise-model", wargs->noise_model, "rician or gaussian")->capture_default_str();
  wrist
      ->add_flag("--healing,!--no-healing", wargs->healing,
                 "One extra site present in the baseline that shrinks in the follow-up (default on)")
      ->default_str("true");  // the value summary.json records when neither flag is given
  wrist
      ->add_option(
          "--oedema", wargs->oedema,
          "Bone-marrow oedema sites in the follow-up (0-6): marrow balls on bones without erosion whose "
          "grey level darkens, no shape change (truth in wrist_phantom.json)")
      ->capture_default_str();
  wrist->callback([wargs, wrist] { run_wrist(*wargs, invocation(*wrist)); });
}

}  // namespace osteomap::cli
