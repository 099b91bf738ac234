// DICOM series in (io/dicom.h): the real Siemens CT of ../shared/data against its dcm2niix conversion, then
// small series this test writes itself with GDCM (gdcm::Writer): read back exactly (voxels and the affine
// from the positions and orientation written, an oblique one too), and every bad series refused with its
// message.
#include <gdcmDataElement.h>
#include <gdcmFile.h>
#include <gdcmFragment.h>
#include <gdcmReader.h>
#include <gdcmSequenceOfFragments.h>
#include <gdcmTrace.h>
#include <gdcmTransferSyntax.h>
#include <gdcmWriter.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <numeric>
#include <string>
#include <vector>

#include "osteomap/core/errors.h"
#include "osteomap/core/volume.h"
#include "osteomap/io/dicom.h"
#include "osteomap/io/nifti.h"
#include "support.h"

using Catch::Matchers::Contains;
using osteomap::ImageVolume;
using osteomap::InvalidInput;
using osteomap::IoError;
using osteomap::Vec3;
using osteomap::test::TempDir;
namespace io = osteomap::io;
namespace fs = std::filesystem;

namespace {

//! One slice to write: its geometry (DICOM LPS, mm) and pixels.
struct SliceSpec {
  std::string series_uid = "1.2.826.0.1.3680043.2.1125.1.1";
  std::string description = "synthetic";
  int instance = 1;
  unsigned rows = 5, cols = 4;
  std::array<double, 3> position{0, 0, 0};
  std::array<double, 6> orientation{1, 0, 0, 0, 1, 0};
  double row_spacing = 0.8, col_spacing = 0.6;  // PixelSpacing = row\column spacing
  double slope = 1.0, intercept = -1024.0;
  std::vector<std::int16_t> pixels;  // rows × cols, row-major (stored values)
};

//! A string element (padded to even length as DICOM requires).
void put(gdcm::DataSet& ds, std::uint16_t group, std::uint16_t element, gdcm::VR vr, std::string value) {
  if (value.size() % 2) value += vr == gdcm::VR::UI ? '\0' : ' ';
  gdcm::DataElement de(gdcm::Tag(group, element));
  de.SetVR(vr);
  de.SetByteValue(value.data(), std::uint32_t(value.size()));
  ds.Replace(de);
}

//! An unsigned short element (US), little endian.
void put_us(gdcm::DataSet& ds, std::uint16_t group, std::uint16_t element, std::uint16_t value) {
  gdcm::DataElement de(gdcm::Tag(group, element));
  de.SetVR(gdcm::VR::US);
  const char bytes[2] = {char(value & 0xff), char(value >> 8)};
  de.SetByteValue(bytes, 2);
  ds.Replace(de);
}

//! Backslash-separated decimal strings (DS) at full precision.
std::string ds_list(const double* v, int n) {
  std::string out;
  for (int i = 0; i < n; ++i) {
    char b[32];
    std::snprintf(b, sizeof b, "%.10g", v[i]);
    out += (i ? "\\" : "") + std::string(b);
  }
  return out;
}

//! One CT slice, explicit VR little endian, every element written here (gdcm::Writer fills the file meta).
//! (gdcm::ImageWriter would rewrite ImagePositionPatient from its own origin, which it keeps 2D.)
void write_slice(const fs::path& file, const SliceSpec& s) {
  gdcm::Writer w;
  gdcm::File& f = w.GetFile();
  f.GetHeader().SetDataSetTransferSyntax(gdcm::TransferSyntax::ExplicitVRLittleEndian);
  gdcm::DataSet& ds = f.GetDataSet();
  put(ds, 0x0008, 0x0016, gdcm::VR::UI, "1.2.840.10008.5.1.4.1.1.2");  // CT Image Storage
  put(ds, 0x0008, 0x0018, gdcm::VR::UI, s.series_uid + "." + std::to_string(s.instance));
  put(ds, 0x0008, 0x0060, gdcm::VR::CS, "CT");
  put(ds, 0x0008, 0x103e, gdcm::VR::LO, s.description);
  put(ds, 0x0020, 0x000d, gdcm::VR::UI, "1.2.826.0.1.3680043.2.1125.9");
  put(ds, 0x0020, 0x000e, gdcm::VR::UI, s.series_uid);
  put(ds, 0x0020, 0x0013, gdcm::VR::IS, std::to_string(s.instance));
  const double spacing[2] = {s.row_spacing, s.col_spacing};
  put(ds, 0x0020, 0x0032, gdcm::VR::DS, ds_list(s.position.data(), 3));
  put(ds, 0x0020, 0x0037, gdcm::VR::DS, ds_list(s.orientation.data(), 6));
  put(ds, 0x0028, 0x0030, gdcm::VR::DS, ds_list(spacing, 2));
  put_us(ds, 0x0028, 0x0002, 1);
  put(ds, 0x0028, 0x0004, gdcm::VR::CS, "MONOCHROME2");
  put_us(ds, 0x0028, 0x0010, std::uint16_t(s.rows));
  put_us(ds, 0x0028, 0x0011, std::uint16_t(s.cols));
  put_us(ds, 0x0028, 0x0100, 16);
  put_us(ds, 0x0028, 0x0101, 16);
  put_us(ds, 0x0028, 0x0102, 15);
  put_us(ds, 0x0028, 0x0103, 1);
  put(ds, 0x0028, 0x1052, gdcm::VR::DS, ds_list(&s.intercept, 1));
  put(ds, 0x0028, 0x1053, gdcm::VR::DS, ds_list(&s.slope, 1));
  gdcm::DataElement pixels(gdcm::Tag(0x7fe0, 0x0010));
  pixels.SetVR(gdcm::VR::OW);
  pixels.SetByteValue(reinterpret_cast<const char*>(s.pixels.data()), std::uint32_t(s.pixels.size() * 2));
  ds.Replace(pixels);
  w.SetFileName(file.string().c_str());
  REQUIRE(w.Write());
}

//! A series of nz slices at positions origin + k·step (k = 0 … nz−1), pixel value 100·k + 10·r + c − 1000 of
//! row r, column c. Files are named so that name order is not position order, InstanceNumbers run backwards.
std::vector<SliceSpec> series(int nz, std::array<double, 3> origin, std::array<double, 3> step,
                              std::array<double, 6> orientation = {1, 0, 0, 0, 1, 0}) {
  std::vector<SliceSpec> out;
  for (int k = 0; k < nz; ++k) {
    SliceSpec s;
    s.instance = nz - k;
    s.orientation = orientation;
    for (int a = 0; a < 3; ++a)
      s.position[std::size_t(a)] = origin[std::size_t(a)] + k * step[std::size_t(a)];
    s.slope = k % 2 ? 2.0 : 1.0;  // per-slice rescale, applied per slice
    s.pixels.resize(std::size_t(s.rows) * s.cols);
    for (unsigned r = 0; r < s.rows; ++r)
      for (unsigned c = 0; c < s.cols; ++c)
        s.pixels[r * s.cols + c] = std::int16_t(100 * k + 10 * r + c - 1000);
    out.push_back(s);
  }
  return out;
}

void write_series(const fs::path& dir, const std::vector<SliceSpec>& slices,
                  const std::string& prefix = "im") {
  fs::create_directories(dir);
  const std::size_t n = slices.size();
  for (std::size_t k = 0; k < n; ++k) {
    // Scrambled names: slice k is written as file (k * 7 + 3) mod n (n coprime with 7 in these tests).
    const std::size_t name = (k * 7 + 3) % n;
    write_slice(dir / (prefix + std::to_string(name)), slices[k]);
  }
}

//! The RAS+ world position that dcm2niix gives voxel (i, j, k): pixel (column i, row rows−1−j) of slice k.
Vec3 expected_world(const SliceSpec& s, std::int64_t i, std::int64_t j) {
  const Vec3 r(s.orientation[0], s.orientation[1], s.orientation[2]);
  const Vec3 c(s.orientation[3], s.orientation[4], s.orientation[5]);
  const Vec3 p(s.position[0], s.position[1], s.position[2]);
  const Vec3 lps =
      p + double(i) * s.col_spacing * r + double(std::int64_t(s.rows) - 1 - j) * s.row_spacing * c;
  return Vec3(-lps[0], -lps[1], lps[2]);
}

//! Checks every voxel and voxel position of a volume read from `slices` (given in position order).
void check_exact(const ImageVolume& v, const std::vector<SliceSpec>& slices) {
  const SliceSpec& s0 = slices.front();
  REQUIRE(v.grid.nx() == s0.cols);
  REQUIRE(v.grid.ny() == s0.rows);
  REQUIRE(v.grid.nz() == std::int64_t(slices.size()));
  double worst = 0;
  for (std::int64_t k = 0; k < v.grid.nz(); ++k) {
    const SliceSpec& s = slices[std::size_t(k)];
    for (std::int64_t j = 0; j < v.grid.ny(); ++j)
      for (std::int64_t i = 0; i < v.grid.nx(); ++i) {
        const std::int64_t r = std::int64_t(s.rows) - 1 - j;
        const double stored = s.pixels[std::size_t(r * s.cols + i)];
        INFO("voxel " << i << "," << j << "," << k);
        REQUIRE(v.at(i, j, k) == float(stored * s.slope + s.intercept));
        worst = std::max(worst, (v.grid.to_world(i, j, k) - expected_world(s, i, j)).norm());
      }
  }
  CHECK(worst < 1e-4);  // DS strings carry the positions to ~1e-6 mm
}

void quiet() {
  gdcm::Trace::WarningOff();
}

}  // namespace

