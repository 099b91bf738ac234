// End-to-end tests of the osteomap program: `osteomap mesh` on masks written here, the global options, and
// `osteomap demo` / `osteomap phantom spine`.
#include <array>
#include <cmath>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "cli_support.h"
#include "osteomap/algorithms/extract_surfaces.h"
#include "osteomap/algorithms/mesh_checks.h"
#include "osteomap/algorithms/phantom.h"
#include "osteomap/core/mesh.h"
#include "osteomap/io/mesh_io.h"
#include "osteomap/io/nifti.h"

using namespace osteomap;
using osteomap::test::TempDir;
using namespace osteomap::test;
using Catch::Matchers::Contains;
namespace fs = std::filesystem;

namespace {

struct TwoEllipsoids {
  LabelVolume mask;
  std::map<int, std::int64_t> voxels;
};
TwoEllipsoids two_ellipsoids() {
  const double a = 20.0 * 3.14159265358979323846 / 180.0;
  Mat3 rot;
  rot << std::cos(a), -std::sin(a), 0, std::sin(a), std::cos(a), 0, 0, 0, 1;
  Mat4 A = Mat4::Identity();
  A.topLeftCorner<3, 3>() = rot * Vec3(-0.8, 0.9, 1.4).asDiagonal();
  A.topRightCorner<3, 1>() = Vec3(12.5, -20.0, 31.0);
  const Grid g({48, 36, 26}, A);
  TwoEllipsoids t{LabelVolume(g), {}};
  struct E {
    int label;
    Vec3 centre_idx, semi_mm;
  };
  const E es[] = {{20, Vec3(13, 18, 12.5), Vec3(7.5, 9.0, 12.0)},
                  {22, Vec3(34, 17, 12.0), Vec3(8.0, 6.5, 10.0)}};
  bool overlap = false;
  for (const E& e : es) {
    const Vec3 c = g.to_world(e.centre_idx);
    for (std::int64_t k = 0; k < g.nz(); ++k)
      for (std::int64_t j = 0; j < g.ny(); ++j)
        for (std::int64_t i = 0; i < g.nx(); ++i) {
          const Vec3 p = (g.to_world(i, j, k) - c).cwiseQuotient(e.semi_mm);
          if (p.squaredNorm() <= 1.0) {
            overlap |= t.mask.at(i, j, k) != 0;
            t.mask.at(i, j, k) = e.label;
            ++t.voxels[e.label];
          }
        }
  }
  REQUIRE(!overlap);
  return t;
}

}  // namespace

TEST_CASE("cli: osteomap --version --help and subcommand --help exit 0 with usage", "[cli]") {
  TempDir d("cli_help");
  const Run v = run(d, "--version");
  CHECK(v.rc == 0);
  CHECK_THAT(v.out, Contains(std::string("osteomap ") + OSTEOMAP_VERSION));
  const Run h = run(d, "--help");
  CHECK(h.rc == 0);
  for (const char* s : {"mesh", "phantom", "demo", "--threads", "--quiet", "--version"})
    CHECK_THAT(h.out, Contains(s));
  const Run m = run(d, "mesh --help");
  CHECK(m.rc == 0);
  for (const char* s :
       {"--labels", "--image", "--only", "--convention", "--format", "--out", "--sigma", "meshes.csv"})
    CHECK_THAT(m.out, Contains(s));
  const Run p = run(d, "phantom spine --help");
  CHECK(p.rc == 0);
  CHECK_THAT(p.out, Contains("--spacing"));
  const Run dm = run(d, "demo --help");
  CHECK(dm.rc == 0);
  CHECK_THAT(dm.out, Contains("--out"));
  // Nothing but the help: nothing is written.
  CHECK(listing(d.path()).empty());
}

