// Bad input to the osteomap program: exit code 2, one line on stderr naming the offending file or option, and
// nothing written (the output folder is not created, or stays empty when it existed).
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "cli_support.h"
#include "osteomap/io/nifti.h"

using namespace osteomap;
using osteomap::test::TempDir;
using namespace osteomap::test;
using Catch::Matchers::Contains;
namespace fs = std::filesystem;

namespace {

//! A 12×10×8 INT16 mask (1.2×1×0.8 mm voxels) with a box of label 5 and one voxel of label 7.
LabelVolume small_mask() {
  LabelVolume v(Grid::axis_aligned({12, 10, 8}, Vec3(1.2, 1.0, 0.8), Vec3(-5, 3, 7)));
  for (std::int64_t k = 2; k < 6; ++k)
    for (std::int64_t j = 3; j < 7; ++j)
      for (std::int64_t i = 2; i < 9; ++i) v.at(i, j, k) = 5;
  v.at(10, 1, 1) = 7;
  return v;
}

//! Overwrites the 4 bytes at `offset` of an uncompressed NIfTI-1 file.
void patch(const std::string& path, std::size_t offset, const void* four_bytes) {
  std::string b = read_text(path);
  REQUIRE(b.size() >= offset + 4);
  std::memcpy(&b[offset], four_bytes, 4);
  write_text(path, b);
}

//! Runs `osteomap --quiet ARGS --out OUT` with OUT absent, then with OUT an existing empty folder; each time:
//! exit code 2, nothing on stdout, exactly one line on stderr containing every `needles`, and nothing in OUT.
void expect_bad_input(const TempDir& d, const std::string& args, const std::vector<std::string>& needles) {
  static int n = 0;
  for (const bool pre_existing : {false, true}) {
    const std::string tag = std::to_string(n++);
    const fs::path out = d.path() / ("out" + tag);
    const std::string so = d.str("stdout" + tag), se = d.str("stderr" + tag);
    if (pre_existing) fs::create_directories(out);
    const std::string cmd = std::string("\"") + OSTEOMAP_EXE + "\" --quiet " + args + " --out " +
                            q(out.string()) + " >" + q(so) + " 2>" + q(se);
    const int status = std::system(cmd.c_str());
    const int rc = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    const std::string err = read_text(se), std_out = read_text(so);
    fs::remove(so);
    fs::remove(se);
    INFO("osteomap --quiet " << args << (pre_existing ? " (output folder exists)" : ""));
    INFO("stderr: " << err);
    INFO("stdout: " << std_out);
    CHECK(rc == 2);
    CHECK(std_out.empty());
    CHECK(!err.empty());
    CHECK(std::count(err.begin(), err.end(), '\n') == 1);
    CHECK((!err.empty() && err.back() == '\n'));
    for (const auto& s : needles) CHECK_THAT(err, Contains(s));
    if (pre_existing) {
      CHECK(fs::is_directory(out));
      CHECK(fs::is_empty(out));
    } else {
      CHECK(!fs::exists(out));
    }
    // Nor anything beside it (no temporary file in the parent folder).
    for (const auto& e : fs::directory_iterator(d.path())) {
      const std::string name = e.path().filename().string();
      CHECK((name.rfind("in_", 0) == 0 || name.rfind("out", 0) == 0));
    }
    fs::remove_all(out);
  }
}

}  // namespace