TEST_CASE("dicom: the real CT series gives the voxels and affine of its dcm2niix conversion",
          "[dicom][realdata]") {
  const std::string dir = osteomap::test::shared_file("totalsegmentator/example_ct_dicom");
  const std::string nii = osteomap::test::shared_file("totalsegmentator/example_ct_dicom_converted.nii.gz");
  if (dir.empty() || nii.empty()) return;
  io::DicomSeriesInfo info;
  const ImageVolume d = io::read_dicom_series(dir, {}, &info);
  const ImageVolume n = io::read_image(nii);
  CHECK(info.slices == 20);
  CHECK(info.skipped_files == 0);
  CHECK(info.rescale_slope == 1.0);
  CHECK(info.rescale_intercept == -1024.0);
  CHECK_THAT(info.transfer_syntax, Contains("1.2.840.10008.1.2.4.90"));  // JPEG 2000 (lossless only)
  CHECK(std::abs(info.slice_spacing_mm - 2.0) < 1e-9);
  // The grids coincide: same dimensions, affines within 0.01 mm at every corner voxel.
  REQUIRE(d.grid.dims() == n.grid.dims());
  CHECK(d.grid.describe_difference(n.grid, 0.01).empty());
  const Eigen::Matrix4d diff = d.grid.index_to_world() - n.grid.index_to_world();
  CHECK(diff.cwiseAbs().maxCoeff() < 1e-3);
  // Same HU everywhere.
  REQUIRE(d.data.size() == n.data.size());
  std::size_t differ = 0;
  for (std::size_t v = 0; v < d.data.size(); ++v) differ += d.data[v] != n.data[v];
  CHECK(differ == 0);
  // read_image dispatches the folder, and one file of the series reads the whole series.
  const ImageVolume via_read_image = io::read_image(dir);
  CHECK(via_read_image.data == d.data);
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir)) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  REQUIRE(io::is_dicom_input(files[7].string()));
  const ImageVolume via_file = io::read_image(files[7].string());
  CHECK(via_file.data == d.data);
  CHECK(via_file.grid.same_as(d.grid, 0.0));
  const auto list = io::list_dicom_series(dir);
  REQUIRE(list.size() == 1);
  CHECK(list[0].files == 20);
}

