// osteomap followup: baseline and follow-up exams of the same bones → registration, geometry and texture
// change, integrated erosion maps, erosion sites.
#include <cmath>
#include <filesystem>
#include <iostream>
#include <sstream>

#include "commands.h"
#include "common.h"
#include "osteomap/core/errors.h"
#include "osteomap/io/followup_dataset.h"
#include "osteomap/io/jobs.h"
#include "osteomap/io/tables.h"

namespace osteomap::cli {

namespace fs = std::filesystem;

namespace {

//! followup --manifest: every pair, then the data-set tables (io/followup_dataset.h).
void run_manifest(const io::FollowupJob& j, const std::vector<io::FollowupPairFiles>& pairs, bool report) {
  io::FollowupManifestJob mj;
  mj.pairs = pairs;
  mj.out_dir = j.out_dir;
  mj.job = j;
  const io::FollowupManifestResult r = io::run_followup_manifest_job(mj);
  const auto& ds = r.dataset;
  std::cout << "followup: " << pairs.size() << " pair(s), " << ds.failed << " failed; wrote "
            << (fs::path(j.out_dir) / "followup_pairs.csv").string()
            << ", followup_bones.csv, followup_sites.csv, followup_oedema_sites.csv\n";
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    if (!r.errors[i].empty()) {
      std::cout << "  " << pairs[i].subject << ": failed: " << r.errors[i] << "\n";
      continue;
    }
    std::size_t sites = 0;
    for (const auto& b : r.pairs[i].result.bones) sites += b.sites.size();
    std::cout << "  " << pairs[i].subject << ": ok, " << r.pairs[i].result.bones.size() << " bone(s), "
              << sites << " erosion site(s)\n";
    warn_truncated(r.pairs[i].truncated, j.convention);
  }
  // --report: the data set's page (every pair a section, the failed ones named), when a pair is there to
  // show.
  if (report && ds.failed < int(pairs.size())) write_report_for(j.out_dir);
  if (ds.failed > 0) {
    std::cerr << "osteomap: " << ds.failed << " of " << pairs.size()
              << " pairs failed (see followup_pairs.csv)\n";
    throw PartialFailure();
  }
}

}  // namespace