TEST_CASE("cli: osteomap mesh writes one PLY and VTK per label and meshes.csv", "[cli]") {
  TempDir d("cli_mesh");
  const TwoEllipsoids t = two_ellipsoids();
  REQUIRE(t.voxels.at(20) > 1500);
  REQUIRE(t.voxels.at(22) > 1000);
  const std::string mask = d.str("mask.nii.gz");
  io::write_labels(mask, t.mask);
  const double voxel_mm3 = t.mask.grid.voxel_volume();
  REQUIRE(voxel_mm3 == Approx(0.8 * 0.9 * 1.4));

  const fs::path out = d.path() / "meshes";
  const Run r = run(d, "--quiet mesh --labels " + q(mask) + " --convention verse --out " + q(out.string()));
  INFO(r.out << r.err);
  REQUIRE(r.rc == 0);
  CHECK(r.err.empty());  // --quiet
  CHECK_THAT(r.out, Contains("wrote 2 surfaces"));
  CHECK_THAT(r.out, Contains("L1:"));
  CHECK_THAT(r.out, Contains("L3:"));
  // Exactly these files: no temporary file is left behind.
  CHECK(listing(out) ==
        std::set<std::string>{"L1.ply", "L1.vtk", "L3.ply", "L3.vtk", "meshes.csv", "summary.json"});

  CHECK(ply_vertex_properties(out / "L1.ply").empty());  // geometry only (issue 11)
  const Csv csv = read_csv(out / "meshes.csv");
  CHECK(csv.header == std::vector<std::string>{"label", "name", "file", "vertices", "faces", "area_mm2",
                                               "volume_mm3", "voxel_volume_mm3", "volume_diff_pct", "voxels",
                                               "components", "genus", "iso_level", "truncated_at",
                                               "warnings"});
  REQUIRE(csv.rows.size() == 2);
  const std::map<int, std::string> names{{20, "L1"}, {22, "L3"}};
  int i = 0;
  for (const auto& [label, name] : names) {
    const auto& row = csv.rows[std::size_t(i++)];
    INFO("label " << label);
    CHECK(row.at("label") == std::to_string(label));
    CHECK(row.at("name") == name);
    CHECK(row.at("file") == name + ".ply;" + name + ".vtk");
    CHECK(std::stoll(row.at("voxels")) == t.voxels.at(label));
    const double voxel_volume = std::stod(row.at("voxel_volume_mm3"));
    const double volume = std::stod(row.at("volume_mm3"));
    CHECK(voxel_volume == Approx(double(t.voxels.at(label)) * voxel_mm3).margin(0.006));
    CHECK(std::abs(volume - voxel_volume) <= 0.02 * voxel_volume);
    CHECK(std::stod(row.at("volume_diff_pct")) ==
          Approx(100.0 * (volume - voxel_volume) / voxel_volume).margin(2e-3));
    CHECK(row.at("components") == "1");
    CHECK(row.at("genus") == "0");
    CHECK(std::stod(row.at("area_mm2")) > 0);
    const double iso = std::stod(row.at("iso_level"));
    CHECK(iso >= 0.45 - 1e-9);
    CHECK(iso <= 0.55 + 1e-9);

    for (const std::string ext : {".ply", ".vtk"}) {
      INFO(name + ext);
      Mesh m;
      io::read_mesh((out / (name + ext)).string(), m);
      const MeshCheckReport rep = check_mesh(m);
      INFO(rep.describe());
      CHECK(rep.valid());
      CHECK(std::int64_t(m.number_of_vertices()) == std::stoll(row.at("vertices")));
      CHECK(std::int64_t(m.number_of_faces()) == std::stoll(row.at("faces")));
      const SurfaceStats st = surface_stats(m);
      CHECK(st.volume_mm3 == Approx(volume).epsilon(1e-4));
      CHECK(st.area_mm2 == Approx(std::stod(row.at("area_mm2"))).epsilon(1e-4));
    }
  }

  SECTION("without a convention the files are label_<N> and the name column is empty") {
    const fs::path out2 = d.path() / "plain";
    const Run r2 = run(d, "--quiet mesh --labels " + q(mask) + " --out " + q(out2.string()));
    REQUIRE(r2.rc == 0);
    CHECK(listing(out2) == std::set<std::string>{"label_20.ply", "label_20.vtk", "label_22.ply",
                                                 "label_22.vtk", "meshes.csv", "summary.json"});
    const Csv c2 = read_csv(out2 / "meshes.csv");
    REQUIRE(c2.rows.size() == 2);
    CHECK(c2.rows[0].at("name").empty());
    CHECK(c2.rows[0].at("file") == "label_20.ply;label_20.vtk");
    CHECK(c2.rows[1].at("file") == "label_22.ply;label_22.vtk");
    // The surfaces do not depend on the naming.
    CHECK(read_text(out2 / "label_22.ply") == read_text(out / "L3.ply"));
  }
  SECTION("--only 22 extracts only L3") {
    const fs::path out2 = d.path() / "only";
    const Run r2 = run(
        d, "--quiet mesh --labels " + q(mask) + " --only 22 --convention verse --out " + q(out2.string()));
    REQUIRE(r2.rc == 0);
    CHECK(listing(out2) == std::set<std::string>{"L3.ply", "L3.vtk", "meshes.csv", "summary.json"});
    const Csv c2 = read_csv(out2 / "meshes.csv");
    REQUIRE(c2.rows.size() == 1);
    CHECK(c2.rows[0].at("label") == "22");
    CHECK(c2.rows[0].at("name") == "L3");
    CHECK(read_text(out2 / "L3.ply") == read_text(out / "L3.ply"));
  }
  SECTION("--format ply writes only PLY, --format vtk only VTK") {
    const fs::path out2 = d.path() / "ply";
    REQUIRE(run(d, "--quiet mesh --labels " + q(mask) + " --format ply --convention verse --out " +
                       q(out2.string()))
                .rc == 0);
    CHECK(listing(out2) == std::set<std::string>{"L1.ply", "L3.ply", "meshes.csv", "summary.json"});
    CHECK(read_csv(out2 / "meshes.csv").rows.at(0).at("file") == "L1.ply");
    const fs::path out3 = d.path() / "vtk";
    REQUIRE(run(d, "--quiet mesh --labels " + q(mask) + " --format vtk --convention verse --out " +
                       q(out3.string()))
                .rc == 0);
    CHECK(listing(out3) == std::set<std::string>{"L1.vtk", "L3.vtk", "meshes.csv", "summary.json"});
  }
  SECTION("--threads 1 and --threads 2 give byte-identical files") {
    const fs::path o1 = d.path() / "t1", o2 = d.path() / "t2";
    REQUIRE(
        run(d, "--threads 1 --quiet mesh --labels " + q(mask) + " --convention verse --out " + q(o1.string()))
            .rc == 0);
    REQUIRE(
        run(d, "--threads 2 --quiet mesh --labels " + q(mask) + " --convention verse --out " + q(o2.string()))
            .rc == 0);
    const auto files = listing(o1);
    REQUIRE(files == listing(o2));
    REQUIRE(files.size() == 6);
    for (const auto& f : files) {
      INFO(f);
      const std::string b1 = comparable_bytes(o1 / f);  // summary.json: all but the provenance block
      CHECK(!b1.empty());
      CHECK(b1 == comparable_bytes(o2 / f));
    }
    CHECK(read_text(o1 / "L1.ply") == read_text(out / "L1.ply"));  // and the default thread count too
  }
  SECTION("progress goes to stderr, results to stdout, and --image on the same grid is accepted") {
    ImageVolume img(t.mask.grid);
    for (std::size_t v = 0; v < img.data.size(); ++v) img.data[v] = t.mask.data[v] ? 300.0f : 20.0f;
    const std::string image = d.str("image.nii.gz");
    io::write_image(image, img, io::NiftiDatatype::Int16);
    const fs::path out2 = d.path() / "img";
    const Run r2 = run(d, "mesh --labels " + q(mask) + " --image " + q(image) + " --out " + q(out2.string()));
    REQUIRE(r2.rc == 0);
    CHECK_THAT(r2.err, Contains("osteomap: extracting surfaces from " + mask));
    CHECK_THAT(r2.out, Contains("label_20:"));
    CHECK(listing(out2).size() == 6);
  }
}