TEST_CASE("dicom: a synthetic series is read back exactly, axial and oblique", "[dicom]") {
  quiet();
  TempDir t("dicom");
  SECTION("axial, slices given in scrambled file and instance order") {
    const auto s = series(5, {-10.5, 20.25, -30}, {0, 0, 2.5});
    write_series(t.path() / "ax", s);
    io::DicomSeriesInfo info;
    const ImageVolume v = io::read_dicom_series(t.str("ax"), {}, &info);
    check_exact(v, s);
    CHECK(info.slices == 5);
    CHECK(info.rescale_varies);
    CHECK(info.series.uid == s[0].series_uid);
    // Voxel (0,0,0) is the last row of the first slice: x, y negated (LPS → RAS).
    CHECK((v.grid.to_world(0, 0, 0) - Vec3(10.5, -20.25 - 4 * 0.8, -30)).norm() < 1e-9);
  }
  SECTION("oblique orientation, slices stacked along its normal, descending positions") {
    const double a = 0.3, b = 0.2;  // rotations about z then x
    const Vec3 r(std::cos(a), std::sin(a), 0);
    const Vec3 c0(-std::sin(a), std::cos(a), 0);
    const Vec3 c = (std::cos(b) * c0 + std::sin(b) * Vec3(0, 0, 1)).normalized();
    const Vec3 n = r.cross(c);
    const double spacing = -1.75;  // written from the top down
    const auto s = series(8, {3, -4, 5}, {spacing * n[0], spacing * n[1], spacing * n[2]},
                          {r[0], r[1], r[2], c[0], c[1], c[2]});
    write_series(t.path() / "obl", s);
    const ImageVolume v = io::read_dicom_series(t.str("obl"));
    std::vector<SliceSpec> ascending(s.rbegin(), s.rend());  // sorted along +n
    check_exact(v, ascending);
    CHECK(std::abs(v.grid.spacing()[2] - 1.75) < 1e-5);
  }
  SECTION("a file that is not DICOM beside the slices is skipped") {
    const auto s = series(3, {0, 0, 0}, {0, 0, 1});
    write_series(t.path() / "mixed", s);
    std::ofstream(t.path() / "mixed" / "README.txt") << "scanner notes\n";
    io::DicomSeriesInfo info;
    check_exact(io::read_dicom_series(t.str("mixed"), {}, &info), s);
    CHECK(info.skipped_files == 1);
  }
}

