// VerSe centroid files and nibabel axis codes: RAS, LPS, permuted and oblique affines, round trips, NaN
// entries, old files without a direction, wrong directions, malformed files, and the real VerSe sample.
#include <Eigen/Geometry>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "osteomap/core/errors.h"
#include "osteomap/core/volume.h"
#include "osteomap/io/nifti.h"
#include "osteomap/io/verse.h"
#include "support.h"

using Catch::Matchers::Contains;
using osteomap::Grid;
using osteomap::Index3;
using osteomap::InvalidInput;
using osteomap::IoError;
using osteomap::Mat3;
using osteomap::Mat4;
using osteomap::Vec3;
using osteomap::io::VertebraCentroid;
using osteomap::test::TempDir;
namespace io = osteomap::io;

namespace {

Grid grid_from(const Mat3& linear, const Vec3& origin = Vec3(-10, 20, -30),
               const Index3& dims = {40, 50, 30}) {
  Mat4 a = Mat4::Identity();
  a.topLeftCorner<3, 3>() = linear;
  a.topRightCorner<3, 1>() = origin;
  return Grid(dims, a);
}

std::string codes(const Grid& g) {
  return io::axis_codes_string(io::axis_codes(g));
}

void write_text(const std::string& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary);
  f << text;
}

//! The affine of sub-verse004_seg-vert_msk.nii.gz (MANIFEST.json, rounded): 1×1×2 mm, PIR, slightly oblique.
Grid verse004_like() {
  Mat4 a;
  a << 0.0357, -0.0029, 1.999, -77.694, -0.9962, 0.0795, 0.0717, 218.0015, -0.0796, -0.9968, 0.0, -808.578, 0,
      0, 0, 1;
  return Grid({161, 338, 61}, a);
}

}  // namespace

TEST_CASE("verse: axis codes of RAS, LPS, permuted and oblique affines", "[verse]") {
  CHECK(codes(Grid::axis_aligned({4, 4, 4}, Vec3(0.5, 0.5, 1.0))) == "RAS");
  CHECK(codes(grid_from(Vec3(-0.8, -0.8, 2.0).asDiagonal().toDenseMatrix())) == "LPS");
  CHECK(codes(grid_from(Vec3(-1, 1, -3).asDiagonal().toDenseMatrix())) == "LAI");
  Mat3 pir;  // array axis 0 → −y (P), 1 → −z (I), 2 → +x (R)
  pir << 0, 0, 2, -1, 0, 0, 0, -1, 0;
  CHECK(codes(grid_from(pir)) == "PIR");
  Mat3 asl;
  asl << 0, 0, -1, 1, 0, 0, 0, 1, 0;
  CHECK(codes(grid_from(asl)) == "ASL");
  // Slightly oblique: rotations of 10–20° keep the codes.
  const Mat3 rot = (Eigen::AngleAxisd(0.2, Vec3::UnitZ()) * Eigen::AngleAxisd(-0.15, Vec3::UnitY()) *
                    Eigen::AngleAxisd(0.1, Vec3::UnitX()))
                       .toRotationMatrix();
  CHECK(codes(grid_from(rot * Vec3(0.7, 0.7, 3.0).asDiagonal().toDenseMatrix())) == "RAS");
  CHECK(codes(grid_from(rot * pir)) == "PIR");
  CHECK(codes(verse004_like()) == "PIR");
  // Anisotropic, sheared voxels.
  Mat3 aniso;
  aniso << 5.0, 0.0, 0.0, 3.0, 0.5, 0.0, 0.0, 0.0, 1.0;
  CHECK(codes(grid_from(aniso)) == "RAS");
}

TEST_CASE("verse: parse_axis_codes", "[verse]") {
  CHECK(io::axis_codes_string(io::parse_axis_codes("PIR")) == "PIR");
  CHECK(io::axis_codes_string(io::parse_axis_codes("p,i,r")) == "PIR");
  CHECK(io::axis_codes_string(io::parse_axis_codes("L P S")) == "LPS");
  for (const char* bad : {"", "PI", "PIRR", "PPR", "RLS", "XYZ", "P,I,Q"})
    CHECK_THROWS_AS(io::parse_axis_codes(bad), InvalidInput);
}