TEST_CASE("cli: a CT given as --labels is refused, a bone at the border is flagged truncated", "[cli]") {
  // Issue 10: a CT passed as the mask ran for 93 s and wrote 5 195 files.
  TempDir d("cli_mesh_bad_mask");
  LabelVolume ct(Grid::axis_aligned({30, 30, 30}, Vec3(1, 1, 1)));
  for (std::size_t t = 0; t < ct.data.size(); ++t) ct.data[t] = std::int32_t(t % 1500) - 1000;
  const std::string ct_path = d.str("ct_as_mask.nii.gz");
  io::write_labels(ct_path, ct);
  const Run bad = run(d, "mesh --labels " + q(ct_path) + " --out " + q(d.str("out_bad")));
  CHECK(bad.rc == 2);
  CHECK_THAT(bad.err, Contains(ct_path) && Contains("is this an image rather than a label mask?"));
  CHECK_FALSE(fs::exists(d.path() / "out_bad"));
  // A box touching k = 0 (cut by the field of view) and one inside.
  LabelVolume m(Grid::axis_aligned({20, 20, 20}, Vec3(1, 1, 1)));
  for (std::int64_t k = 0; k < 6; ++k)
    for (std::int64_t j = 4; j < 9; ++j)
      for (std::int64_t i = 4; i < 9; ++i) m.at(i, j, k) = 20, m.at(i + 8, j + 8, k + 10) = 21;
  const std::string mp = d.str("cut.nii.gz");
  io::write_labels(mp, m);
  const Run ok = run(d, "mesh --labels " + q(mp) + " --convention verse --out " + q(d.str("out")));
  REQUIRE(ok.rc == 0);
  CHECK_THAT(ok.err, Contains("L1 (label 20) touches the volume's border (k=0)"));
  CHECK(ok.err.find("label 21") == std::string::npos);
  const Csv csv = read_csv(d.path() / "out" / "meshes.csv");
  REQUIRE(csv.rows.size() == 2);
  CHECK(csv.rows[0].at("truncated_at") == "k=0");
  CHECK(csv.rows[1].at("truncated_at") == "");
}