void add_followup_command(CLI::App& app) {
  auto job = std::make_shared<io::FollowupJob>();
  auto eps = std::make_shared<std::string>("1,0.5,0.2");
  auto fmt = std::make_shared<std::string>("ply,vtk");
  auto geom = std::make_shared<std::string>("cap");
  auto quantity = std::make_shared<std::string>("loss");
  auto texture = std::make_shared<std::string>("external");
  auto distance = std::make_shared<std::string>(to_string(DistanceMethod::PointToSurface));
  auto hausdorff = std::make_shared<std::string>(to_string(HausdorffMethod::VertexToSurface));
  auto conv = std::make_shared<std::string>("none");
  auto registration = std::make_shared<std::string>("intensity");
  auto tex_change = std::make_shared<std::string>(to_string(TextureChange::Profile));
  auto site_score = std::make_shared<std::string>(to_string(SiteScore::Evidence));
  auto* cmd =
      app.add_subcommand("followup", "Baseline vs follow-up exam: registration, bone change, erosion sites");
  cmd->footer(
      "Per bone (same label in both masks): rigid registration of the baseline surface onto the follow-up "
      "one\n"
      "(district alignment, then robust point-to-plane ICP), refined from the two images' grey levels on "
      "the\n"
      "bone's voxels (sub-voxel; --registration surface skips it), symmetric Hausdorff distance, signed "
      "distance of each\n"
      "follow-up vertex to the registered baseline (negative = bone lost), normalised to [0,1]; both images\n"
      "mapped onto the follow-up surface with the external criterion and their difference baseline - "
      "follow-up\n"
      "in [-1,1]; product and texture + eps*geometry per vertex (the paper's scores); the change of the\n"
      "baseline bone's own grey levels along each normal (--texture-change profile, whatever the contrast);\n"
      "the evidence = loss z + gated texture z in noise units of the bone; erosion sites (--site-score "
      "evidence:\n"
      "patches whose peak evidence passes --site-peak-factor x the bone's noise quantile; product|epsilon:\n"
      "patches whose score passes --site-threshold). Images must hold intensities in [0,1] (--normalize\n"
      "percentile for raw MRI). Writes DIR/bones.csv, DIR/sites.csv, DIR/summary.json,\n"
      "DIR/meshes/<bone>.ply|vtk (follow-up surface with v:dist_followup_mm, v:geom_norm, "
      "v:intensity_baseline,\n"
      "v:intensity_followup, v:tex_diff, v:tex_change, v:geom_z, v:tex_change_z, v:followup_evidence,\n"
      "v:followup_site, v:followup_product, v:followup_eps_<eps>). World mm throughout.\n"
      "Example:\n"
      "With --manifest pairs.csv (subject,baseline_image,baseline_labels,followup_image,followup_labels, "
      "paths\n"
      "relative to the CSV): every pair in parallel into DIR/<subject>/ (as --out DIR/<subject>), a pair "
      "that\n"
      "fails recorded in DIR/<subject>/failed.json, then DIR/followup_pairs.csv, followup_bones.csv,\n"
      "followup_sites.csv, followup_oedema_sites.csv (osteomap followup-dataset); exit 3 when a pair "
      "failed.\n"
      "Example:\n"
      "  osteomap followup --baseline-image t1.nii.gz --baseline-labels t1_mask.nii.gz \\\n"
      "                    --followup-image t2.nii.gz --followup-labels t2_mask.nii.gz --out change\n"
      "  osteomap followup --manifest pairs.csv --convention wrist --out study\n");
  auto* bi = cmd->add_option("--baseline-image", job->baseline_image,
                             "Baseline image (NIfTI or DICOM folder, intensities in [0,1])")
                 ->check(CLI::ExistingPath);
  auto* bl = cmd->add_option("--baseline-labels", job->baseline_labels,
                             "Baseline bone mask (NIfTI or TotalSegmentator folder)")
                 ->check(CLI::ExistingPath);
  auto* fi =
      cmd->add_option("--followup-image", job->followup_image, "Follow-up image (NIfTI or DICOM folder)")
          ->check(CLI::ExistingPath);
  auto* fl = cmd->add_option("--followup-labels", job->followup_labels,
                             "Follow-up bone mask (NIfTI or TotalSegmentator folder)")
                 ->check(CLI::ExistingPath);
  cmd->add_option("--only", job->options.only, "Labels to analyse (comma separated); default: all in both")
      ->delimiter(',');
  cmd->add_option("--convention", *conv, "Label names: wrist (the phantom's), verse, totalseg or none")
      ->check(CLI::IsMember(enum_choices<LabelConvention>()))
      ->default_val(*conv);
  cmd->add_option("--epsilon", *eps, "The eps of texture + eps*geometry (comma separated)")
      ->default_val(*eps);
  cmd->add_option("--geometry", *geom,
                  "Normalisation of the distances: cap (fixed mm) or minmax (per bone, the paper)")
      ->check(CLI::IsMember(enum_choices<NormaliseMethod>()))
      ->default_val(*geom);
  cmd->add_option("--geometry-quantity", *quantity, "What scores: loss (bone lost), absolute, gain or signed")
      ->check(CLI::IsMember(enum_choices<NormaliseQuantity>()))
      ->default_val(*quantity);
  cmd->add_option("--cap", job->options.geometry.cap_mm, "Distance that scores 1 with --geometry cap, mm")
      ->default_val(job->options.geometry.cap_mm);
  cmd->add_option("--distance", *distance,
                  "Per-vertex distance: point_to_surface, or vertex_to_vertex (nearest vertex, the paper)")
      ->check(CLI::IsMember(enum_choices<DistanceMethod>()))
      ->default_val(*distance);
  cmd->add_option("--hausdorff", *hausdorff,
                  "Hausdorff distance: vertex_to_surface, vertex_to_vertex (the paper) or bounded_error")
      ->check(CLI::IsMember(enum_choices<HausdorffMethod>()))
      ->default_val(*hausdorff);
  cmd->add_option("--texture", *texture,
                  "Texture sampling: external (nearest outside voxel) or normal (profile)")
      ->check(CLI::IsMember(enum_choices<FollowupTexture>()))
      ->default_val(*texture);
  cmd->add_option(
         "--registration", *registration,
         "Per-bone registration: intensity (surface ICP refined from the images) or surface (ICP only)")
      ->default_val(*registration)
      ->check(CLI::IsMember({"intensity", "surface"}));
  cmd->add_flag("--fit-intensity", job->options.intensity.fit_intensity_map,
                "With --registration intensity: fit each bone's follow-up gain and offset with its motion");
  cmd->add_flag("--harmonise", job->options.harmonise,
                "Match the follow-up intensities to the baseline's (p5/p95)");
  cmd->add_option("--normalize", job->normalize,
                  "Intensity normalisation of both images first: none, minmax, percentile")
      ->check(CLI::IsMember({"none", "minmax", "percentile"}))
      ->default_val(job->normalize);
  cmd->add_option(
         "--texture-change", *tex_change,
         "What v:tex_change holds: profile (baseline bone's voxels along the normal), absolute or signed")
      ->check(CLI::IsMember(enum_choices<TextureChange>()))
      ->default_val(*tex_change);
  cmd->add_flag(
      "--evidence-external-texture,!--no-evidence-external-texture", job->options.evidence_external_texture,
      "Evidence: its texture term is the mean of the profile change's and |tex_diff|'s z (default on)");
  cmd->add_option("--site-score", *site_score,
                  "Score that finds sites: evidence (default), product or epsilon (the paper)")
      ->check(CLI::IsMember(enum_choices<SiteScore>()))
      ->default_val(*site_score);
  cmd->add_option("--site-peak-factor", job->options.site_peak_factor,
                  "Evidence: a site's peak reaches this x the bone's noise quantile of the evidence")
      ->default_val(job->options.site_peak_factor);
  cmd->add_option("--site-min-depth-voxels", job->options.site_min_depth_voxels,
                  "Evidence: a site's loss reaches this x the voxel's extent along the normal somewhere")
      ->default_val(job->options.site_min_depth_voxels);
  cmd->add_option("--site-noise-quantile", job->options.site_noise_quantile,
                  "Evidence: the quantile of the evidence over the bone's background")
      ->default_val(job->options.site_noise_quantile);
  cmd->add_option("--site-evidence", job->options.site_evidence,
                  "Evidence: a site vertex's evidence, noise units")
      ->default_val(job->options.site_evidence);
  cmd->add_option("--site-epsilon", job->options.site_epsilon, "Epsilon: the eps whose score finds sites")
      ->default_val(job->options.site_epsilon);
  cmd->add_option("--site-threshold", job->options.site_threshold,
                  "Product/epsilon site scores: the score a site vertex reaches")
      ->default_val(job->options.site_threshold);
  cmd->add_option("--min-site-area", job->options.min_site_area_mm2, "Smallest site area, mm2")
      ->default_val(job->options.min_site_area_mm2);
  cmd->add_flag("--marrow,!--no-marrow", job->options.marrow_change,
                "Marrow change and oedema (texture-only) sites, oedema_sites.csv (default on)");
  cmd->add_option("--marrow-depth", job->options.marrow.depth_mm,
                  "Marrow: baseline voxels at least this far below the bone's surface are compared, mm")
      ->default_val(job->options.marrow.depth_mm);
  cmd->add_option(
         "--marrow-district-factor", job->options.marrow_district_factor,
         "Oedema: a bone's marrow noise is capped at this x the median of the exam's bones (0 = off)")
      ->default_val(job->options.marrow_district_factor);
  cmd->add_option("--marrow-peak-factor", job->options.marrow.peak_factor,
                  "Marrow: a region's peak reaches this times the 99th percentile of the bone's |z|")
      ->default_val(job->options.marrow.peak_factor);
  cmd->add_option("--marrow-min-volume", job->options.marrow.min_volume_mm3, "Marrow: smallest region, mm3")
      ->default_val(job->options.marrow.min_volume_mm3);
  cmd->add_option("--format", *fmt, "Mesh formats to write: ply, vtk, off, obj")->default_val(*fmt);
  auto manifest = std::make_shared<std::string>();
  auto list_cases = std::make_shared<bool>(false);
  cmd->add_option(
         "--manifest", *manifest,
         "A CSV of exam pairs: subject,baseline_image,baseline_labels,followup_image,followup_labels")
      ->check(CLI::ExistingFile)
      ->excludes(bi)
      ->excludes(bl)
      ->excludes(fi)
      ->excludes(fl);
  cmd->add_flag("--list-cases", *list_cases,
                "With --manifest: print the pairs as CSV (the paths as osteomap reads them) and exit");
  cmd->add_option("--out", job->out_dir, "Output folder (required unless --list-cases)");
  auto report = std::make_shared<bool>(false);
  cmd->add_flag("--report", *report, "Also write DIR/report.html, the interactive report (osteomap report)");
  cmd->callback([report, job, eps, fmt, geom, quantity, texture, distance, hausdorff, conv, registration,
                 tex_change, site_score, manifest, list_cases, cmd] {
    std::vector<io::FollowupPairFiles> pairs;
    if (!manifest->empty()) {
      pairs = io::read_followup_manifest(*manifest);
      if (*list_cases) {
        io::CsvTable t({"subject", "baseline_image", "baseline_labels", "followup_image", "followup_labels"});
        for (const auto& p : pairs)
          t.row()
              .add(p.subject)
              .add(p.baseline_image)
              .add(p.baseline_labels)
              .add(p.followup_image)
              .add(p.followup_labels);
        std::cout << t.str();
        return;
      }
    } else {
      if (*list_cases) throw InvalidInput("--list-cases needs --manifest");
      for (const char* o : {"--baseline-image", "--baseline-labels", "--followup-image", "--followup-labels"})
        if (cmd->count(o) == 0) throw CLI::RequiredError(o);
    }
    if (job->out_dir.empty()) throw CLI::RequiredError("--out");
    const std::map<std::string, std::string> flags{{"formats", "--format"},
                                                   {"epsilons", "--epsilon"},
                                                   {"site_peak_factor", "--site-peak-factor"},
                                                   {"site_min_depth_voxels", "--site-min-depth-voxels"},
                                                   {"site_noise_quantile", "--site-noise-quantile"},
                                                   {"site_evidence", "--site-evidence"},
                                                   {"site_threshold", "--site-threshold"},
                                                   {"min_site_area_mm2", "--min-site-area"},
                                                   {"geometry.cap_mm", "--cap"},
                                                   {"marrow.depth_mm", "--marrow-depth"},
                                                   {"marrow.peak_factor", "--marrow-peak-factor"},
                                                   {"marrow_district_factor", "--marrow-district-factor"},
                                                   {"marrow.min_volume_mm3", "--marrow-min-volume"},
                                                   {"search_radius_mm", "--radius"}};
    with_flags(flags, [&] {
      io::FollowupJob j = *job;
      j.convention = parse_label_convention(*conv);
      j.formats = io::parse_mesh_formats(*fmt);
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
        if (used == 0 || used != item.size())
          throw InvalidOption("'" + *eps + "': expected non-negative numbers, e.g. 1,0.5,0.2", "epsilons");
        j.options.epsilons.push_back(e);
      }
      j.options.geometry.method = parse_enum<NormaliseMethod>(*geom, "--geometry");
      j.options.geometry.quantity = parse_enum<NormaliseQuantity>(*quantity, "--geometry-quantity");
      j.options.distance.method = parse_enum<DistanceMethod>(*distance, "--distance");
      j.options.hausdorff.method = parse_enum<HausdorffMethod>(*hausdorff, "--hausdorff");
      j.options.intensity_refinement = *registration == "intensity";
      j.options.texture = parse_enum<FollowupTexture>(*texture, "--texture");
      j.options.texture_change = parse_enum<TextureChange>(*tex_change, "--texture-change");
      j.options.site_score = parse_enum<SiteScore>(*site_score, "--site-score");
      j.progress = progress_printer();
      j.invocation = invocation(*cmd);
      if (!pairs.empty()) return run_manifest(j, pairs, *report);
      const io::FollowupJobResult r = io::run_followup_job(j);
      print_followup_table(std::cout, r.result, j.convention);
      warn_truncated(r.truncated, j.convention);
      std::cout << "wrote " << (fs::path(j.out_dir) / "bones.csv").string()
                << ", sites.csv, oedema_sites.csv, summary.json, meshes/\n";
      if (*report) write_report_for(j.out_dir);
    });
  });
}

}  // namespace osteomap::cli

