// osteomap demo: generates the built-in spine phantom and runs every pipeline that exists on it.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <optional>

#include "commands.h"
#include "common.h"
#include "osteomap/algorithms/mesh_checks.h"
#include "osteomap/algorithms/phantom.h"
#include "osteomap/algorithms/wrist_phantom.h"
#include "osteomap/core/labels.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"
#include "osteomap/core/statistics.h"
#include "osteomap/io/jobs.h"
#include "osteomap/io/phantom_io.h"
#include "osteomap/io/provenance.h"
#include "osteomap/io/robustness_job.h"
#include "osteomap/io/tables.h"

namespace osteomap::cli {

namespace fs = std::filesystem;

void add_demo_command(CLI::App& app) {
  struct DemoArgs {
    std::string out = "osteomap_demo";
    std::uint64_t seed = 1;
    bool report = false;
  };
  auto args = std::make_shared<DemoArgs>();
  auto* cmd =
      app.add_subcommand("demo", "Generate the spine and wrist phantoms and run every pipeline on them");
  cmd->footer(
      "The phantom is a CT-like lumbar spine L1-L5 (VerSe ids 20-24, 0.5x0.5x1 mm voxels) with an\n"
      "osteoporotic L4 and a wedge-fractured L2. Outputs: DIR/phantom (volumes, ground truth), DIR/meshes,\n"
      "DIR/texture (texture maps), DIR/spine (functional regions, region grey levels, outliers, plots),\n"
      "DIR/robustness (L1, L2 under mask noise: surface offsets of -0.5/+0.5 voxel, boundary flips;\n"
      "foreign meshes: raw marching cubes, 1 % flipped faces);\n"
      "then the wrist phantom's baseline and follow-up exams: DIR/wrist_phantom, DIR/followup.\n"
      "Example:\n  osteomap demo --out demo_out\n");
  cmd->add_option("--out", args->out, "Output folder")->default_val(args->out);
  cmd->add_option("--seed", args->seed, "Phantom noise seed")->default_val(args->seed);
  cmd->add_flag("--report", args->report,
                "Also write DIR/report.html, the interactive report of every sub-run");
  cmd->callback([args, cmd] {
    const fs::path out(args->out);
    SpinePhantomOptions po;
    po.seed = args->seed;
    po.osteoporotic = {"L4"};
    po.fractured = {"L2"};
    progress("generating the spine phantom (seed " + std::to_string(po.seed) + ")");
    std::optional<io::RunRecorder> phantom_rec(std::in_place, "phantom spine", invocation(*cmd));
    phantom_rec->stage("sample");
    const SpinePhantom phantom = make_spine_phantom(po);
    const std::string pdir = (out / "phantom").string();
    io::write_spine_phantom(phantom, pdir, &*phantom_rec);

    // The same jobs as `osteomap mesh`, `osteomap map`, `osteomap spine` and `osteomap followup`.
    io::MeshJob job;
    job.labels_path = (out / "phantom" / "phantom_seg-vert_msk.nii.gz").string();
    job.image_path = (out / "phantom" / "phantom_ct.nii.gz").string();
    job.report.convention = LabelConvention::Verse;
    job.out_dir = (out / "meshes").string();
    job.progress = progress_printer();
    job.invocation = invocation(*cmd);
    const auto meshes = io::run_mesh_job(job).surfaces;

    std::cout << "osteomap demo: spine phantom " << phantom.labels.grid.dims_string() << " voxels of "
              << io::format_number(phantom.labels.grid.spacing()[0], 2) << "x"
              << io::format_number(phantom.labels.grid.spacing()[1], 2) << "x"
              << io::format_number(phantom.labels.grid.spacing()[2], 2) << " mm, seed " << po.seed << "\n\n";
    std::cout << "surfaces (osteomap mesh):\n";
    std::cout << "  vertebra  state         faces   area mm2   volume mm3   voxel mm3   diff %  genus  mesh "
                 "check\n";
    for (const auto& s : meshes.surfaces) {
      std::string state = "healthy";
      for (const auto& v : phantom.vertebrae)
        if (v.label == s.label)
          state = v.fractured ? "fractured" : v.osteoporotic ? "osteoporotic" : "healthy";
      const auto& st = s.stats;
      char line[256];
      std::snprintf(line, sizeof line, "  %-8s  %-12s %7lld %10.1f %12.1f %11.1f %8.3f %6d  %s\n",
                    label_stem(s.label, LabelConvention::Verse).c_str(), state.c_str(),
                    static_cast<long long>(st.faces), st.area_mm2, st.volume_mm3, st.voxel_volume_mm3,
                    100.0 * (st.volume_mm3 - st.voxel_volume_mm3) / st.voxel_volume_mm3, st.genus,
                    check_mesh(*s.mesh).describe().c_str());
      std::cout << line;
    }
    // Texture mapping of the phantom CT onto the surfaces (euclidean, internal, external): `osteomap map`.
    progress("mapping the CT onto the surfaces");
    io::MapJob tex;
    tex.image_path = job.image_path;
    tex.labels_path = job.labels_path;
    tex.report = job.report;
    tex.options.convention = LabelConvention::Verse;
    tex.out_dir = (out / "texture").string();
    tex.progress = progress_printer();
    tex.invocation = job.invocation;
    const io::MapJobResult mapped = io::run_map_job(tex);
    std::cout << "\ntexture mapping (osteomap map), mean HU over the vertices:\n";
    std::cout << "  vertebra   euclidean   internal   external   inside test\n";
    for (const auto& b : mapped.result.surfaces) {
      const auto& st = b.texture.stats;
      char line[256];
      std::snprintf(line, sizeof line, "  %-8s %11.1f %10.1f %10.1f   %s\n",
                    label_stem(b.label, LabelConvention::Verse).c_str(), st[0].mean, st[1].mean, st[2].mean,
                    to_string(b.texture.inside_method));
      std::cout << line;
    }
    // Single-exam spine characterisation (osteomap spine), centroids estimated from the mask.
    progress("spine: functional regions, region grey levels, outliers");
    io::SpineJob sj;
    sj.cases = {{"phantom", job.image_path, job.labels_path, "", "", ""}};
    sj.out_dir = (out / "spine").string();
    sj.progress = progress_printer();
    sj.invocation = job.invocation;
    const io::SpineJobResult sr = io::run_spine_job(sj);
    std::cout << "\nspine characterisation (osteomap spine), centroids estimated from the mask:\n"
                 "  vertebra  state         centroid   T1 mm   T2 mm   T3 mm   internal mean HU       "
                 "trabecular  region  outlier\n"
                 "                          error mm                           body    arch    proc.  mean "
                 "HU   agree %\n";
    const auto& sc = sr.result.cases.at(0);
    for (std::size_t j = 0; j < sc.analysis.vertebrae.size(); ++j) {
      const auto& v = sc.analysis.vertebrae[j];
      const PhantomVertebra* truth = nullptr;
      for (const auto& pv : phantom.vertebrae)
        if (pv.label == v.label) truth = &pv;
      const std::string state = truth->fractured      ? "fractured"
                                : truth->osteoporotic ? "osteoporotic"
                                                      : "healthy";
      // Agreement with the phantom's functional regions at each vertex's nearest inside voxel, by area.
      double agree = 0, total = 0;
      if (v.mesh && v.status == VertebraStatus::Ok) {
        const auto reg = v.mesh->property_map<VertexIndex, int>(prop::region).first;
        const auto vox = v.mesh->property_map<VertexIndex, int>(prop::voxel_internal).first;
        const auto area = vertex_areas(*v.mesh);
        for (VertexIndex x : v.mesh->vertices()) {
          if (vox[x] < 0) continue;
          total += area[std::size_t(x)];
          if (int(phantom.regions.data[std::size_t(vox[x])]) == reg[x] + 1) agree += area[std::size_t(x)];
        }
      }
      const auto& t = v.density.density.t_mm;
      const auto& rs = v.region_stats;
      auto internal_mean = [](const RegionStats& r) {
        return r.criteria.size() > 1 ? r.criteria[1].mean : NAN;
      };
      char line[512];
      std::snprintf(line, sizeof line,
                    "  %-8s  %-12s %8.2f %7.2f %7.2f %7.2f %7.1f %7.1f %7.1f %8.1f %9.1f   %s\n",
                    v.name.c_str(), state.c_str(), (v.centroid_mm - truth->body_centroid_mm).norm(), t[0],
                    t[1], t[2], internal_mean(rs[0]), internal_mean(rs[1]), internal_mean(rs[2]),
                    v.trabecular.mean, total > 0 ? 100.0 * agree / total : 0.0,
                    sc.within[j].outlier ? ("yes: " + sc.within[j].reason).c_str() : "no");
      std::cout << line;
    }
    // A small robustness benchmark on the phantom's mask (osteomap robustness).
    progress("robustness: mapping on noisy masks and foreign meshes of L1 and L2 (5 runs)");
    io::RobustnessJob rj;
    rj.image_path = job.image_path;
    rj.labels_path = job.labels_path;
    rj.dataset = "phantom";
    rj.out_dir = (out / "robustness").string();
    rj.formats = {};
    rj.options.convention = LabelConvention::Verse;
    rj.options.sweeps = {{MaskNoiseModel::SurfaceOffset, {-0.5, 0.5}},
                         {MaskNoiseModel::BoundaryFlips, {0.1}}};
    // Foreign meshes through map --mesh's reading: raw marching cubes (euclidean ties), 1 % flipped faces
    // (refused by the exact inside test's strict reading).
    rj.options.mesh_defects = {{MeshDefect::RawMarchingCubes, {1.0}}, {MeshDefect::FlippedFaces, {0.01}}};
    rj.options.labels = {20, 21};  // L1, L2: a few seconds (the whole benchmark: osteomap robustness)
    rj.options.keep_meshes = KeepMeshes::None;
    rj.progress = progress_printer();
    rj.invocation = job.invocation;
    const io::RobustnessJobResult rr = io::run_robustness_job(rj);
    std::cout
        << "\nrobustness of the mapping to mask noise and foreign meshes (osteomap robustness), medians over "
           "L1 and L2:\n"
           "  noise / mesh defect        Dice    |dHU| p95 (HU)                 bias of the bone mean (HU)\n"
           "                                     euclidean internal external   euclidean internal external\n";
    for (const auto& run : rr.result.runs) {
      auto median_of = [&](const std::string& criterion, const std::string& metric) {
        std::vector<double> v;
        for (const auto& row : rr.result.rows)
          if (row.model == run.model && row.level == run.level && row.criterion == criterion &&
              row.metric == metric)
            v.push_back(row.value);
        v.erase(std::remove_if(v.begin(), v.end(), [](double x) { return std::isnan(x); }), v.end());
        return osteomap::median(std::move(v));  // of the values present; NaN when none
      };
      char line[256];
      const double refused = median_of("", "refused");
      if (refused > 0) {
        std::snprintf(line, sizeof line,
                      "  %-19s %5.2f  refused by the exact inside test's strict reading (notes in "
                      "robustness/summary.json)\n",
                      run.model.c_str(), run.level);
        std::cout << line;
        continue;
      }
      const double dice = median_of("", "dice");
      std::snprintf(line, sizeof line, "  %-19s %5.2f %6s %9.0f %8.0f %8.0f   %9.0f %8.0f %8.0f\n",
                    run.model.c_str(), run.level,
                    std::isfinite(dice) ? io::format_number(dice, 3).c_str() : "-",
                    median_of("euclidean", "dhu_p95"), median_of("internal", "dhu_p95"),
                    median_of("external", "dhu_p95"), median_of("euclidean", "bias_mean"),
                    median_of("internal", "bias_mean"), median_of("external", "bias_mean"));
      std::cout << line;
    }
    // Follow-up of the wrist phantom (osteomap phantom wrist + osteomap followup).
    progress("wrist phantom: baseline and follow-up exams");
    WristPhantomOptions wo;
    wo.seed = args->seed;
    phantom_rec.emplace("phantom wrist", invocation(*cmd));
    phantom_rec->stage("sample");
    const WristPhantom wrist = make_wrist_phantom(wo);
    const std::string wdir = (out / "wrist_phantom").string();
    io::write_wrist_phantom(wrist, wdir, &*phantom_rec);
    io::FollowupJob fj;
    fj.baseline_image = (out / "wrist_phantom" / "baseline_image.nii.gz").string();
    fj.baseline_labels = (out / "wrist_phantom" / "baseline_labels.nii.gz").string();
    fj.followup_image = (out / "wrist_phantom" / "followup_image.nii.gz").string();
    fj.followup_labels = (out / "wrist_phantom" / "followup_labels.nii.gz").string();
    fj.out_dir = (out / "followup").string();
    fj.convention = LabelConvention::Wrist;
    progress("follow-up: registration, bone change, erosion sites");
    fj.progress = progress_printer();
    fj.invocation = job.invocation;
    const io::FollowupJobResult fr = io::run_followup_job(fj);
    std::cout << "\nfollow-up of the wrist phantom (osteomap followup): "
              << wrist.baseline_labels.grid.dims_string() << " voxels, " << wrist.sites.size()
              << " sites carved (" << wo.erosions << " erosions, "
              << (wo.healing ? "1 healing" : "no healing") << ")\n";
    print_followup_table(std::cout, fr.result, LabelConvention::Wrist);
    std::cout << "  carved sites (truth):";
    for (const auto& site : wrist.sites)
      std::cout << "  " << label_stem(site.bone, LabelConvention::Wrist) << (site.healing ? " (healing)" : "")
                << " " << io::format_number(site.depth_mm, 2) << " mm";
    std::cout << "\n";

    std::cout
        << "\noutputs:\n  " << pdir << "/  (CT, masks, ground truth)\n  " << job.out_dir
        << "/  (one .ply and .vtk per vertebra, meshes.csv)\n  " << tex.out_dir
        << "/  (meshes with v:hu_euclidean, v:hu_internal, v:hu_external, texture.csv, summary.json)\n  "
        << sj.out_dir
        << "/  (vertebrae.csv, regions.csv, summary.json, meshes/ with v:region, plots/*.svg)\n  "
        << rj.out_dir << "/  (robustness.csv, summary.csv, summary.json, plots/*.svg)\n  " << wdir
        << "/  (wrist baseline and follow-up exams, ground truth)\n  " << fj.out_dir
        << "/  (bones.csv, sites.csv, summary.json, meshes/ with the change maps)\n";
    if (args->report) write_report_for(args->out);
  });
}

}  // namespace osteomap::cli