TEST_CASE("dicom: bad series are refused with a message naming the folder and the problem", "[dicom]") {
  quiet();
  TempDir t("dicom_bad");
  auto refuse = [&](const std::string& dir, const std::string& what) {
    INFO(dir);
    try {
      io::read_dicom_series(dir);
      FAIL("read " << dir);
    } catch (const osteomap::Error& e) {
      CHECK_THAT(e.what(), Contains(dir));
      CHECK_THAT(e.what(), Contains(what));
      CHECK(std::string(e.what()).find('\n') == std::string::npos);
    }
  };
  SECTION("missing slice") {
    auto s = series(7, {0, 0, 0}, {0, 0, 2});
    s.erase(s.begin() + 3);
    write_series(t.path() / "gap", s);
    refuse(t.str("gap"), "missing slice(s) between");
    refuse(t.str("gap"), "a gap of 4 mm where the median spacing is 2 mm");
  }
  SECTION("uneven spacing beyond the tolerance, accepted with a larger one") {
    auto s = series(5, {0, 0, 0}, {0, 0, 2});
    s[4].position[2] = 8.5;  // steps 2, 2, 2, 2.5
    write_series(t.path() / "uneven", s);
    refuse(t.str("uneven"), "uneven slice spacing: 2.5 mm");
    refuse(t.str("uneven"), "tolerance 1% of it");
    io::DicomReadOptions o;
    o.spacing_tolerance = 0.3;
    CHECK(io::read_dicom_series(t.str("uneven"), o).grid.nz() == 5);
  }
  SECTION("two series: listed, and chosen by one of their files or by UID") {
    auto a = series(3, {0, 0, 0}, {0, 0, 1});
    auto b = series(5, {0, 0, 0}, {0, 0, 3});
    for (auto& s : b) {
      s.series_uid = "1.2.826.0.1.3680043.2.1125.1.2";
      s.description = "second";
    }
    write_series(t.path() / "two", a, "a");
    write_series(t.path() / "two", b, "b");
    refuse(t.str("two"), "holds 2 series");
    refuse(t.str("two"), "1.2.826.0.1.3680043.2.1125.1.2 \"second\" CT, 5 files");
    refuse(t.str("two"), "give one file of the series");
    check_exact(io::read_image((t.path() / "two" / "b0").string()), b);
    io::DicomReadOptions o;
    o.series_uid = a[0].series_uid;
    check_exact(io::read_dicom_series(t.str("two"), o), a);
  }
  SECTION("gantry tilt") {
    auto s = series(4, {0, 0, 0}, {0, 0.35, 2});  // 10 degrees
    write_series(t.path() / "tilt", s);
    refuse(t.str("tilt"), "gantry tilt of 9.93 degrees");
  }
  SECTION("slices not parallel") {
    auto s = series(3, {0, 0, 0}, {0, 0, 2});
    const double a = 0.05;
    s[1].orientation = {1, 0, 0, 0, std::cos(a), std::sin(a)};
    write_series(t.path() / "notparallel", s);
    refuse(t.str("notparallel"), "slices are not parallel");
  }
  SECTION("mismatched rows") {
    auto s = series(3, {0, 0, 0}, {0, 0, 2});
    s[2].rows = 6;
    s[2].pixels.resize(6 * s[2].cols, 0);
    write_series(t.path() / "rows", s);
    refuse(t.str("rows"), "slices of different sizes are not one volume");
  }
  SECTION("mismatched pixel spacing") {
    auto s = series(3, {0, 0, 0}, {0, 0, 2});
    s[0].col_spacing = 0.7;
    write_series(t.path() / "spacing", s);
    refuse(t.str("spacing"), "slices of different pixel sizes are not one volume");
  }
  SECTION("two slices at one position") {
    auto s = series(3, {0, 0, 0}, {0, 0, 2});
    s[2].position = s[1].position;
    write_series(t.path() / "dup", s);
    refuse(t.str("dup"), "lie at the same position");
  }
  SECTION("empty folder, a folder without DICOM, a missing folder") {
    fs::create_directories(t.path() / "empty");
    refuse(t.str("empty"), "empty folder");
    fs::create_directories(t.path() / "text");
    std::ofstream(t.path() / "text" / "a.txt") << "not dicom";
    std::ofstream(t.path() / "text" / "b.nii") << "not dicom either";
    refuse(t.str("text"), "no DICOM image among its 2 files");
    CHECK_THROWS_AS(io::read_dicom_series(t.str("absent")), IoError);
  }
  SECTION("the memory budget is checked before the volume is allocated") {
    write_series(t.path() / "mem", series(3, {0, 0, 0}, {0, 0, 2}));
    ::setenv("OSTEOMAP_MAX_MEMORY_MB", "0.000001", 1);
    try {
      io::read_dicom_series(t.str("mem"));
      ::unsetenv("OSTEOMAP_MAX_MEMORY_MB");
      FAIL("read under a 1-byte budget");
    } catch (const InvalidInput& e) {
      ::unsetenv("OSTEOMAP_MAX_MEMORY_MB");
      CHECK_THAT(e.what(), Contains("GiB in memory (4x5x3 voxels of 4 bytes)"));
    }
  }
}