namespace osteomap::cli {

void add_followup_dataset_command(CLI::App& app) {
  auto dirs = std::make_shared<std::vector<std::string>>();
  auto out = std::make_shared<std::string>();
  auto* cmd = app.add_subcommand("followup-dataset",
                                 "Join the tables of single-pair osteomap followup runs into a data set's");
  cmd->footer(
      "DIR... are output folders of `osteomap followup` (one exam pair each; the pair's subject is the\n"
      "folder's name, or its failed.json's), in the data set's order. Writes OUT/followup_pairs.csv "
      "(subject,\n"
      "status ok or \"failed: <error>\", folder relative to OUT), followup_bones.csv, followup_sites.csv "
      "and\n"
      "followup_oedema_sites.csv (every ok pair's rows with a leading subject column): the files `osteomap\n"
      "followup --manifest` writes, and the workflow's followup_dataset step.\n"
      "Exit codes: 0 done, 2 bad input, 3 some pairs failed (the others are written).\n"
      "Example:\n  osteomap followup-dataset study/p01 study/p02 --out study\n");
  cmd->add_option("DIR", *dirs, "Output folders of single-pair osteomap followup runs")->required();
  cmd->add_option("--out", *out, "Output folder of the data-set tables")->required();
  cmd->callback([dirs, out] {
    const io::FollowupDatasetResult r = io::write_followup_dataset(*dirs, *out);
    std::cout << "followup-dataset: " << r.subjects.size() << " pair(s), " << r.failed << " failed; wrote "
              << (fs::path(*out) / "followup_pairs.csv").string()
              << ", followup_bones.csv, followup_sites.csv, followup_oedema_sites.csv\n";
    for (std::size_t i = 0; i < r.subjects.size(); ++i)
      if (r.status[i] != "ok") std::cout << "  " << r.subjects[i] << ": " << r.status[i] << "\n";
    if (r.failed > 0) {
      std::cerr << "osteomap: " << r.failed << " of " << r.subjects.size()
                << " pairs failed (see followup_pairs.csv)\n";
      throw PartialFailure();
    }
  });
}

}  // namespace osteomap::cli