TEST_CASE("verse: write and read back", "[verse]") {
  TempDir dir("verse");
  const Grid g = verse004_like();
  std::vector<VertebraCentroid> in;
  for (int l = 16; l <= 24; ++l) {
    VertebraCentroid c;
    c.label = l;
    c.voxel = Vec3(79.1 - l, 40.9 + 25 * (l - 16), 32.3 - 0.3 * (l - 16));
    c.world_mm = g.to_world(c.voxel);
    in.push_back(c);
  }
  const std::string path = dir.str("sub-x_seg-subreg_ctd.json");
  io::write_verse_centroids(path, g, in);
  // The VerSe layout: direction first, then label, X, Y, Z.
  std::ifstream f(path);
  const nlohmann::json j = nlohmann::json::parse(f);
  REQUIRE(j.is_array());
  REQUIRE(j.size() == in.size() + 1);
  CHECK(j[0]["direction"] == nlohmann::json::array({"P", "I", "R"}));
  CHECK(j[1]["label"] == 16);
  CHECK(j[1]["X"].get<double>() == Approx(63.1).margin(1e-9));
  const auto out = io::read_verse_centroids(path, g);
  REQUIRE(out.size() == in.size());
  for (std::size_t i = 0; i < in.size(); ++i) {
    CHECK(out[i].label == in[i].label);
    CHECK((out[i].voxel - in[i].voxel).norm() < 1e-9);
    CHECK((out[i].world_mm - in[i].world_mm).norm() < 1e-9);
  }
  // Positions come from world_mm; non-finite ones and duplicate labels are refused.
  std::vector<VertebraCentroid> bad = in;
  bad[2].world_mm.x() = std::nan("");
  CHECK_THROWS_AS(io::write_verse_centroids(dir.str("bad.json"), g, bad), InvalidInput);
  bad = in;
  bad[3].label = bad[2].label;
  CHECK_THROWS_AS(io::write_verse_centroids(dir.str("bad.json"), g, bad), InvalidInput);
  CHECK_FALSE(osteomap::test::fs::exists(dir.str("bad.json")));
}

TEST_CASE("verse: NaN entries are skipped", "[verse]") {
  TempDir dir("verse");
  const Grid g = Grid::axis_aligned({100, 100, 100}, Vec3(1, 1, 1));
  const std::string path = dir.str("ctd.json");
  write_text(path,
             "[{\"direction\": [\"R\", \"A\", \"S\"]},\n"
             " {\"label\": 20, \"X\": 10.5, \"Y\": 20.0, \"Z\": 30},\n"
             " {\"label\": 21, \"X\": NaN, \"Y\": NaN, \"Z\": NaN},\n"
             " {\"label\": 22, \"X\": null, \"Y\": 1, \"Z\": 2},\n"
             " {\"label\": 23, \"X\": 1, \"Y\": \"NaN\", \"Z\": 2},\n"
             " {\"label\": 24, \"X\": 4, \"Y\": 5, \"Z\": -NaN},\n"
             " {\"label\": 25.0, \"X\": 7, \"Y\": 8, \"Z\": 9}]\n");
  const auto c = io::read_verse_centroids(path, g);
  REQUIRE(c.size() == 2);
  CHECK(c[0].label == 20);
  CHECK(c[0].voxel == Vec3(10.5, 20, 30));
  CHECK(c[0].world_mm == Vec3(10.5, 20, 30));
  CHECK(c[1].label == 25);
  // A string "NaN" inside a key or value elsewhere is not touched by the NaN-token handling.
  write_text(path,
             "[{\"direction\": [\"R\", \"A\", \"S\"]}, {\"label\": 1, \"X\": 1, \"Y\": 2, \"Z\": 3, "
             "\"note\": \"NaN Infinity\"}]");
  CHECK(io::read_verse_centroids(path, g).size() == 1);
  // Infinity is not a missing centroid: it is malformed.
  write_text(path,
             "[{\"direction\": [\"R\", \"A\", \"S\"]}, {\"label\": 1, \"X\": Infinity, \"Y\": 2, \"Z\": 3}]");
  CHECK_THROWS_AS(io::read_verse_centroids(path, g), InvalidInput);
}