TEST_CASE("dicom: undecodable pixel data is an IoError naming the file and the transfer syntax", "[dicom]") {
  quiet();
  TempDir t("dicom_undecodable");
  auto s = series(3, {0, 0, 0}, {0, 0, 2});
  write_series(t.path() / "s", s);
  // Replace one slice by a JPEG 2000 one whose code stream is garbage: the header reads, the pixels do not.
  const fs::path victim = t.path() / "s" / "im1";
  {
    gdcm::Reader r;
    r.SetFileName(victim.string().c_str());
    REQUIRE(r.Read());
    gdcm::File& f = r.GetFile();
    f.GetHeader().SetDataSetTransferSyntax(gdcm::TransferSyntax::JPEG2000Lossless);
    gdcm::SmartPointer<gdcm::SequenceOfFragments> fragments = new gdcm::SequenceOfFragments;
    gdcm::Fragment frag;
    const std::string garbage = "not a JPEG 2000 code stream";
    frag.SetByteValue(garbage.data(), std::uint32_t(garbage.size()));
    fragments->AddFragment(frag);
    gdcm::DataElement pixels(gdcm::Tag(0x7fe0, 0x0010));
    pixels.SetVR(gdcm::VR::OB);
    pixels.SetValue(*fragments);
    f.GetDataSet().Replace(pixels);
    f.GetHeader().Clear();
    gdcm::Writer w;
    w.SetFile(f);
    w.SetFileName(victim.string().c_str());
    REQUIRE(w.Write());
  }
  try {
    io::read_dicom_series(t.str("s"));
    FAIL("read a slice with a broken code stream");
  } catch (const IoError& e) {
    CHECK_THAT(e.what(), Contains(t.str("s") + ": im1: GDCM cannot"));
    CHECK_THAT(e.what(), Contains("transfer syntax 1.2.840.10008.1.2.4.90"));
  }
}

TEST_CASE("dicom: one slice is a volume one SliceThickness deep; NIfTI names are never taken for DICOM",
          "[dicom]") {
  quiet();
  TempDir t("dicom_one");
  const auto s = series(1, {1, 2, 3}, {0, 0, 0});
  write_series(t.path() / "one", s);
  const ImageVolume v = io::read_dicom_series(t.str("one"));
  check_exact(v, s);
  CHECK(v.grid.spacing()[2] == 1.0);  // no SliceThickness written
  // A file with the DICOM preamble named .nii is read as NIfTI (and refused as such), not as DICOM.
  fs::copy_file(t.path() / "one" / "im0", t.path() / "fake.nii");
  CHECK(io::is_dicom_input((t.path() / "one" / "im0").string()));
  CHECK_FALSE(io::is_dicom_input(t.str("fake.nii")));
  CHECK_THROWS_AS(io::read_image(t.str("fake.nii")), IoError);
}
