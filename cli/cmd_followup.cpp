// osteomap followup: baseline and follow-up exams of the same bones → registration, geometry and texture
// change, integrated erosion maps, erosion sites.
#include <cmath>
#include <filesystem>
#include <iostream>
#include <sstream>
#include <nlohmann/json.hpp>

#include "commands.h"
#include "common.h"
#include "followup_job.h"
#include "osteomap/core/errors.h"
#include "osteomap/io/tables.h"

namespace osteomap::cli {

namespace fs = std::filesystem;

void add_followup_command(CLI::App& app) {
  auto job = std::make_shared<FollowupJob>();
  auto eps = std::make_shared<std::string>("1,0.5,0.2");
  auto fmt = std::make_shared<std::string>("ply,vtk");
  auto geom = std::make_shared<std::string>("cap");
  auto quantity = std::make_shared<std::string>("loss");
  auto texture = std::make_shared<std::string>("external");
  auto distance = std::make_shared<std::string>("surface");
  auto hausdorff = std::make_shared<std::string>("surface");
  auto conv = std::make_shared<std::string>("none");
  auto registration = std::make_shared<std::string>("intensity");
  auto* cmd = app.add_subcommand("followup", "Baseline vs follow-up exam: registration, bone change, erosion sites");
  cmd->footer(
      "Per bone (same label in both masks): rigid registration of the baseline surface onto the follow-up one\n"
      "(district alignment, then robust point-to-plane ICP), refined from the two images' grey levels on the\n"
      "bone's voxels (sub-voxel; --registration surface skips it), symmetric Hausdorff distance, signed distance of each\n"
      "follow-up vertex to the registered baseline (negative = bone lost), normalised to [0,1]; both images\n"
      "mapped onto the follow-up surface with the external criterion and their difference baseline - follow-up\n"
      "in [-1,1]; product and texture + eps*geometry per vertex; erosion sites = connected patches whose score\n"
      "passes --site-threshold. Images must hold intensities in [0,1] (--normalize percentile for raw MRI).\n"
      "Writes DIR/bones.csv, DIR/sites.csv, DIR/summary.json, DIR/meshes/<bone>.ply|vtk (follow-up surface with\n"
      "v:dist_followup_mm, v:geom_norm, v:intensity_baseline, v:intensity_followup, v:tex_diff,\n"
      "v:followup_product, v:followup_eps_<eps>). World mm throughout.\n"
      "Example:\n"
      "  osteomap followup --baseline-image t1.nii.gz --baseline-labels t1_mask.nii.gz \\\n"
      "                    --followup-image t2.nii.gz --followup-labels t2_mask.nii.gz --out change\n");
  cmd->add_option("--baseline-image", job->baseline_image, "Baseline image (NIfTI, intensities in [0,1])")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--baseline-labels", job->baseline_labels, "Baseline bone mask")->required()->check(CLI::ExistingFile);
  cmd->add_option("--followup-image", job->followup_image, "Follow-up image")->required()->check(CLI::ExistingFile);
  cmd->add_option("--followup-labels", job->followup_labels, "Follow-up bone mask")->required()->check(CLI::ExistingFile);
  cmd->add_option("--only", job->options.only, "Labels to analyse (comma separated); default: all in both")->delimiter(',');
  cmd->add_option("--convention", *conv, "Label names: wrist (the phantom's), verse, totalseg or none")
      ->check(CLI::IsMember({"wrist", "verse", "totalseg", "none"}))
      ->default_val(*conv);
  cmd->add_option("--epsilon", *eps, "The eps of texture + eps*geometry (comma separated)")->default_val(*eps);
  cmd->add_option("--geometry", *geom, "Normalisation of the distances: cap (fixed mm) or minmax (per bone, the paper)")
      ->check(CLI::IsMember({"cap", "minmax"}))
      ->default_val(*geom);
  cmd->add_option("--geometry-quantity", *quantity, "What scores: loss (bone lost), absolute, gain or signed")
      ->check(CLI::IsMember({"loss", "absolute", "gain", "signed"}))
      ->default_val(*quantity);
  cmd->add_option("--cap", job->options.geometry.cap_mm, "Distance that scores 1 with --geometry cap, mm")
      ->default_val(job->options.geometry.cap_mm)
      ->check(CLI::Range(1e-3, 1e3));
  cmd->add_option("--distance", *distance, "Per-vertex distance: surface (point to surface) or vertex (the paper)")
      ->check(CLI::IsMember({"surface", "vertex"}))
      ->default_val(*distance);
  cmd->add_option("--hausdorff", *hausdorff, "Hausdorff distance: surface, vertex or bounded")
      ->check(CLI::IsMember({"surface", "vertex", "bounded"}))
      ->default_val(*hausdorff);
  cmd->add_option("--texture", *texture, "Texture sampling: external (nearest outside voxel) or normal (profile)")
      ->check(CLI::IsMember({"external", "normal"}))
      ->default_val(*texture);
  cmd->add_option("--registration", *registration,
                  "Per-bone registration: intensity (surface ICP refined from the images) or surface (ICP only)")
      ->default_val(*registration)
      ->check(CLI::IsMember({"intensity", "surface"}));
  cmd->add_flag("--fit-intensity", job->options.intensity.fit_intensity_map,
                "With --registration intensity: fit each bone's follow-up gain and offset with its motion");
  cmd->add_flag("--harmonise", job->options.harmonise, "Match the follow-up intensities to the baseline's (p5/p95)");
  cmd->add_option("--normalize", job->normalize, "Intensity normalisation of both images first: none, minmax, percentile")
      ->check(CLI::IsMember({"none", "minmax", "percentile"}))
      ->default_val(job->normalize);
  cmd->add_option("--site-threshold", job->options.site_threshold, "Score (geometry x texture) a site vertex reaches")
      ->default_val(job->options.site_threshold)
      ->check(CLI::Range(-1.9, 2.9));
  cmd->add_option("--min-site-area", job->options.min_site_area_mm2, "Smallest site area, mm2")
      ->default_val(job->options.min_site_area_mm2)
      ->check(CLI::Range(0.0, 1e6));
  cmd->add_option("--format", *fmt, "Mesh formats to write: ply, vtk, off, obj")->default_val(*fmt);
  cmd->add_option("--out", job->out_dir, "Output folder")->required();
  cmd->callback([job, eps, fmt, geom, quantity, texture, distance, hausdorff, conv, registration] {
    FollowupJob j = *job;
    j.convention = parse_label_convention(*conv);
    j.formats = parse_formats(*fmt);
    j.options.epsilons.clear();
    std::stringstream ss(*eps);
    std::string item;
    while (std::getline(ss, item, ',')) {
      std::size_t used = 0;
      double e = 0;
      try {
        e = std::stod(item, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used == 0 || used != item.size() || !(e >= 0) || !std::isfinite(e))
        throw InvalidInput("--epsilon '" + *eps + "': expected non-negative numbers, e.g. 1,0.5,0.2");
      j.options.epsilons.push_back(e);
    }
    j.options.geometry.method = *geom == "minmax" ? NormaliseMethod::MinMax : NormaliseMethod::FixedCap;
    j.options.geometry.quantity = *quantity == "absolute" ? NormaliseQuantity::Absolute
                                  : *quantity == "gain"   ? NormaliseQuantity::Gain
                                  : *quantity == "signed" ? NormaliseQuantity::Signed
                                                          : NormaliseQuantity::Loss;
    j.options.distance.method = *distance == "vertex" ? DistanceMethod::VertexToVertex : DistanceMethod::PointToSurface;
    j.options.hausdorff.method = *hausdorff == "vertex"    ? HausdorffMethod::VertexToVertex
                                 : *hausdorff == "bounded" ? HausdorffMethod::BoundedError
                                                           : HausdorffMethod::VertexToSurface;
    j.options.intensity_refinement = *registration == "intensity";
    j.options.texture = *texture == "normal" ? FollowupTexture::NormalProfile : FollowupTexture::External;
    const FollowupJobResult r = run_followup_job(j);
    print_followup_table(std::cout, r, j.convention);
    std::cout << "wrote " << (fs::path(j.out_dir) / "bones.csv").string() << ", sites.csv, summary.json, meshes/\n";
  });
}

}  // namespace osteomap::cli