TEST_CASE("verse: files without a direction are rejected unless one is assumed", "[verse]") {
  TempDir dir("verse");
  const Grid ras = Grid::axis_aligned({100, 100, 100}, Vec3(1, 1, 1));
  const std::string path = dir.str("verse004_ctd.json");
  write_text(
      path,
      "[{\"label\": 20, \"X\": 10, \"Y\": 20, \"Z\": 30}, {\"label\": 21, \"X\": 11, \"Y\": 21, \"Z\": 31}]");
  CHECK_THROWS_WITH(io::read_verse_centroids(path, ras), Contains("no \"direction\""));
  CHECK_THROWS_AS(io::read_verse_centroids(path, ras), InvalidInput);
  const auto c = io::read_verse_centroids(path, ras, "RAS");
  REQUIRE(c.size() == 2);
  CHECK(c[1].world_mm == Vec3(11, 21, 31));
  // The assumed direction must still be the grid's.
  CHECK_THROWS_WITH(io::read_verse_centroids(path, ras, "P,I,R"), Contains("assumed"));
  CHECK_THROWS_AS(io::read_verse_centroids(path, ras, "nonsense"), InvalidInput);
}

TEST_CASE("verse: a direction that disagrees with the grid is rejected", "[verse]") {
  TempDir dir("verse");
  const std::string path = dir.str("ctd.json");
  write_text(path,
             "[{\"direction\": [\"P\", \"I\", \"R\"]}, {\"label\": 20, \"X\": 10, \"Y\": 20, \"Z\": 30}]");
  const Grid ras = Grid::axis_aligned({100, 100, 100}, Vec3(1, 1, 1));
  CHECK_THROWS_AS(io::read_verse_centroids(path, ras), InvalidInput);
  CHECK_THROWS_WITH(io::read_verse_centroids(path, ras), Contains("P,I,R") && Contains("R,A,S"));
  // …even when the caller assumes the right one: the file's own statement wins.
  CHECK_THROWS_AS(io::read_verse_centroids(path, ras, "RAS"), InvalidInput);
  CHECK(io::read_verse_centroids(path, verse004_like()).size() == 1);
}

TEST_CASE("verse: malformed files", "[verse]") {
  TempDir dir("verse");
  const Grid g = Grid::axis_aligned({100, 100, 100}, Vec3(1, 1, 1));
  const std::string path = dir.str("ctd.json");
  CHECK_THROWS_AS(io::read_verse_centroids(dir.str("missing.json"), g), IoError);
  write_text(path, "[{\"direction\": [\"R\", \"A\", \"S\"]}, {\"label\": 20, \"X\": 1");
  CHECK_THROWS_AS(io::read_verse_centroids(path, g), IoError);
  const char* invalid[] = {
      "{\"direction\": [\"R\", \"A\", \"S\"]}",                                         // not an array
      "[{\"direction\": [\"R\", \"A\"]}]",                                              // two codes
      "[{\"direction\": [\"R\", \"A\", \"S\"]}, {\"X\": 1, \"Y\": 2, \"Z\": 3}]",       // no label
      "[{\"direction\": [\"R\", \"A\", \"S\"]}, {\"label\": 20, \"X\": 1, \"Y\": 2}]",  // no Z
      "[{\"direction\": [\"R\", \"A\", \"S\"]}, {\"label\": 20.5, \"X\": 1, \"Y\": 2, \"Z\": 3}]",  // fractional
      "[{\"direction\": [\"R\", \"A\", \"S\"]}, {\"label\": 20, \"X\": \"a\", \"Y\": 2, \"Z\": 3}]",
      "[{\"direction\": [\"R\", \"A\", \"S\"]}, {\"label\": 20, \"X\": 1, \"Y\": 2, \"Z\": 3}, "
      "{\"label\": 20, \"X\": 1, \"Y\": 2, \"Z\": 3}]",  // duplicate
      "[{\"direction\": [\"R\", \"A\", \"S\"]}, 5]",
      "[{\"label\": 20, \"X\": 1, \"Y\": 2, \"Z\": 3}, {\"direction\": [\"R\", \"A\", \"S\"]}]",  // direction
                                                                                                  // late
  };
  for (const char* text : invalid) {
    INFO(text);
    write_text(path, text);
    CHECK_THROWS_AS(io::read_verse_centroids(path, g, "RAS"), InvalidInput);
  }
}

