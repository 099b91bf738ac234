// `osteomap map --mesh` on foreign meshes (issue 15 part 4): under `--inside winding` or `auto` a PLY with a
// non-manifold edge or vertex, or with ten flipped faces, and an STL soup are read as triangle soups with
// their orientation repaired; an inside-out mesh is turned outward (every mode). Each repair is said on
// stderr and in summary.json "warnings". Known image (lego_surface.h): the set's voxels 1000, the others 0,
// the mesh its voxel-boundary surface: every vertex must get internal = 1000, external = 0, status 0.
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "cli_support.h"
#include "lego_surface.h"
#include "osteomap/core/mesh.h"
#include "osteomap/core/property_names.h"
#include "osteomap/io/mesh_io.h"
#include "osteomap/io/nifti.h"

using namespace osteomap;
using namespace osteomap::test;
using Catch::Matchers::Contains;
namespace fs = std::filesystem;

namespace {

//! Runs map --mesh on `mesh_file` with `inside`; returns the run and checks the exact values when it
//! succeeds.
Run map_mesh(const TempDir& d, const std::string& image, const std::string& mesh_file,
             const std::string& inside, const std::string& out_name) {
  const fs::path out = d.path() / out_name;
  const Run r = run(d, "--quiet map --image " + q(image) + " --mesh " + q(mesh_file) +
                           " --criteria internal,external --inside " + inside + " --out " + q(out.string()));
  INFO(mesh_file << " --inside " << inside << "\n" << r.out << r.err);
  if (r.rc != 0) return r;
  Mesh m;
  io::read_mesh((out / (fs::path(mesh_file).stem().string() + ".ply")).string(), m);
  const auto in = m.property_map<VertexIndex, float>(prop::hu_internal);
  const auto ex = m.property_map<VertexIndex, float>(prop::hu_external);
  const auto st = m.property_map<VertexIndex, int>(prop::map_status);
  REQUIRE((in.second && ex.second && st.second));
  std::int64_t wrong = 0;
  for (const VertexIndex v : m.vertices())
    wrong += !(in.first[v] == 1000.f && ex.first[v] == 0.f && st.first[v] == 0);
  CHECK(wrong == 0);
  const auto csv = read_csv(out / "texture.csv");
  REQUIRE(csv.rows.size() == 2);
  for (const auto& row : csv.rows) {
    CHECK(row.at("missing") == "0");
    CHECK(std::stod(row.at("mean")) == (row.at("criterion") == "internal" ? 1000.0 : 0.0));
  }
  return r;
}

//! The summary.json warnings of a run's output folder.
std::vector<std::string> summary_warnings(const TempDir& d, const std::string& out_name) {
  const auto j = nlohmann::json::parse(read_text(d.path() / out_name / "summary.json"));
  return j.at("warnings").get<std::vector<std::string>>();
}

bool any_contains(const std::vector<std::string>& v, const std::string& what) {
  for (const auto& s : v)
    if (s.find(what) != std::string::npos) return true;
  return false;
}

}  // namespace

TEST_CASE("cli map --mesh: damaged and foreign meshes get the exact values, the repairs are said",
          "[cli][map][issue15]") {
  TempDir d("cli_map_foreign");
  const std::vector<char> set = lego::ball();
  const lego::Soup clean = lego::lego(set);
  const std::string image = d.str("ball.nii.gz");
  io::write_image(image, lego::image_of(set));

  SECTION("the clean closed surface: no warning in any mode") {
    lego::write(d.str("clean.ply"), lego::ply(clean));
    for (const std::string inside : {"auto", "winding", "exact"}) {
      const Run r = map_mesh(d, image, d.str("clean.ply"), inside, "out_" + inside);
      REQUIRE(r.rc == 0);
      CHECK(r.err.find("warning") == std::string::npos);
      CHECK(summary_warnings(d, "out_" + inside).empty());
    }
  }
  SECTION("ten flipped faces (PLY): repaired under winding and auto, refused with a hint under exact") {
    lego::write(d.str("flipped.ply"), lego::ply(lego::with_flipped(clean, 10)));
    for (const std::string inside : {"auto", "winding"}) {
      const Run r = map_mesh(d, image, d.str("flipped.ply"), inside, "out_" + inside);
      REQUIRE(r.rc == 0);
      CHECK_THAT(r.err, Contains("warning") && Contains("10 faces reversed for a consistent orientation"));
      CHECK(any_contains(summary_warnings(d, "out_" + inside), "10 faces reversed"));
    }
    const Run r = map_mesh(d, image, d.str("flipped.ply"), "exact", "out_exact");
    CHECK(r.rc == 2);
    CHECK_THAT(r.err, Contains("flipped.ply") && Contains("--inside winding or auto"));
    CHECK_FALSE(fs::exists(d.path() / "out_exact"));
  }
  SECTION("an inside-out closed mesh is turned outward and said, in every mode") {
    lego::write(d.str("inverted.ply"), lego::ply(lego::inverted(clean)));
    for (const std::string inside : {"auto", "winding", "exact"}) {
      const Run r = map_mesh(d, image, d.str("inverted.ply"), inside, "out_" + inside);
      REQUIRE(r.rc == 0);
      CHECK_THAT(r.err, Contains("inside-out closed mesh") && Contains("every face reversed"));
      CHECK(any_contains(summary_warnings(d, "out_" + inside), "every face reversed"));
    }
  }
  SECTION("the same triangles as a binary STL, and inverted") {
    lego::write(d.str("clean.stl"), lego::stl(clean));
    lego::write(d.str("inverted.stl"), lego::stl(lego::inverted(clean)));
    for (const std::string inside : {"auto", "winding"}) {
      const Run r = map_mesh(d, image, d.str("clean.stl"), inside, "out_" + inside);
      REQUIRE(r.rc == 0);
      CHECK_THAT(r.err, Contains("STL triangles merged"));
      const Run r2 = map_mesh(d, image, d.str("inverted.stl"), inside, "inv_" + inside);
      REQUIRE(r2.rc == 0);
      CHECK_THAT(r2.err, Contains("every face reversed"));
    }
  }
  for (const bool edge : {false, true}) {
    SECTION(edge ? "a voxel touching along an edge (non-manifold edge)" : "a voxel touching at a corner") {
      std::vector<char> with = set;
      const auto qv = lego::touching_voxel(set, edge);
      with[std::size_t(qv[0] + lego::kN * (qv[1] + lego::kN * qv[2]))] = 1;
      const std::string image2 = d.str("ball2.nii.gz");
      io::write_image(image2, lego::image_of(with));
      lego::write(d.str("nonmanifold.ply"), lego::ply(lego::lego(with)));
      for (const std::string inside : {"auto", "winding"}) {
        const Run r = map_mesh(d, image2, d.str("nonmanifold.ply"), inside, "out_" + inside);
        REQUIRE(r.rc == 0);
        CHECK_THAT(r.err, Contains("not an oriented 2-manifold as given") && Contains("vertices duplicated"));
        CHECK(any_contains(summary_warnings(d, "out_" + inside), "repaired"));
      }
      const Run r = map_mesh(d, image2, d.str("nonmanifold.ply"), "exact", "out_exact");
      CHECK(r.rc == 2);
      CHECK_THAT(r.err, Contains(edge ? "non-manifold edge" : "non-manifold vertex") &&
                            Contains("--inside winding or auto"));
    }
  }
}