TEST_CASE("cli errors: corrupt or inconsistent input files", "[cli]") {
  TempDir d("cli_err");
  const LabelVolume mask = small_mask();
  const std::string good = d.str("in_good.nii.gz");
  io::write_labels(good, mask);

  SECTION("a truncated .nii.gz") {
    const std::string p = d.str("in_cut.nii.gz");
    const std::string b = read_text(good);
    REQUIRE(b.size() > 100);
    write_text(p, b.substr(0, b.size() / 2));
    expect_bad_input(d, "mesh --labels " + q(p), {p, "truncated"});
  }
  SECTION("a file with wrong magic") {
    const std::string p = d.str("in_magic.nii");
    io::write_labels(p, mask);
    patch(p, 344, "xyz");
    expect_bad_input(d, "mesh --labels " + q(p), {p, "magic"});
  }
  SECTION("a text file named .nii.gz") {
    const std::string p = d.str("in_text.nii.gz");
    write_text(p, std::string(2000, 'x'));
    expect_bad_input(d, "mesh --labels " + q(p), {p});
  }
  SECTION("a float mask with fractional labels") {
    ImageVolume img(mask.grid);
    for (std::size_t i = 0; i < img.data.size(); ++i) img.data[i] = float(mask.data[i]);
    img.at(4, 4, 4) = 2.5f;
    const std::string p = d.str("in_fractional.nii.gz");
    io::write_image(p, img, io::NiftiDatatype::Float32);
    expect_bad_input(d, "mesh --labels " + q(p), {p, "2.5", "not an integer label"});
  }
  SECTION("a label absent from the mask (--only 99)") {
    expect_bad_input(d, "mesh --labels " + q(good) + " --only 99", {good, "label 99"});
    expect_bad_input(d, "mesh --labels " + q(good) + " --only 5,99", {"label 99"});
  }
  SECTION("a mask without any non-zero label") {
    const std::string p = d.str("in_empty.nii.gz");
    io::write_labels(p, LabelVolume(mask.grid));
    expect_bad_input(d, "mesh --labels " + q(p), {p, "no non-zero label"});
  }
  SECTION("an image on a different grid (--image)") {
    const std::string img_path = d.str("in_image.nii.gz");
    io::write_image(img_path,
                    ImageVolume(Grid::axis_aligned({12, 10, 9}, Vec3(1.2, 1.0, 0.8), Vec3(-5, 3, 7))));
    expect_bad_input(d, "mesh --labels " + q(good) + " --image " + q(img_path),
                     {img_path, good, "different grids"});
    // Same dimensions, shifted by 0.5 mm.
    const std::string moved = d.str("in_moved.nii.gz");
    io::write_image(moved,
                    ImageVolume(Grid::axis_aligned({12, 10, 8}, Vec3(1.2, 1.0, 0.8), Vec3(-5, 3.5, 7))));
    expect_bad_input(d, "mesh --labels " + q(good) + " --image " + q(moved), {moved, "different grids"});
  }
  SECTION("a NaN or zero voxel spacing (pixdim) in the header") {
    const std::string nan_p = d.str("in_nan_pixdim.nii");
    io::write_labels(nan_p, mask);
    const float nan = std::numeric_limits<float>::quiet_NaN(), zero = 0.0f;
    patch(nan_p, 76 + 4 * 1, &nan);  // pixdim[1]
    expect_bad_input(d, "mesh --labels " + q(nan_p), {nan_p, "pixdim[1]", "nan"});
    const std::string zero_p = d.str("in_zero_pixdim.nii");
    io::write_labels(zero_p, mask);
    patch(zero_p, 76 + 4 * 3, &zero);  // pixdim[3]
    expect_bad_input(d, "mesh --labels " + q(zero_p), {zero_p, "pixdim[3] = 0"});
    // The same header problem in the --image file.
    const std::string img = d.str("in_zero_pixdim_img.nii");
    io::write_image(img, ImageVolume(mask.grid));
    patch(img, 76 + 4 * 2, &zero);
    expect_bad_input(d, "mesh --labels " + q(good) + " --image " + q(img), {img, "pixdim[2] = 0"});
  }
  SECTION("a missing file") {
    const std::string p = d.str("in_missing.nii.gz");
    expect_bad_input(d, "mesh --labels " + q(p), {p});
    expect_bad_input(d, "mesh --labels " + q(good) + " --image " + q(p), {p});
    expect_bad_input(d, "mesh --labels " + q(d.str()), {d.str()});  // a folder
  }
}

TEST_CASE("cli errors: bad options", "[cli]") {
  TempDir d("cli_opt");
  const std::string good = d.str("in_good.nii.gz");
  io::write_labels(good, small_mask());
  const std::string m = "mesh --labels " + q(good);

  SECTION("an unknown --convention") {
    expect_bad_input(d, m + " --convention vrese", {"--convention", "vrese"});
  }
  SECTION("an unknown --format") {
    expect_bad_input(d, m + " --format stl", {"--format", "stl"});
    expect_bad_input(d, m + " --format ply,stl", {"--format", "stl"});
    expect_bad_input(d, m + " --format ply,", {"--format"});
  }
  SECTION("a bad value of an extraction option") {
    expect_bad_input(d, m + " --sigma 9", {"--sigma"});
    expect_bad_input(d, m + " --decimate 2", {"--decimate"});
    expect_bad_input(d, m + " --only L3", {"--only"});
  }
  SECTION("an unknown option, a missing required option, a bad --threads") {
    expect_bad_input(d, m + " --bogus", {"--bogus"});
    expect_bad_input(d, "--bogus " + m, {});
    expect_bad_input(d, "mesh", {"--labels"});
    expect_bad_input(d, "--threads -1 " + m, {"--threads"});
    expect_bad_input(d, "frobnicate " + m, {});
  }
  SECTION("without --quiet the error is the last line of stderr, after the progress") {
    const fs::path out = d.path() / "out_loud";
    const std::string se = d.str("stderr_loud");
    const std::string cmd = std::string("\"") + OSTEOMAP_EXE + "\" " + m + " --only 99 --out " +
                            q(out.string()) + " >/dev/null 2>" + q(se);
    const int status = std::system(cmd.c_str());
    REQUIRE(WIFEXITED(status));
    CHECK(WEXITSTATUS(status) == 2);
    const std::string err = read_text(se);
    fs::remove(se);
    INFO(err);
    REQUIRE(err.size() > 1);
    const std::size_t last = err.rfind('\n', err.size() - 2);
    const std::string last_line = err.substr(last == std::string::npos ? 0 : last + 1);
    CHECK_THAT(last_line, Contains("osteomap: error: " + good));
    CHECK_THAT(last_line, Contains("label 99"));
    CHECK(!fs::exists(out));
  }
}