TEST_CASE("verse: the real VerSe sample (sub-verse004)", "[verse][real]") {
  const std::string ctd_path = osteomap::test::shared_file("verse/sub-verse004_seg-subreg_ctd.json");
  const std::string msk_path = osteomap::test::shared_file("verse/sub-verse004_seg-vert_msk.nii.gz");
  if (ctd_path.empty() || msk_path.empty()) return;
  const osteomap::LabelVolume mask = io::read_labels(msk_path);
  const Grid& g = mask.grid;
  CHECK(codes(g) == "PIR");
  const auto ctd = io::read_verse_centroids(ctd_path, g);
  REQUIRE(ctd.size() == 9);
  for (std::size_t i = 0; i < ctd.size(); ++i) {
    const VertebraCentroid& c = ctd[i];
    CHECK(c.label == int(16 + i));
    CHECK((g.to_world(c.voxel) - c.world_mm).norm() < 1e-9);
    // The centroid's nearest voxel lies in its own vertebra.
    const Index3 n = g.nearest_voxel(c.world_mm);
    REQUIRE(g.contains(n[0], n[1], n[2]));
    INFO("label " << c.label << ": centroid voxel " << c.voxel.transpose() << ", mask label there "
                  << mask.at(n[0], n[1], n[2]));
    CHECK(mask.at(n[0], n[1], n[2]) == c.label);
  }
}

TEST_CASE("verse: a JSON number beyond double (1e400) is an IoError naming the file, not an internal error",
          "[verse][regression]") {
  // Found by libFuzzer (issue 17): nlohmann throws out_of_range 406 for 1e400, which escaped as exit 1.
  TempDir d("verse_big");
  const Grid g = grid_from(Mat3::Identity());
  for (const char* number : {"1e400", "-1e400", "1E+999"}) {
    const std::string p = d.str("big.json");
    write_text(p, std::string("[{\"direction\": [\"R\", \"A\", \"S\"]}, {\"label\": 20, \"X\": ") + number +
                      ", \"Y\": 1, \"Z\": 2}]");
    try {
      io::read_verse_centroids(p, g);
      FAIL("accepted " << number);
    } catch (const IoError& e) {
      CHECK_THAT(e.what(), Contains(p + ": not a valid JSON file") && Contains("number overflow"));
    }
  }
  // Large but finite labels and coordinates are answered by our own checks.
  const std::string p = d.str("finite.json");
  write_text(p, "[{\"direction\": [\"R\", \"A\", \"S\"]}, {\"label\": 1e300, \"X\": 1, \"Y\": 1, \"Z\": 2}]");
  REQUIRE_THROWS_WITH(io::read_verse_centroids(p, g), Contains("is not a positive integer"));
  write_text(p,
             "[{\"direction\": [\"R\", \"A\", \"S\"]}, {\"label\": 18446744073709551615, \"X\": 1, \"Y\": 1, "
             "\"Z\": 2}]");
  REQUIRE_THROWS_AS(io::read_verse_centroids(p, g), InvalidInput);
  write_text(p,
             "[{\"direction\": [\"R\", \"A\", \"S\"]}, {\"label\": 20, \"X\": -1.7976931348623157e308, "
             "\"Y\": 1, \"Z\": 2}]");
  const auto c = io::read_verse_centroids(p, g);  // finite: read (the spine checks the position)
  REQUIRE(c.size() == 1);
  CHECK(c[0].voxel[0] == -1.7976931348623157e308);
}