TEST_CASE("cli: osteomap demo writes the phantom and the meshes and prints a table of L1-L5", "[cli][slow]") {
  TempDir d("cli_demo");
  const fs::path out = d.path() / "demo";
  const Run r = run(d, "--quiet demo --out " + q(out.string()));
  INFO(r.out << r.err);
  REQUIRE(r.rc == 0);
  CHECK(r.err.empty());
  // One table row per vertebra: name, state, ..., mesh check.
  const std::map<std::string, std::string> state{
      {"L1", "healthy"}, {"L2", "fractured"}, {"L3", "healthy"}, {"L4", "osteoporotic"}, {"L5", "healthy"}};
  std::istringstream lines(r.out);
  std::string line;
  std::map<std::string, std::string> rows;
  std::map<std::string, std::array<double, 3>> texture;  // euclidean, internal, external means
  std::map<std::string, std::string> spine;              // the spine table's rows
  bool in_texture_table = false, in_spine_table = false;
  while (std::getline(lines, line)) {
    if (line.find("texture mapping") != std::string::npos) in_texture_table = true;
    if (line.find("spine characterisation") != std::string::npos) in_spine_table = true;
    std::istringstream w(line);
    std::string first, second;
    w >> first;
    if (!state.count(first)) continue;
    if (in_spine_table) {
      spine[first] = line;
      continue;
    }
    if (in_texture_table) {
      std::array<double, 3> m{};
      w >> m[0] >> m[1] >> m[2];
      texture[first] = m;
      continue;
    }
    w >> second;
    rows[first] = line;
    CHECK(second == state.at(first));
  }
  REQUIRE(rows.size() == 5);
  REQUIRE(texture.size() == 5);
  for (const auto& [name, m] : texture) {
    INFO(name << " euclidean " << m[0] << " internal " << m[1] << " external " << m[2]);
    CHECK(m[1] > m[0]);  // the cortical shell inside, soft tissue outside
    CHECK(m[0] > m[2]);
  }
  CHECK(fs::is_regular_file(out / "texture" / "texture.csv"));
  // Spine table: state, centroid error (mm), T1 T2 T3, internal body/arch/processes HU, trabecular HU,
  // agreement %, outlier.
  REQUIRE(spine.size() == 5);
  for (const auto& [name, row] : spine) {
    INFO(row);
    std::istringstream w(row);
    std::string n, st, flag;
    double err = 0, t1 = 0, t2 = 0, t3 = 0, hb = 0, ha = 0, hp = 0, trab = 0, agree = 0;
    w >> n >> st >> err >> t1 >> t2 >> t3 >> hb >> ha >> hp >> trab >> agree >> flag;
    CHECK(st == state.at(name));
    CHECK(err < 3.0);
    CHECK(t1 < t2);
    CHECK(t2 < t3);
    CHECK(agree > 90.0);
    // The fractured L2 and the osteoporotic L4 (trabecular 90 vs 220 HU) stand out (issue 10).
    CHECK(flag == (name == "L2" || name == "L4" ? "yes:" : "no"));
    CHECK(trab == Approx(name == "L4" ? 90.0 : name == "L2" ? 350.0 : 220.0).margin(3.0));
  }
  CHECK(fs::is_regular_file(out / "spine" / "vertebrae.csv"));
  CHECK(fs::is_regular_file(out / "spine" / "summary.json"));
  // Every sub-run's summary.json names the demo's command line and its own inputs (provenance.h).
  for (const char* sub : {"meshes", "texture", "spine", "robustness", "followup"}) {
    INFO(sub);
    const auto p = nlohmann::json::parse(read_text(out / sub / "summary.json"))["provenance"];
    CHECK(p["argv"] == std::vector<std::string>{OSTEOMAP_EXE, "--quiet", "demo", "--out", out.string()});
    CHECK(p["options"]["--seed"] == "1");
    CHECK_FALSE(p["inputs"].empty());
    for (const auto& in : p["inputs"]) CHECK(in["sha256"].get<std::string>().size() == 64);
  }
  CHECK(fs::is_regular_file(out / "spine" / "plots" / "th_internal.svg"));
  // Each command's meshes carry exactly the per-vertex properties README "Output files" lists for it (no
  // scratch property of a step left on them), in the writer's order (by name).
  const std::map<std::string, std::string> documented{
      {"meshes/L1.ply", ""},
      {"texture/L1.ply",
       "dist_euclidean_mm dist_external_mm dist_internal_mm hu_euclidean hu_external hu_internal map_status "
       "voxel_euclidean voxel_external voxel_internal"},
      {"spine/meshes/L1.ply",
       "dist_centroid_mm dist_euclidean_mm dist_external_mm dist_internal_mm hu_euclidean hu_external "
       "hu_internal map_status region voxel_euclidean voxel_external voxel_internal"},
      {"followup/meshes/capitate.ply",
       "dist_followup_mm followup_eps_0.2 followup_eps_0.5 followup_eps_1 followup_evidence followup_product "
       "followup_site geom_norm geom_z intensity_baseline intensity_followup marrow_change oedema_site "
       "tex_change "
       "tex_change_z tex_diff tex_external_z"}};
  for (const auto& [file, names] : documented) {
    INFO(file);
    const std::string text = read_text(out / file);
    std::istringstream header(text.substr(0, text.find("end_header")));
    std::string got;
    for (std::string l; std::getline(header, l);) {
      std::istringstream w(l);
      std::string word, type, name;
      w >> word >> type >> name;
      if (word == "property" && type != "list" && name != "x" && name != "y" && name != "z")
        got += (got.empty() ? "" : " ") + name;
    }
    CHECK(got == names);
  }
  for (const auto& [name, row] : rows) {
    INFO(row);
    CHECK(row.size() > 40);
    CHECK(row.substr(row.size() - 5) == "valid");
  }
  for (const std::string& f : spine_phantom_files()) {
    INFO(f);
    CHECK(fs::is_regular_file(out / "phantom" / f));
  }
  bool any_nifti = false;
  for (const auto& f : listing(out / "phantom"))
    any_nifti |= f.size() > 7 && f.substr(f.size() - 7) == ".nii.gz";
  CHECK(any_nifti);
  const Csv csv = read_csv(out / "meshes" / "meshes.csv");
  REQUIRE(csv.rows.size() == 5);
  for (std::size_t i = 0; i < 5; ++i) {
    CHECK(csv.rows[i].at("label") == std::to_string(20 + i));
    CHECK(csv.rows[i].at("name") == "L" + std::to_string(i + 1));
    CHECK(fs::is_regular_file(out / "meshes" / ("L" + std::to_string(i + 1) + ".ply")));
    CHECK(fs::is_regular_file(out / "meshes" / ("L" + std::to_string(i + 1) + ".vtk")));
  }
}