TEST_CASE("cli mesh and map: islands and closed cavities are warned about; --fill-cavities drops them",
          "[cli][map][mesh][issue15]") {
  TempDir d("cli_noise_warnings");
  std::vector<char> set = lego::ball();
  for (int k = 0; k < lego::kN; ++k)
    for (int j = 0; j < lego::kN; ++j)
      for (int i = 0; i < lego::kN; ++i) {
        const std::size_t t = std::size_t(i + lego::kN * (j + lego::kN * k));
        const double x = i - 11, y = j - 11, z = k - 11;
        if (x * x + y * y + z * z < 2.5 * 2.5) set[t] = 0;                            // a closed cavity
        if (i >= 20 && i < 22 && j >= 20 && j < 22 && k >= 20 && k < 22) set[t] = 1;  // an island
      }
  LabelVolume labels(Grid::axis_aligned({lego::kN, lego::kN, lego::kN}, Vec3(1, 1, 1)));
  for (std::size_t t = 0; t < set.size(); ++t) labels.data[t] = set[t];
  const std::string mask = d.str("mask.nii.gz"), image = d.str("image.nii.gz");
  io::write_labels(mask, labels);
  io::write_image(image, lego::image_of(set));

  const Run m = run(d, "--quiet mesh --labels " + q(mask) + " --out " + q(d.str("meshes")));
  INFO(m.out << m.err);
  REQUIRE(m.rc == 0);
  CHECK_THAT(m.err,
             Contains("warning: label 1: 2 components") && Contains("warning: label 1: 1 closed cavities"));
  const auto csv = read_csv(d.path() / "meshes" / "meshes.csv");
  REQUIRE(csv.rows.size() == 1);
  CHECK_THAT(csv.rows[0].at("warnings"), Contains("2 components") && Contains("1 closed cavities"));

  const Run f = run(d, "--quiet mesh --labels " + q(mask) + " --fill-cavities --out " + q(d.str("filled")));
  REQUIRE(f.rc == 0);
  CHECK(f.err.find("cavities") == std::string::npos);
  CHECK_THAT(f.err, Contains("2 components"));
  CHECK(read_csv(d.path() / "filled" / "meshes.csv").rows.at(0).at("components") == "2");

  const Run l = run(d, "--quiet map --image " + q(image) + " --labels " + q(mask) +
                           " --largest-component --out " + q(d.str("map_largest")));
  REQUIRE(l.rc == 0);
  CHECK(l.err.find("warning") == std::string::npos);
  CHECK(summary_warnings(d, "map_largest").empty());

  // Under the winding test (whose numbers an inverted part would fool) the inner shell is flagged too.
  const Run r = run(d, "--quiet map --image " + q(image) + " --labels " + q(mask) +
                           " --inside winding --out " + q(d.str("map")));
  REQUIRE(r.rc == 0);
  const auto w = summary_warnings(d, "map");
  CHECK(any_contains(w, "label 1: 2 components"));
  CHECK(any_contains(w, "label 1: 1 closed cavities"));
  CHECK(any_contains(w, "components of the mesh point inward"));
  const auto tex = read_csv(d.path() / "map" / "texture.csv");
  CHECK_THAT(tex.rows.at(0).at("warnings"), Contains("point inward"));
}