TEST_CASE("cli: osteomap phantom spine with 1 mm voxels writes the phantom files", "[cli]") {
  TempDir d("cli_phantom");
  const fs::path out = d.path() / "ph";
  const Run r = run(d, "--quiet phantom spine --out " + q(out.string()) + " --spacing 1,1,1 --seed 3");
  INFO(r.out << r.err);
  REQUIRE(r.rc == 0);
  std::set<std::string> want;
  for (const std::string& f : spine_phantom_files()) want.insert(f);
  REQUIRE(want.size() == 5);
  want.insert("summary.json");  // the provenance of the run
  CHECK(listing(out) == want);
  const LabelVolume labels = io::read_labels((out / "phantom_seg-vert_msk.nii.gz").string());
  CHECK(labels.grid.spacing().isApprox(Vec3(1, 1, 1), 1e-6));
  CHECK(labels_present(labels) == std::vector<int>{20, 21, 22, 23, 24});
  const ImageVolume ct = io::read_image((out / "phantom_ct.nii.gz").string());
  CHECK(ct.grid.same_as(labels.grid));
  for (int l = 1; l <= 5; ++l)
    CHECK_THAT(r.out, Contains("L" + std::to_string(l) + " (label " + std::to_string(19 + l)));

  // The same seed gives the same bytes, for any thread count.
  const fs::path again = d.path() / "again";
  REQUIRE(run(d, "--threads 1 --quiet phantom spine --out " + q(again.string()) + " --spacing 1,1,1 --seed 3")
              .rc == 0);
  for (const auto& f : want) {
    INFO(f);
    CHECK(comparable_bytes(out / f) == comparable_bytes(again / f));  // summary.json: but its provenance
  }
}
