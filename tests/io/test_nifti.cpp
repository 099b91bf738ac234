// NIfTI reading and writing: round trips of every datatype, the affine rule, hand-made headers with the
// byte offsets of nifti1.h / nifti2.h, bad files, and the real volumes of ../shared/data.
#include <zlib.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "osteomap/core/errors.h"
#include "osteomap/core/parallel.h"
#include "osteomap/core/volume.h"
#include "osteomap/io/nifti.h"
#include "support.h"

using Catch::Matchers::Contains;
using osteomap::Grid;
using osteomap::ImageVolume;
using osteomap::Index3;
using osteomap::InvalidInput;
using osteomap::IoError;
using osteomap::LabelVolume;
using osteomap::Mat4;
using osteomap::Vec3;
using osteomap::io::NiftiDatatype;
using osteomap::io::NiftiInfo;
using osteomap::test::TempDir;
namespace io = osteomap::io;
namespace fs = std::filesystem;

namespace {

// ---------------------------------------------------------------------------------------------- file helpers

std::vector<char> read_bytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::vector<char>(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

void write_bytes(const std::string& path, const std::vector<char>& b) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(b.data(), std::streamsize(b.size()));
}

//! Writes `b` gzip-compressed (one member, zlib's default level).
void write_gz(const std::string& path, const std::vector<char>& b) {
  gzFile f = gzopen(path.c_str(), "wb");
  REQUIRE(f != nullptr);
  REQUIRE(gzwrite(f, b.data(), unsigned(b.size())) == int(b.size()));
  REQUIRE(gzclose(f) == Z_OK);
}

//! The decompressed bytes of a .gz file (plain bytes of any other file).
std::vector<char> read_gz(const std::string& path) {
  gzFile f = gzopen(path.c_str(), "rb");
  REQUIRE(f != nullptr);
  std::vector<char> out;
  char buf[1 << 16];
  for (int n; (n = gzread(f, buf, sizeof buf)) > 0;) out.insert(out.end(), buf, buf + n);
  int err = Z_OK;
  gzerror(f, &err);
  REQUIRE(err == Z_OK);
  gzclose(f);
  return out;
}

std::vector<std::string> dir_entries(const TempDir& d) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(d.path())) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

template <class T>
T get_at(const std::vector<char>& b, std::size_t off) {
  T v;
  std::memcpy(&v, b.data() + off, sizeof v);
  return v;
}

template <class T>
void set_at(std::vector<char>& b, std::size_t off, T v) {
  std::memcpy(b.data() + off, &v, sizeof v);
}

// ----------------------------------------------------------------------------------------- hand-made headers

//! A NIfTI-1 (348-byte) or NIfTI-2 (540-byte) single-file image assembled byte by byte, little- or
//! big-endian.
struct HandNifti {
  int version = 1;
  bool big_endian = false;
  std::array<std::int64_t, 8> dim{3, 2, 3, 4, 1, 1, 1, 1};
  int datatype = 4;  // DT_INT16
  int bitpix = 16;
  std::array<double, 8> pixdim{1, 1, 1, 1, 1, 0, 0, 0};
  double scl_slope = 0, scl_inter = 0;
  int qform_code = 0, sform_code = 0;
  std::array<double, 3> quatern{0, 0, 0}, qoffset{0, 0, 0};
  std::array<std::array<double, 4>, 3> srow{};
  std::string magic;                // "" = the standard one for the version
  std::vector<unsigned char> data;  // voxel bytes in little-endian order
  int elem_size = 2;                // for swapping `data` when big_endian
  int xyz_units = 2;                // NIFTI_UNITS_MM

  template <class T>
  void set_values(const std::vector<T>& v) {
    data.resize(v.size() * sizeof(T));
    std::memcpy(data.data(), v.data(), data.size());
    elem_size = int(sizeof(T));
  }

  std::vector<char> bytes() const {
    const bool v1 = version == 1;
    const std::size_t hdr = v1 ? 348 : 540, off = hdr + 4;
    std::vector<char> b(off, 0);
    auto put = [&](std::size_t at, auto value) {
      std::memcpy(b.data() + at, &value, sizeof value);
      if (big_endian) std::reverse(b.begin() + long(at), b.begin() + long(at + sizeof value));
    };
    put(0, std::int32_t(hdr));
    if (v1) {
      for (int d = 0; d < 8; ++d) put(40 + 2 * d, std::int16_t(dim[d]));
      put(70, std::int16_t(datatype));
      put(72, std::int16_t(bitpix));
      for (int d = 0; d < 8; ++d) put(76 + 4 * d, float(pixdim[d]));
      put(108, float(off));
      put(112, float(scl_slope));
      put(116, float(scl_inter));
      b[123] = char(xyz_units);  // xyzt_units (no time units)
      put(252, std::int16_t(qform_code));
      put(254, std::int16_t(sform_code));
      for (int q = 0; q < 3; ++q) put(256 + 4 * q, float(quatern[q]));
      for (int q = 0; q < 3; ++q) put(268 + 4 * q, float(qoffset[q]));
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 4; ++c) put(280 + 16 * r + 4 * c, float(srow[r][c]));
      const std::string m = magic.empty() ? std::string("n+1") : magic;
      std::memcpy(b.data() + 344, m.c_str(), std::min<std::size_t>(4, m.size() + 1));
    } else {
      const std::string m = magic.empty() ? std::string("n+2\0\r\n\032\n", 8) : magic;
      std::memcpy(b.data() + 4, m.data(), std::min<std::size_t>(8, m.size()));
      put(12, std::int16_t(datatype));
      put(14, std::int16_t(bitpix));
      for (int d = 0; d < 8; ++d) put(16 + 8 * d, std::int64_t(dim[d]));
      for (int d = 0; d < 8; ++d) put(104 + 8 * d, pixdim[d]);
      put(168, std::int64_t(off));
      put(176, scl_slope);
      put(184, scl_inter);
      put(344, std::int32_t(qform_code));
      put(348, std::int32_t(sform_code));
      for (int q = 0; q < 3; ++q) put(352 + 8 * q, quatern[q]);
      for (int q = 0; q < 3; ++q) put(376 + 8 * q, qoffset[q]);
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 4; ++c) put(400 + 32 * r + 8 * c, srow[r][c]);
      put(500, std::int32_t(xyz_units));  // xyzt_units
    }
    const std::size_t start = b.size();
    b.insert(b.end(), data.begin(), data.end());
    if (big_endian)
      for (std::size_t i = start; i + std::size_t(elem_size) <= b.size(); i += std::size_t(elem_size))
        std::reverse(b.begin() + long(i), b.begin() + long(i) + elem_size);
    return b;
  }

  std::string write(const TempDir& d, const std::string& name) const {
    const std::string p = d.str(name);
    write_bytes(p, bytes());
    return p;
  }
};

// 2×3×4 int16 voxels 0..23.
HandNifti small_int16() {
  HandNifti h;
  std::vector<std::int16_t> v(24);
  for (int i = 0; i < 24; ++i) v[std::size_t(i)] = std::int16_t(i);
  h.set_values(v);
  return h;
}

// --------------------------------------------------------------------------------------------------- volumes

//! Oblique, anisotropic affine whose entries are exactly representable in float32 (NIfTI-1 stores float).
Mat4 float_exact_oblique() {
  const double a = 0.3, b = -0.2;  // rotation angles about z and x
  Mat4 rz = Mat4::Identity(), rx = Mat4::Identity();
  rz.topLeftCorner<2, 2>() << std::cos(a), -std::sin(a), std::sin(a), std::cos(a);
  rx.block<2, 2>(1, 1) << std::cos(b), -std::sin(b), std::sin(b), std::cos(b);
  Mat4 m = rz * rx;
  m.col(0) *= 0.75;
  m.col(1) *= 1.25;
  m.col(2) *= 2.5;
  m.topRightCorner<3, 1>() = Vec3(-120.5, 33.25, -801.125);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = double(float(m(r, c)));
  return m;
}

ImageVolume make_image(const Grid& g, const std::vector<double>& pattern) {
  ImageVolume v(g);
  for (std::size_t i = 0; i < v.data.size(); ++i) v.data[i] = float(pattern[i % pattern.size()]);
  return v;
}

LabelVolume make_labels(const Grid& g, const std::vector<std::int32_t>& pattern) {
  LabelVolume v(g);
  for (std::size_t i = 0; i < v.data.size(); ++i) v.data[i] = pattern[i % pattern.size()];
  return v;
}

std::map<std::int32_t, std::int64_t> label_counts(const LabelVolume& v) {
  std::map<std::int32_t, std::int64_t> n;
  for (const auto x : v.data)
    if (x != 0) ++n[x];
  return n;
}

struct TypeCase {
  NiftiDatatype type;
  const char* name;
  int digits;  // std::numeric_limits<T>::digits; 0 for floating types
  bool is_signed;
};

const std::vector<TypeCase>& all_types() {
  static const std::vector<TypeCase> t = {
      {NiftiDatatype::UInt8, "UINT8", 8, false},    {NiftiDatatype::Int8, "INT8", 7, true},
      {NiftiDatatype::Int16, "INT16", 15, true},    {NiftiDatatype::UInt16, "UINT16", 16, false},
      {NiftiDatatype::Int32, "INT32", 31, true},    {NiftiDatatype::UInt32, "UINT32", 32, false},
      {NiftiDatatype::Int64, "INT64", 63, true},    {NiftiDatatype::UInt64, "UINT64", 64, false},
      {NiftiDatatype::Float32, "FLOAT32", 0, true}, {NiftiDatatype::Float64, "FLOAT64", 0, true}};
  return t;
}

//! Grey values that every path (float image → type → float) preserves exactly: the type's extremes that
//! float32 can hold, and a few small values.
std::vector<double> exact_image_values(const TypeCase& t) {
  if (t.digits == 0) return {0.0, -1024.0, 3.25, 1e30, -1e-30, 0.1f};
  const double top = std::ldexp(1.0, t.digits);
  const double hi = t.digits <= 24 ? top - 1 : top - std::ldexp(1.0, t.digits - 24);
  const double lo = t.is_signed ? -top : 0.0;
  std::vector<double> v = {lo, hi, 0.0, 1.0, 100.0};
  if (t.is_signed) v.push_back(-7.0);
  return v;
}

//! Labels that fit both int32 and the type (exactly, for float32).
std::vector<std::int32_t> exact_label_values(const TypeCase& t) {
  std::int64_t lo = std::numeric_limits<std::int32_t>::min(), hi = std::numeric_limits<std::int32_t>::max();
  if (t.type == NiftiDatatype::Float32) {
    lo = -(1 << 24);
    hi = 1 << 24;
  } else if (t.digits > 0 && t.digits < 31) {
    hi = (std::int64_t(1) << t.digits) - 1;
    lo = t.is_signed ? -(std::int64_t(1) << t.digits) : 0;
  } else if (!t.is_signed) {
    lo = 0;
  }
  return {std::int32_t(lo), std::int32_t(hi), 0, 1, 26, 33};
}

}  // namespace

// =============================================================================================== round trips

TEST_CASE("nifti: every writable datatype round-trips values and an oblique affine exactly", "[io]") {
  TempDir d("nifti_rt");
  const Grid g({3, 4, 5}, float_exact_oblique());
  for (const std::string ext : {".nii", ".nii.gz"}) {
    for (const TypeCase& t : all_types()) {
      SECTION(std::string("image ") + t.name + ext) {
        const std::string p = d.str(std::string("img_") + t.name + ext);
        const ImageVolume in = make_image(g, exact_image_values(t));
        io::write_image(p, in, t.type);
        NiftiInfo info;
        const ImageVolume out = io::read_image(p, &info);
        REQUIRE(out.grid.dims() == in.grid.dims());
        REQUIRE(out.grid.index_to_world() == in.grid.index_to_world());
        REQUIRE(out.data == in.data);
        REQUIRE(info.version == 1);
        REQUIRE(info.datatype == int(t.type));
        REQUIRE(info.datatype_name == t.name);
        REQUIRE(info.affine_source == "sform");
        REQUIRE(info.scl_slope == 1.0);
        REQUIRE(info.scl_inter == 0.0);
      }
      SECTION(std::string("labels ") + t.name + ext) {
        const std::string p = d.str(std::string("lab_") + t.name + ext);
        const LabelVolume in = make_labels(g, exact_label_values(t));
        io::write_labels(p, in, t.type);
        const LabelVolume out = io::read_labels(p);
        REQUIRE(out.grid.index_to_world() == in.grid.index_to_world());
        REQUIRE(out.data == in.data);
      }
    }
  }
}

TEST_CASE("nifti: written header has sform, matching qform, pixdim and mm units", "[io]") {
  TempDir d("nifti_hdr");
  const Grid g({3, 4, 5}, float_exact_oblique());
  const std::string p = d.str("a.nii");
  io::write_image(p, make_image(g, {1, 2, 3}), NiftiDatatype::Int16);
  std::vector<char> b = read_bytes(p);
  REQUIRE(b.size() == 352 + 60 * 2);
  REQUIRE(std::string(b.data() + 344, 3) == "n+1");
  REQUIRE(get_at<std::int16_t>(b, 70) == 4);      // datatype INT16
  REQUIRE(get_at<std::int16_t>(b, 252) == 1);     // qform_code scanner
  REQUIRE(get_at<std::int16_t>(b, 254) == 1);     // sform_code scanner
  REQUIRE(int(b[123] & 7) == 2);                  // xyz units mm
  REQUIRE(get_at<float>(b, 80) == Approx(0.75));  // pixdim[1]
  REQUIRE(get_at<float>(b, 84) == Approx(1.25));
  REQUIRE(get_at<float>(b, 88) == Approx(2.5));

  // With the sform switched off, the qform alone gives the same affine (to float precision), for a
  // right-handed affine and for a left-handed one (qfac = -1).
  Mat4 left = g.index_to_world();
  left.col(0) = -left.col(0);
  for (const Mat4& a : {g.index_to_world(), left}) {
    const std::string w = d.str("w.nii");
    io::write_image(w, make_image(Grid({3, 4, 5}, a), {1, 2, 3}), NiftiDatatype::Int16);
    std::vector<char> wb = read_bytes(w);
    set_at<std::int16_t>(wb, 254, 0);
    const std::string q = d.str("qform_only.nii");
    write_bytes(q, wb);
    NiftiInfo info;
    const ImageVolume v = io::read_image(q, &info);
    REQUIRE(info.affine_source == "qform");
    REQUIRE((v.grid.index_to_world() - a).cwiseAbs().maxCoeff() < 1e-4);
  }
}

TEST_CASE("nifti: an arbitrary double affine is kept to float32 precision", "[io]") {
  TempDir d("nifti_dbl");
  Mat4 a = Mat4::Identity();
  const double c = std::cos(0.123456789), s = std::sin(0.123456789);
  a.topLeftCorner<3, 3>() << 0.9765625 * c, 0, -2.0003 * s, 0, 0.9765625, 0, 0.9765625 * s, 0, 2.0003 * c;
  a.topRightCorner<3, 1>() = Vec3(249.5117, -61.5117, -804.5);
  const Grid g({4, 4, 4}, a);
  const std::string p = d.str("dbl.nii.gz");
  io::write_labels(p, make_labels(g, {0, 1}));
  const LabelVolume v = io::read_labels(p);
  REQUIRE((v.grid.index_to_world() - a).cwiseAbs().maxCoeff() < 1e-4);
  REQUIRE(v.grid.same_as(g, 1e-4));
}

TEST_CASE("nifti: integer output rounds to nearest", "[io]") {
  TempDir d("nifti_round");
  const Grid g = Grid::axis_aligned({6, 1, 1}, Vec3(1, 1, 1));
  const std::string p = d.str("r.nii");
  io::write_image(p, make_image(g, {1.4, 1.6, -1.5, 2.5, -0.4, 32767.4}), NiftiDatatype::Int16);
  REQUIRE(io::read_image(p).data == std::vector<float>{1, 2, -2, 3, 0, 32767});
}

TEST_CASE("nifti: a dimension over 32767 is written as NIfTI-2", "[io]") {
  TempDir d("nifti_v2");
  const Grid g = Grid::axis_aligned({40000, 1, 2}, Vec3(0.5, 1, 1), Vec3(1, 2, 3));
  LabelVolume in(g);
  for (std::size_t i = 0; i < in.data.size(); ++i) in.data[i] = std::int32_t(i % 7);
  for (const std::string ext : {".nii", ".nii.gz"}) {
    const std::string p = d.str("long" + ext);
    io::write_labels(p, in, NiftiDatatype::UInt8);
    NiftiInfo info;
    const LabelVolume out = io::read_labels(p, &info);
    REQUIRE(info.version == 2);
    REQUIRE(out.grid.index_to_world() == g.index_to_world());
    REQUIRE(out.data == in.data);
    // The single-file magic "n+2" (regression: niftilib wrote the pair magic "ni2", issue 17).
    const std::vector<char> b = read_gz(p);
    CHECK(std::string(b.data() + 4, 4) == std::string("n+2\0", 4));
  }
}

// ============================================================================================== header rules

TEST_CASE("nifti: scl_slope and scl_inter scale images, not labels", "[io]") {
  TempDir d("nifti_scl");
  HandNifti h = small_int16();
  h.scl_slope = 2.0;
  h.scl_inter = -1024.0;
  const std::string p = h.write(d, "scaled.nii");
  NiftiInfo info;
  const ImageVolume img = io::read_image(p, &info);
  REQUIRE(info.scl_slope == 2.0);
  REQUIRE(info.scl_inter == -1024.0);
  for (std::size_t i = 0; i < 24; ++i) REQUIRE(img.data[i] == float(2.0 * double(i) - 1024.0));
  NiftiInfo linfo;
  const LabelVolume lab = io::read_labels(p, &linfo);
  for (std::size_t i = 0; i < 24; ++i) REQUIRE(lab.data[i] == std::int32_t(i));
  REQUIRE(linfo.scl_slope == 1.0);

  SECTION("slope 0 means no scaling") {
    h.scl_slope = 0.0;
    const ImageVolume v = io::read_image(h.write(d, "slope0.nii"), &info);
    REQUIRE(v.data[5] == 5.0f);
    REQUIRE(info.scl_slope == 1.0);
    REQUIRE(info.scl_inter == 0.0);
  }
  SECTION("slope NaN means no scaling") {
    h.scl_slope = std::numeric_limits<double>::quiet_NaN();
    REQUIRE(io::read_image(h.write(d, "slopenan.nii")).data[5] == 5.0f);
  }
}

TEST_CASE("nifti: the sform is preferred over the qform", "[io]") {
  TempDir d("nifti_sform");
  HandNifti h = small_int16();
  h.sform_code = 2;  // aligned anatomical: any code > 0 counts
  h.srow = {{{0, 0, 2, -77}, {-1, 0, 0, 218}, {0, -1, 0, -808}}};
  h.qform_code = 1;
  h.quatern = {0, 0, 1};  // 180° about z: a different affine
  h.qoffset = {5, 6, 7};
  NiftiInfo info;
  const ImageVolume v = io::read_image(h.write(d, "both.nii"), &info);
  REQUIRE(info.affine_source == "sform");
  Mat4 want;
  want << 0, 0, 2, -77, -1, 0, 0, 218, 0, -1, 0, -808, 0, 0, 0, 1;
  REQUIRE(v.grid.index_to_world() == want);
}

TEST_CASE("nifti: the qform is used when sform_code is 0", "[io]") {
  TempDir d("nifti_qform");
  HandNifti h = small_int16();
  h.sform_code = 0;
  h.srow = {{{9, 0, 0, 1}, {0, 9, 0, 1}, {0, 0, 9, 1}}};  // ignored
  h.qform_code = 1;
  // 90° about +z: b = c = 0, d = sin 45°, a = cos 45°; qfac = -1 flips the third axis.
  h.quatern = {0, 0, std::sqrt(0.5)};
  h.qoffset = {10, 20, 30};
  h.pixdim = {-1, 2, 3, 4, 1, 0, 0, 0};
  NiftiInfo info;
  const ImageVolume v = io::read_image(h.write(d, "q.nii"), &info);
  REQUIRE(info.affine_source == "qform");
  // Columns: R·e0·2 = (0, 2, 0); R·e1·3 = (-3, 0, 0); R·e2·4·qfac = (0, 0, -4).
  Mat4 want;
  want << 0, -3, 0, 10, 2, 0, 0, 20, 0, 0, -4, 30, 0, 0, 0, 1;
  REQUIRE((v.grid.index_to_world() - want).cwiseAbs().maxCoeff() < 1e-6);
  REQUIRE((v.grid.to_world(1, 1, 1) - Vec3(7, 22, 26)).norm() < 1e-6);
}

TEST_CASE("nifti: diag(pixdim) is used when both codes are 0", "[io]") {
  TempDir d("nifti_pixdim");
  HandNifti h = small_int16();
  h.pixdim = {1, 0.5, 0.75, 3, 1, 0, 0, 0};
  h.qoffset = {10, 20, 30};  // ignored with qform_code 0
  NiftiInfo info;
  const ImageVolume v = io::read_image(h.write(d, "p.nii"), &info);
  REQUIRE(info.affine_source == "pixdim");
  Mat4 want = Mat4::Identity();
  want.diagonal() << 0.5, 0.75, 3, 1;
  REQUIRE(v.grid.index_to_world() == want);
}

TEST_CASE("nifti: an affine in metres or microns is read in millimetres", "[io]") {
  // Regression: xyzt_units was ignored, so a header in metres gave a world 1000x too small.
  TempDir d("nifti_units");
  for (int version : {1, 2}) {
    HandNifti h = small_int16();
    h.version = version;
    h.sform_code = 1;
    h.srow = {{{0.0005, 0, 0, 0.1}, {0, 0.00075, 0, -0.2}, {0, 0, 0.003, 0.05}}};  // metres
    h.xyz_units = 1;                                                               // NIFTI_UNITS_METER
    NiftiInfo info;
    const ImageVolume m = io::read_image(h.write(d, "m" + std::to_string(version) + ".nii"), &info);
    CHECK(info.spatial_units == "m");
    Mat4 want = Mat4::Identity();
    want.diagonal() << 0.5, 0.75, 3, 1;
    want.topRightCorner<3, 1>() = Vec3(100, -200, 50);
    CHECK((m.grid.index_to_world() - want).cwiseAbs().maxCoeff() < 1e-4);
    // Microns, from pixdim alone: 500 um = 0.5 mm.
    HandNifti u = small_int16();
    u.version = version;
    u.pixdim = {1, 500, 750, 3000, 1, 0, 0, 0};
    u.xyz_units = 3;  // NIFTI_UNITS_MICRON
    const LabelVolume l = io::read_labels(u.write(d, "u" + std::to_string(version) + ".nii"), &info);
    CHECK(info.spatial_units == "um");
    CHECK((l.grid.spacing() - Vec3(0.5, 0.75, 3)).norm() < 1e-9);
    // Unknown units (0) are millimetres, as every scanner and segmenter writes them.
    u.xyz_units = 0;
    const ImageVolume z = io::read_image(u.write(d, "z" + std::to_string(version) + ".nii"), &info);
    CHECK(info.spatial_units == "unknown");
    CHECK((z.grid.spacing() - Vec3(500, 750, 3000)).norm() < 1e-9);
    // What osteomap writes says mm, and reads back unchanged.
    io::write_image(d.str("w.nii"), m);
    const ImageVolume w = io::read_image(d.str("w.nii"), &info);
    CHECK(info.spatial_units == "mm");
    CHECK((w.grid.index_to_world() - want).cwiseAbs().maxCoeff() < 1e-4);
  }
}

TEST_CASE("nifti: big-endian NIfTI-1 and NIfTI-2 files are read", "[io]") {
  TempDir d("nifti_be");
  for (const int version : {1, 2}) {
    HandNifti h = small_int16();
    h.version = version;
    h.big_endian = true;
    h.sform_code = 1;
    h.srow = {{{-0.5, 0, 0, 100}, {0, 0.5, 0, -50}, {0, 0, 2, 7}}};
    h.scl_slope = 1.5;
    const std::string p = h.write(d, "be" + std::to_string(version) + ".nii");
    NiftiInfo info;
    const ImageVolume v = io::read_image(p, &info);
    REQUIRE(info.version == version);
    REQUIRE(v.grid.dims() == Index3{2, 3, 4});
    REQUIRE((v.grid.to_world(1, 2, 3) - Vec3(99.5, -49, 13)).norm() < 1e-12);
    for (std::size_t i = 0; i < 24; ++i) REQUIRE(v.data[i] == float(1.5 * double(i)));

    HandNifti f = h;
    f.datatype = 16;  // FLOAT32
    f.bitpix = 32;
    f.set_values(std::vector<float>{0.5f, -2.25f, 1e20f, 3,  4,  5,  6,  7,  8,  9,  10, 11,
                                    12,   13,     14,    15, 16, 17, 18, 19, 20, 21, 22, 23});
    f.scl_slope = 0;
    const ImageVolume fv = io::read_image(f.write(d, "bef" + std::to_string(version) + ".nii"));
    REQUIRE(fv.data[0] == 0.5f);
    REQUIRE(fv.data[1] == -2.25f);
    REQUIRE(fv.data[2] == 1e20f);
  }
}

TEST_CASE("nifti: integer and integral float labels of every read datatype", "[io]") {
  TempDir d("nifti_lab");
  HandNifti h = small_int16();
  h.datatype = 64;  // FLOAT64, as the VerSe masks
  h.bitpix = 64;
  std::vector<double> v(24, 0.0);
  v[3] = 20;
  v[23] = -5;
  h.set_values(v);
  const LabelVolume lab = io::read_labels(h.write(d, "f64.nii"));
  REQUIRE(lab.data[3] == 20);
  REQUIRE(lab.data[23] == -5);

  HandNifti u = small_int16();
  u.datatype = 768;  // UINT32 within int32
  u.bitpix = 32;
  std::vector<std::uint32_t> uv(24, 7);
  uv[0] = 2147483647u;
  u.set_values(uv);
  REQUIRE(io::read_labels(u.write(d, "u32.nii")).data[0] == 2147483647);
}

TEST_CASE("nifti: NaN and infinite grey values are kept (niftilib's loader would zero them)", "[io]") {
  TempDir d("nifti_nan");
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  const Grid g = Grid::axis_aligned({4, 1, 1}, Vec3(1, 1, 1));
  for (const NiftiDatatype t : {NiftiDatatype::Float32, NiftiDatatype::Float64}) {
    const std::string p = d.str("nan" + std::to_string(int(t)) + ".nii.gz");
    ImageVolume in(g);
    in.data = {nan, -inf, inf, 7.5f};
    io::write_image(p, in, t);
    const ImageVolume out = io::read_image(p);
    REQUIRE(std::isnan(out.data[0]));
    REQUIRE(out.data[1] == -inf);
    REQUIRE(out.data[2] == inf);
    REQUIRE(out.data[3] == 7.5f);
  }
}

TEST_CASE("nifti: a NIfTI-1 .hdr/.img pair (magic ni1) is read", "[io]") {
  TempDir d("nifti_pair");
  HandNifti h = small_int16();
  h.magic = "ni1";
  h.sform_code = 1;
  h.srow = {{{2, 0, 0, -10}, {0, 2, 0, -20}, {0, 0, 2, -30}}};
  std::vector<char> b = h.bytes();
  set_at<float>(b, 108, 0.0f);  // vox_offset: the voxels start the .img file
  write_bytes(d.str("pair.hdr"), std::vector<char>(b.begin(), b.begin() + 348));
  write_bytes(d.str("pair.img"), std::vector<char>(b.begin() + 352, b.end()));
  const ImageVolume v = io::read_image(d.str("pair.hdr"));
  REQUIRE(v.grid.dims() == Index3{2, 3, 4});
  REQUIRE((v.grid.to_world(1, 1, 1) - Vec3(-8, -18, -28)).norm() == 0.0);
  REQUIRE(v.data[23] == 23.0f);

  // The .img cut short: the message names the header the caller gave and the image file.
  write_bytes(d.str("pair.img"), std::vector<char>(b.begin() + 352, b.begin() + 352 + 10));
  REQUIRE_THROWS_WITH(
      io::read_image(d.str("pair.hdr")),
      Contains(d.str("pair.hdr") + ": truncated: expected 48 bytes of voxel data, found 10 in " +
               d.str("pair.img")));
}

// ================================================================================================= bad input

TEST_CASE("nifti: truncated .nii and .nii.gz files are IoError naming the file", "[io]") {
  TempDir d("nifti_trunc");
  const Grid g = Grid::axis_aligned({40, 40, 40}, Vec3(1, 1, 1));
  ImageVolume img(g);
  for (std::size_t i = 0; i < img.data.size(); ++i) img.data[i] = float(std::sin(0.37 * double(i)) * 1000.0);

  SECTION(".nii cut in the voxel data") {
    const std::string good = d.str("good.nii");
    io::write_image(good, img, NiftiDatatype::Float32);
    std::vector<char> b = read_bytes(good);
    REQUIRE(b.size() == 352 + 64000 * 4);
    b.resize(352 + 1000);
    const std::string p = d.str("cut.nii");
    write_bytes(p, b);
    REQUIRE_THROWS_AS(io::read_image(p), IoError);
    REQUIRE_THROWS_WITH(io::read_image(p),
                        Contains(p + ": truncated: expected 256000 bytes of voxel data, found 1000"));
  }
  SECTION(".nii.gz cut in the compressed stream") {
    const std::string good = d.str("good.nii.gz");
    io::write_image(good, img, NiftiDatatype::Float32);
    std::vector<char> b = read_bytes(good);
    REQUIRE(b.size() > 10000);
    b.resize(b.size() / 2);
    const std::string p = d.str("cut.nii.gz");
    write_bytes(p, b);
    REQUIRE_THROWS_AS(io::read_labels(p), IoError);
    REQUIRE_THROWS_WITH(io::read_image(p), Contains(p + ": truncated: expected 256000 bytes of voxel data"));
  }
  SECTION(".nii.gz cut inside the header") {
    const std::string good = d.str("good.nii.gz");
    io::write_image(good, img, NiftiDatatype::Float32);
    std::vector<char> b = read_bytes(good);
    b.resize(60);
    const std::string p = d.str("stub.nii.gz");
    write_bytes(p, b);
    REQUIRE_THROWS_AS(io::read_image(p), IoError);
    REQUIRE_THROWS_WITH(io::read_image(p), Contains(p + ":"));
  }
  SECTION(".nii.gz cut inside its gzip trailer (every voxel present, CRC unverifiable)") {
    const std::string good = d.str("good.nii.gz");
    io::write_image(good, img, NiftiDatatype::Float32);
    std::vector<char> b = read_bytes(good);
    b.resize(b.size() - 3);
    const std::string p = d.str("trailer.nii.gz");
    write_bytes(p, b);
    REQUIRE_THROWS_AS(io::read_image(p), IoError);
    REQUIRE_THROWS_WITH(io::read_image(p),
                        Contains(p + ": truncated: the gzip stream ends inside its trailer"));
  }
  SECTION(".nii.gz with a damaged byte fails zlib's check") {
    const std::string good = d.str("good.nii.gz");
    io::write_image(good, img, NiftiDatatype::Float32);
    std::vector<char> b = read_bytes(good);
    b[b.size() - 6] = char(b[b.size() - 6] ^ 0x5a);  // inside the CRC-32 of the trailer
    const std::string p = d.str("crc.nii.gz");
    write_bytes(p, b);
    REQUIRE_THROWS_AS(io::read_image(p), IoError);
    REQUIRE_THROWS_WITH(io::read_image(p),
                        Contains(p + ": corrupt compressed data (zlib: incorrect data check)"));
  }
  SECTION("header shorter than 348 bytes") {
    std::vector<char> b = small_int16().bytes();
    b.resize(200);
    const std::string p = d.str("short.nii");
    write_bytes(p, b);
    REQUIRE_THROWS_AS(io::read_image(p), IoError);
    REQUIRE_THROWS_WITH(io::read_image(p), Contains(p + ": truncated header: 200 of 348 bytes"));
  }
}

// The reader streams the voxels in chunks of 4 MiB and the writer deflates jobs of 1 MiB: volumes of
// several chunks, cut or damaged in a later one, exercise that (regressions for the rewritten reader/writer).
TEST_CASE("nifti: volumes of several read and write chunks round-trip, raw and gz, both byte orders",
          "[io][nifti]") {
  TempDir d("nifti_chunks");
  const Grid g({301, 257, 43}, float_exact_oblique());  // 3.3M voxels: 6.7 MB as int16, 13 MB as float32
  ImageVolume img(g);
  for (std::size_t i = 0; i < img.data.size(); ++i) img.data[i] = float(int(i * 2654435761u % 4000) - 2000);
  for (const NiftiDatatype t : {NiftiDatatype::Int16, NiftiDatatype::Float32}) {
    const std::string raw = d.str("v" + std::to_string(int(t)) + ".nii");
    const std::string gz = raw + ".gz";
    io::write_image(raw, img, t);
    io::write_image(gz, img, t);
    REQUIRE(io::read_image(raw).data == img.data);
    REQUIRE(io::read_image(gz).data == img.data);
    // One ordinary gzip stream holding exactly the .nii bytes.
    REQUIRE(read_gz(gz) == read_bytes(raw));
  }
  // The same bytes for any thread count.
  const std::string one = d.str("t1.nii.gz"), two = d.str("t2.nii.gz");
  {
    osteomap::ThreadLimit limit(1);
    io::write_image(one, img, NiftiDatatype::Int16);
  }
  {
    osteomap::ThreadLimit limit(2);
    io::write_image(two, img, NiftiDatatype::Int16);
  }
  REQUIRE(read_bytes(one) == read_bytes(two));
  // Big-endian, several chunks.
  HandNifti h;
  h.big_endian = true;
  h.dim = {3, 1500, 1100, 3, 1, 1, 1, 1};  // 4.95M int16 voxels: 9.9 MB, three chunks
  std::vector<std::int16_t> v(std::size_t(1500) * 1100 * 3);
  for (std::size_t i = 0; i < v.size(); ++i) v[i] = std::int16_t(int(i % 60000) - 30000);
  h.set_values(v);
  const ImageVolume be = io::read_image(h.write(d, "be.nii"));
  REQUIRE(be.data.size() == v.size());
  for (std::size_t i = 0; i < v.size(); i += 997) REQUIRE(be.data[i] == float(v[i]));
  REQUIRE(be.data.back() == float(v.back()));
}

TEST_CASE(
    "nifti: .nii.gz inflated in place (libdeflate) equals the raw file, every stored size and byte order",
    "[io][nifti]") {
  // Oracle: the same bytes as a raw .nii (read by plain file reads). Values of 1 and 2 bytes are inflated by
  // libdeflate into the end of the destination and converted front to back (nifti.cpp inflate_in_place);
  // 4- and 8-byte values, several gzip members and trailing bytes go through zlib. Sizes of several read
  // chunks, so that the in-place conversion crosses chunks; the last voxel checked too.
  TempDir d("nifti_inplace");
  const std::int64_t nx = 1500, ny = 1100, nz = 3;  // 4.95M voxels
  auto check = [&](HandNifti h, const std::string& name) {
    const std::string raw = h.write(d, name + ".nii"), gz = d.str(name + ".nii.gz");
    write_gz(gz, read_bytes(raw));
    const ImageVolume a = io::read_image(raw), b = io::read_image(gz);
    INFO(name);
    REQUIRE(a.data.size() == std::size_t(nx * ny * nz));
    CHECK(a.data == b.data);
    const LabelVolume la = io::read_labels(raw), lb = io::read_labels(gz);
    CHECK(la.data == lb.data);
    return b;
  };
  for (const bool be : {false, true}) {
    HandNifti h;
    h.big_endian = be;
    h.dim = {3, nx, ny, nz, 1, 1, 1, 1};
    std::vector<std::int16_t> v16(std::size_t(nx * ny * nz));
    for (std::size_t i = 0; i < v16.size(); ++i) v16[i] = std::int16_t(int(i * 2654435761u % 60000) - 30000);
    h.set_values(v16);
    const ImageVolume r = check(h, be ? "int16_be" : "int16");
    CHECK(r.data.front() == float(v16.front()));
    CHECK(r.data.back() == float(v16.back()));
    std::vector<std::uint8_t> v8(v16.size());
    for (std::size_t i = 0; i < v8.size(); ++i) v8[i] = std::uint8_t(i * 40503u % 251);
    h.datatype = 2;  // DT_UINT8
    h.bitpix = 8;
    h.set_values(v8);
    const ImageVolume r8 = check(h, be ? "uint8_be" : "uint8");
    CHECK(r8.data.back() == float(v8.back()));
    std::vector<std::int32_t> v32(v16.begin(), v16.end());
    h.datatype = 8;  // DT_INT32: zlib
    h.bitpix = 32;
    h.set_values(v32);
    check(h, be ? "int32_be" : "int32");
  }
  // Two gzip members (a concatenation, as `cat a.gz b.gz` makes): read through zlib, the same voxels.
  HandNifti h;
  h.dim = {3, nx, ny, nz, 1, 1, 1, 1};
  std::vector<std::int16_t> v(std::size_t(nx * ny * nz));
  for (std::size_t i = 0; i < v.size(); ++i) v[i] = std::int16_t(i % 30011);
  h.set_values(v);
  const std::vector<char> bytes = h.bytes();
  const std::size_t half = bytes.size() / 2;
  write_gz(d.str("m1.gz"), std::vector<char>(bytes.begin(), bytes.begin() + long(half)));
  write_gz(d.str("m2.gz"), std::vector<char>(bytes.begin() + long(half), bytes.end()));
  std::vector<char> two = read_bytes(d.str("m1.gz"));
  const std::vector<char> second = read_bytes(d.str("m2.gz"));
  two.insert(two.end(), second.begin(), second.end());
  write_bytes(d.str("two_members.nii.gz"), two);
  const ImageVolume m = io::read_image(d.str("two_members.nii.gz"));
  REQUIRE(m.data.size() == v.size());
  for (std::size_t i = 0; i < v.size(); i += 991) REQUIRE(m.data[i] == float(v[i]));
  CHECK(m.data.back() == float(v.back()));
  // A flipped byte inside the deflate data: libdeflate refuses it, and zlib's message names the file.
  std::vector<char> bad = read_bytes(d.str("int16.nii.gz"));
  bad[bad.size() / 2] ^= 0x55;
  write_bytes(d.str("bad.nii.gz"), bad);
  CHECK_THROWS_WITH(io::read_image(d.str("bad.nii.gz")),
                    Catch::Matchers::Contains(d.str("bad.nii.gz")) && Catch::Matchers::Contains("corrupt"));
}

TEST_CASE("nifti: truncated multi-chunk .nii and .nii.gz files say how many bytes arrived", "[io][nifti]") {
  TempDir d("nifti_trunc_big");
  const Grid g = Grid::axis_aligned({1000, 1000, 3}, Vec3(1, 1, 1));  // 6 MB of int16 voxels
  ImageVolume img(g);
  for (std::size_t i = 0; i < img.data.size(); ++i) img.data[i] = float(int(i % 3001) - 1500);
  const std::string good = d.str("good.nii");
  io::write_image(good, img, NiftiDatatype::Int16);
  std::vector<char> b = read_bytes(good);
  REQUIRE(b.size() == 352 + 6000000);

  SECTION(".nii cut after the first chunk") {
    b.resize(352 + 5000000);
    const std::string p = d.str("cut.nii");
    write_bytes(p, b);
    REQUIRE_THROWS_AS(io::read_image(p), IoError);
    REQUIRE_THROWS_WITH(io::read_image(p),
                        Contains(p + ": truncated: expected 6000000 bytes of voxel data, found 5000000"));
  }
  SECTION(".nii.gz whose stream ends after the first chunk (a complete gzip file of too few bytes)") {
    b.resize(352 + 5000000);
    const std::string p = d.str("short.nii.gz");
    write_gz(p, b);
    REQUIRE_THROWS_AS(io::read_labels(p), IoError);
    REQUIRE_THROWS_WITH(io::read_image(p),
                        Contains(p + ": truncated: expected 6000000 bytes of voxel data, found 5000000"));
  }
  SECTION(".nii.gz cut in the compressed stream") {
    const std::string gz = d.str("good.nii.gz");
    io::write_image(gz, img, NiftiDatatype::Int16);
    std::vector<char> c = read_bytes(gz);
    c.resize(c.size() * 3 / 4);
    const std::string p = d.str("cut.nii.gz");
    write_bytes(p, c);
    REQUIRE_THROWS_AS(io::read_image(p), IoError);
    REQUIRE_THROWS_WITH(io::read_image(p),
                        Contains(p + ": truncated: expected 6000000 bytes of voxel data, found "));
  }
  SECTION("extra bytes after the voxels are ignored") {
    b.insert(b.end(), 1000, char(7));
    const std::string p = d.str("extra.nii");
    write_bytes(p, b);
    REQUIRE(io::read_image(p).data == img.data);
    const std::string q = d.str("extra.nii.gz");
    write_gz(q, b);
    REQUIRE(io::read_image(q).data == img.data);
  }
}

TEST_CASE("nifti: a .nii.gz header promising more voxels than deflate can hold is truncated, not allocated",
          "[io][nifti]") {
  TempDir d("nifti_promise");
  HandNifti h = small_int16();
  h.dim = {3, 2000, 2000, 500, 1, 1, 1, 1};  // 2^31 voxels of int16: 4 GB promised, 48 bytes given
  const std::string p = d.str("promise.nii.gz");
  write_gz(p, h.bytes());
  REQUIRE_THROWS_AS(io::read_image(p), IoError);
  REQUIRE_THROWS_WITH(io::read_image(p),
                      Contains(p + ": truncated: expected 4000000000 bytes of voxel data, found 48"));
}

TEST_CASE("nifti: the first bad voxel is reported, also beyond the first chunk, and after truncation",
          "[io][nifti]") {
  TempDir d("nifti_badvox");
  HandNifti h;
  h.datatype = 16;  // FLOAT32 labels
  h.bitpix = 32;
  h.dim = {3, 1000, 1000, 3, 1, 1, 1, 1};  // 12 MB: three read chunks
  std::vector<float> v(3000000, 2.0f);
  v[2500000] = 7.5f;  // in the third chunk: voxel (0, 500, 2)
  v[2999999] = 0.25f;
  h.set_values(v);
  const std::string p = h.write(d, "frac.nii");
  REQUIRE_THROWS_AS(io::read_labels(p), InvalidInput);
  REQUIRE_THROWS_WITH(io::read_labels(p),
                      Contains(p + ": voxel (0, 500, 2) holds 7.5, not an integer label"));
  // Cut as well: the truncation is what is reported.
  std::vector<char> b = h.bytes();
  b.resize(b.size() - 100);
  const std::string q = d.str("frac_cut.nii");
  write_bytes(q, b);
  REQUIRE_THROWS_WITH(io::read_labels(q),
                      Contains(q + ": truncated: expected 12000000 bytes of voxel data, found 11999900"));
  // A float image value beyond float32 (FLOAT64 data), in a later chunk.
  HandNifti f;
  f.datatype = 64;
  f.bitpix = 64;
  f.dim = {3, 1000, 700, 1, 1, 1, 1, 1};  // 5.6 MB
  std::vector<double> w(700000, 1.0);
  w[600001] = 1e300;
  f.set_values(w);
  const std::string r = f.write(d, "huge_value.nii");
  REQUIRE_THROWS_WITH(io::read_image(r),
                      Contains(r + ": voxel (1, 600, 0) holds 1e+300, beyond the float32 range"));
}

TEST_CASE("nifti: wrong magic and non-NIfTI files are IoError", "[io]") {
  TempDir d("nifti_magic");
  HandNifti h = small_int16();
  h.magic = "abc";
  const std::string p = h.write(d, "magic.nii");
  REQUIRE_THROWS_AS(io::read_image(p), IoError);
  REQUIRE_THROWS_WITH(io::read_image(p), Contains(p + ": not a NIfTI-1 file"));

  HandNifti h2 = small_int16();
  h2.version = 2;
  h2.magic = std::string("n+1\0\0\0\0\0", 8);
  const std::string p2 = h2.write(d, "magic2.nii");
  REQUIRE_THROWS_WITH(io::read_image(p2), Contains(p2 + ": not a NIfTI-2 file"));

  const std::string txt = d.str("text.nii");
  write_bytes(txt, std::vector<char>(1000, 'x'));
  REQUIRE_THROWS_AS(io::read_image(txt), IoError);
  REQUIRE_THROWS_WITH(io::read_image(txt), Contains(txt + ": not a NIfTI file"));

  // A gzip stream under a plain .nii name: niftilib would read the compressed bytes as a header.
  const std::string gz = d.str("x.nii.gz");
  io::write_labels(gz, LabelVolume(Grid::axis_aligned({2, 2, 2}, Vec3(1, 1, 1))));
  const std::string renamed = d.str("x_renamed.nii");
  fs::rename(gz, renamed);
  REQUIRE_THROWS_WITH(io::read_labels(renamed), Contains(renamed + ": the file is gzip-compressed"));
}

TEST_CASE("nifti: absurd or overflowing dimensions are rejected before allocation", "[io]") {
  TempDir d("nifti_dims");
  SECTION("32767^3 voxels in a 348-byte header") {
    HandNifti h = small_int16();
    h.dim = {3, 32767, 32767, 32767, 1, 1, 1, 1};
    const std::string p = h.write(d, "huge.nii");
    REQUIRE_THROWS_AS(io::read_image(p), InvalidInput);
    REQUIRE_THROWS_WITH(io::read_image(p), Contains(p + ": absurd dimensions 32767x32767x32767"));
  }
  SECTION("2^31 x 2^31 x 2^31 in a NIfTI-2 header (the product overflows 64 bits)") {
    HandNifti h = small_int16();
    h.version = 2;
    const std::int64_t big = std::int64_t(1) << 31;
    h.dim = {3, big, big, big, 1, 1, 1, 1};
    const std::string p = h.write(d, "overflow.nii");
    REQUIRE_THROWS_AS(io::read_labels(p), InvalidInput);
    REQUIRE_THROWS_WITH(io::read_labels(p), Contains("over 2^34 voxels"));
  }
  SECTION("negative and zero dimensions") {
    HandNifti h = small_int16();
    h.dim = {3, 2, -3, 4, 1, 1, 1, 1};
    const std::string p = h.write(d, "neg.nii");
    REQUIRE_THROWS_AS(io::read_image(p), InvalidInput);
    REQUIRE_THROWS_WITH(io::read_image(p), Contains(p + ": dim[2] = -3"));
    h.dim = {3, 0, 3, 4, 1, 1, 1, 1};
    const std::string z = h.write(d, "zero.nii");
    REQUIRE_THROWS_WITH(io::read_image(z), Contains(z + ": dim[1] = 0"));
  }
  SECTION("dim[0] out of 1..7") {
    HandNifti h = small_int16();
    h.dim[0] = 9;
    const std::string p = h.write(d, "dim0.nii");
    REQUIRE_THROWS_AS(io::read_image(p), InvalidInput);
    REQUIRE_THROWS_WITH(io::read_image(p), Contains(p + ": dim[0] = 9"));
  }
  SECTION("a 4D file with 3 time points") {
    HandNifti h = small_int16();
    h.dim = {4, 2, 3, 4, 3, 1, 1, 1};
    h.set_values(std::vector<std::int16_t>(72, 1));
    const std::string p = h.write(d, "fourd.nii");
    REQUIRE_THROWS_AS(io::read_image(p), InvalidInput);
    REQUIRE_THROWS_WITH(io::read_image(p), Contains(p + ": 4D volume with 3 time points"));
  }
  SECTION("a 4D file with one time point is a 3D volume") {
    HandNifti h = small_int16();
    h.dim = {4, 2, 3, 4, 1, 1, 1, 1};
    REQUIRE(io::read_image(h.write(d, "one_t.nii")).grid.dims() == Index3{2, 3, 4});
  }
}

TEST_CASE("nifti: zero or NaN pixdim is InvalidInput", "[io]") {
  TempDir d("nifti_pixbad");
  HandNifti h = small_int16();
  h.pixdim = {1, 1, 0, 1, 1, 0, 0, 0};
  const std::string p = h.write(d, "zero_pixdim.nii");
  REQUIRE_THROWS_AS(io::read_image(p), InvalidInput);
  REQUIRE_THROWS_WITH(io::read_image(p), Contains(p + ": voxel spacing pixdim[2] = 0"));
  h.pixdim = {1, 1, 1, std::numeric_limits<double>::quiet_NaN(), 1, 0, 0, 0};
  const std::string n = h.write(d, "nan_pixdim.nii");
  REQUIRE_THROWS_AS(io::read_labels(n), InvalidInput);
  REQUIRE_THROWS_WITH(io::read_labels(n), Contains(n + ": voxel spacing pixdim[3] = nan"));
}

TEST_CASE("nifti: a singular sform is InvalidInput naming the file", "[io]") {
  TempDir d("nifti_sing");
  HandNifti h = small_int16();
  h.sform_code = 1;  // srow left all zero
  const std::string p = h.write(d, "zero_sform.nii");
  REQUIRE_THROWS_AS(io::read_image(p), InvalidInput);
  REQUIRE_THROWS_WITH(io::read_image(p),
                      Contains(p + ": sform: voxel spacing along array axis 0 is 0 mm, below"));
}

TEST_CASE("nifti: complex and RGB datatypes are InvalidInput", "[io]") {
  TempDir d("nifti_dt");
  for (const auto& [code, name] :
       std::vector<std::pair<int, std::string>>{{32, "COMPLEX64"}, {128, "RGB24"}}) {
    HandNifti h = small_int16();
    h.datatype = code;
    h.bitpix = code == 32 ? 64 : 24;
    h.data.assign(24 * std::size_t(h.bitpix / 8), 0);
    const std::string p = h.write(d, name + ".nii");
    REQUIRE_THROWS_AS(io::read_image(p), InvalidInput);
    REQUIRE_THROWS_WITH(io::read_image(p), Contains(p + ": unsupported datatype " + name));
  }
}

TEST_CASE("nifti: fractional, NaN or out-of-range labels are InvalidInput", "[io]") {
  TempDir d("nifti_badlab");
  HandNifti h = small_int16();
  h.datatype = 64;
  h.bitpix = 64;
  std::vector<double> v(24, 1.0);
  v[7] = 2.5;  // voxel (1, 0, 1) of the 2×3×4 grid
  h.set_values(v);
  const std::string p = h.write(d, "frac.nii");
  REQUIRE_THROWS_AS(io::read_labels(p), InvalidInput);
  REQUIRE_THROWS_WITH(io::read_labels(p), Contains(p + ": voxel (1, 0, 1) holds 2.5, not an integer label"));
  REQUIRE(io::read_image(p).data[7] == 2.5f);  // fine as an image

  v[7] = std::numeric_limits<double>::quiet_NaN();
  h.set_values(v);
  const std::string n = h.write(d, "nan.nii");
  REQUIRE_THROWS_WITH(io::read_labels(n), Contains(n + ": voxel (1, 0, 1) holds nan"));

  HandNifti u = small_int16();
  u.datatype = 768;  // UINT32
  u.bitpix = 32;
  std::vector<std::uint32_t> uv(24, 0);
  uv[1] = 3000000000u;
  u.set_values(uv);
  const std::string up = u.write(d, "big.nii");
  REQUIRE_THROWS_AS(io::read_labels(up), InvalidInput);
  REQUIRE_THROWS_WITH(io::read_labels(up), Contains(up + ": voxel (1, 0, 0) holds label 3000000000"));
}

TEST_CASE("nifti: a missing file is IoError naming it", "[io]") {
  TempDir d("nifti_missing");
  const std::string p = d.str("nope.nii.gz");
  REQUIRE_THROWS_AS(io::read_image(p), IoError);
  REQUIRE_THROWS_WITH(io::read_image(p), Contains(p + ": cannot open"));
  REQUIRE_THROWS_AS(io::read_labels(d.str()), IoError);  // a directory
}

TEST_CASE("nifti: write failures leave no file behind", "[io]") {
  TempDir d("nifti_wfail");
  const Grid g = Grid::axis_aligned({4, 4, 4}, Vec3(1, 1, 1));

  SECTION("output directory does not exist") {
    const std::string p = d.str("no/such/dir/out.nii.gz");
    REQUIRE_THROWS_AS(io::write_labels(p, LabelVolume(g)), IoError);
    REQUIRE_THROWS_WITH(io::write_labels(p, LabelVolume(g)), Contains(p + ": cannot create a file in"));
    REQUIRE(dir_entries(d).empty());
  }
  SECTION("output directory is a regular file") {
    write_bytes(d.str("plain"), {'x'});
    const std::string p = d.str("plain/out.nii");
    REQUIRE_THROWS_AS(io::write_image(p, ImageVolume(g)), IoError);
    REQUIRE(dir_entries(d) == std::vector<std::string>{"plain"});
  }
  SECTION("output directory without write permission") {
    if (::geteuid() == 0) {
      WARN("skipped: running as root, permissions are not enforced");
    } else {
      const fs::path ro = d.path() / "ro";
      fs::create_directory(ro);
      fs::permissions(ro, fs::perms::owner_read | fs::perms::owner_exec);
      const std::string p = (ro / "out.nii").string();
      REQUIRE_THROWS_AS(io::write_image(p, ImageVolume(g)), IoError);
      fs::permissions(ro, fs::perms::owner_all);
      REQUIRE(fs::is_empty(ro));
    }
  }
  SECTION("a value out of the datatype's range") {
    const std::string p = d.str("range.nii.gz");
    ImageVolume img(g, 1.0f);
    img.at(1, 2, 3) = 40000.0f;
    REQUIRE_THROWS_AS(io::write_image(p, img, NiftiDatatype::Int16), InvalidInput);
    REQUIRE_THROWS_WITH(io::write_image(p, img, NiftiDatatype::Int16),
                        Contains(p + ": value 40000 at voxel (1, 2, 3) cannot be stored as INT16"));
    REQUIRE(dir_entries(d).empty());
    LabelVolume lab(g, 3);
    lab.at(0, 0, 1) = -1;
    REQUIRE_THROWS_WITH(io::write_labels(p, lab, NiftiDatatype::UInt8), Contains(p + ": value -1 at voxel"));
    lab.at(0, 0, 1) = (1 << 24) + 1;  // not exactly a float32
    REQUIRE_THROWS_WITH(io::write_labels(p, lab, NiftiDatatype::Float32),
                        Contains("cannot be stored as FLOAT32"));
    img.at(1, 2, 3) = std::numeric_limits<float>::quiet_NaN();
    REQUIRE_THROWS_WITH(io::write_image(p, img, NiftiDatatype::UInt16), Contains(p + ": value nan at voxel"));
    REQUIRE(dir_entries(d).empty());
  }
  SECTION("a failed write keeps the previous file intact") {
    const std::string p = d.str("keep.nii");
    io::write_image(p, ImageVolume(g, 5.0f), NiftiDatatype::Int16);
    const auto before = read_bytes(p);
    REQUIRE_THROWS_AS(io::write_image(p, ImageVolume(g, 1e6f), NiftiDatatype::Int16), InvalidInput);
    REQUIRE(read_bytes(p) == before);
    REQUIRE(dir_entries(d) == std::vector<std::string>{"keep.nii"});
  }
  SECTION("a name that is not .nii or .nii.gz") {
    const std::string p = d.str("out.png");
    REQUIRE_THROWS_WITH(io::write_image(p, ImageVolume(g)), Contains(p + ": output name must end in .nii"));
    REQUIRE(dir_entries(d).empty());
  }
}

TEST_CASE("nifti: require_same_grid compares dims and affines", "[io]") {
  TempDir d("nifti_grid");
  const Grid g({3, 4, 5}, float_exact_oblique());
  const std::string img = d.str("img.nii.gz"), same = d.str("same.nii.gz"), fewer = d.str("fewer.nii.gz"),
                    moved = d.str("moved.nii.gz");
  io::write_image(img, ImageVolume(g, 1.0f));
  io::write_labels(same, LabelVolume(g, 1));
  io::write_labels(fewer, LabelVolume(Grid({3, 4, 2}, g.index_to_world()), 1));
  Mat4 shifted = g.index_to_world();
  shifted(2, 3) += 1.0;
  io::write_labels(moved, LabelVolume(Grid({3, 4, 5}, shifted), 1));

  const Grid gi = io::read_image(img).grid;
  REQUIRE_NOTHROW(io::require_same_grid(gi, img, io::read_labels(same).grid, same));
  const Grid gf = io::read_labels(fewer).grid;
  REQUIRE_THROWS_AS(io::require_same_grid(gi, img, gf, fewer), InvalidInput);
  REQUIRE_THROWS_WITH(io::require_same_grid(gi, img, gf, fewer),
                      Contains(img + " and " + fewer + " are on different grids: dimensions 3x4x5 vs 3x4x2"));
  const Grid gm = io::read_labels(moved).grid;
  REQUIRE_THROWS_WITH(
      io::require_same_grid(gi, img, gm, moved),
      Contains(img + " and " + moved + " are on different grids: affines differ by up to 1 mm"));
  REQUIRE_NOTHROW(io::require_same_grid(gi, img, gm, moved, 1.5));
}

// ================================================================================================= real data

namespace {

void require_affine(const Grid& g, const std::array<std::array<double, 4>, 3>& want, double tol = 1e-4) {
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) {
      INFO("affine(" << r << ", " << c << ") = " << g.index_to_world()(r, c) << ", MANIFEST " << want[r][c]);
      REQUIRE(std::abs(g.index_to_world()(r, c) - want[r][c]) <= tol);
    }
}

std::pair<float, float> min_max(const ImageVolume& v) {
  const auto mm = std::minmax_element(v.data.begin(), v.data.end());
  return {*mm.first, *mm.second};
}

}  // namespace

TEST_CASE("nifti: TotalSegmentator example CT and its vertebra mask (MANIFEST)", "[io][realdata]") {
  const std::string ct = osteomap::test::shared_file("totalsegmentator/example_ct.nii.gz");
  const std::string vert = osteomap::test::shared_file("totalsegmentator/example_ct_vertebrae.nii.gz");
  if (ct.empty() || vert.empty()) return;
  NiftiInfo info;
  const ImageVolume img = io::read_image(ct, &info);
  REQUIRE(info.datatype_name == "INT32");
  REQUIRE(img.grid.dims() == Index3{122, 101, 112});
  REQUIRE((img.grid.spacing() - Vec3(3, 3, 3)).norm() < 1e-6);
  require_affine(img.grid, {{{3, 0, 0, -177.9563}, {0, 3, 0, 11.319}, {0, 0, 3, 94.3018}}});
  REQUIRE(min_max(img) == std::pair<float, float>(-1207.0f, 3382.0f));

  const LabelVolume lab = io::read_labels(vert);
  REQUIRE_NOTHROW(io::require_same_grid(img.grid, ct, lab.grid, vert));
  const std::map<std::int32_t, std::int64_t> want = {{26, 1723}, {27, 2431}, {28, 2406}, {29, 2335},
                                                     {30, 2242}, {31, 2143}, {32, 1773}, {33, 76}};
  REQUIRE(label_counts(lab) == want);
}

TEST_CASE("nifti: example_ct_sm has the full CT's affine but not its grid (MANIFEST)", "[io][realdata]") {
  const std::string sm = osteomap::test::shared_file("totalsegmentator/example_ct_sm.nii.gz");
  const std::string seg = osteomap::test::shared_file("totalsegmentator/example_seg.nii.gz");
  const std::string full =
      osteomap::test::shared_file("totalsegmentator/example_seg_fast_force_split.nii.gz");
  if (sm.empty() || seg.empty() || full.empty()) return;
  NiftiInfo info;
  const ImageVolume img = io::read_image(sm, &info);
  REQUIRE(info.datatype_name == "INT16");
  REQUIRE(img.grid.dims() == Index3{122, 101, 30});
  require_affine(img.grid, {{{3, 0, 0, -177.9563}, {0, 3, 0, 11.319}, {0, 0, 3, 94.3018}}});
  REQUIRE(min_max(img) == std::pair<float, float>(-1100.0f, 1207.0f));

  const LabelVolume s = io::read_labels(seg);
  REQUIRE_NOTHROW(io::require_same_grid(img.grid, sm, s.grid, seg));
  const auto counts = label_counts(s);
  REQUIRE(counts.size() == 41);
  REQUIRE(counts.at(30) == 1868);
  REQUIRE(counts.at(31) == 2139);
  REQUIRE(counts.at(32) == 1783);
  REQUIRE(counts.at(33) == 70);
  REQUIRE(counts.at(117) == 2100);

  const LabelVolume f = io::read_labels(full);
  REQUIRE(f.grid.dims() == Index3{122, 101, 112});
  REQUIRE((f.grid.index_to_world() - img.grid.index_to_world()).norm() == 0.0);        // same affine...
  REQUIRE_THROWS_AS(io::require_same_grid(img.grid, sm, f.grid, full), InvalidInput);  // ...other grid
  REQUIRE_THROWS_WITH(io::require_same_grid(img.grid, sm, f.grid, full),
                      Contains("dimensions 122x101x30 vs 122x101x112"));
  const auto fc = label_counts(f);
  REQUIRE(fc.size() == 61);
  REQUIRE(fc.at(25) == 5884);
  REQUIRE(fc.at(26) == 1796);
  REQUIRE(fc.at(20) == 59968);
}

TEST_CASE("nifti: VerSe float64 mask with a PIR oblique affine (MANIFEST)", "[io][realdata]") {
  const std::string p = osteomap::test::shared_file("verse/sub-verse004_seg-vert_msk.nii.gz");
  if (p.empty()) return;
  NiftiInfo info;
  const LabelVolume lab = io::read_labels(p, &info);
  REQUIRE(info.datatype_name == "FLOAT64");
  REQUIRE(lab.grid.dims() == Index3{161, 338, 61});
  require_affine(lab.grid, {{{0.0357, -0.0029, 1.999, -77.694},
                             {-0.9962, 0.0795, 0.0717, 218.0015},
                             {-0.0796, -0.9968, 0.0, -808.578}}});
  REQUIRE((lab.grid.spacing() - Vec3(1.0, 1.0, 2.0003)).cwiseAbs().maxCoeff() < 1e-4);
  // PIR: index i runs Posterior (-y), j Inferior (-z), k Right (+x).
  const osteomap::Mat3 l = lab.grid.linear();
  REQUIRE(l(1, 0) < -0.99);
  REQUIRE(l(2, 1) < -0.99);
  REQUIRE(l(0, 2) > 1.99);
  const std::map<std::int32_t, std::int64_t> want = {{16, 14110}, {17, 15732}, {18, 18134},
                                                     {19, 20660}, {20, 19136}, {21, 26865},
                                                     {22, 29006}, {23, 29982}, {24, 29117}};
  REQUIRE(label_counts(lab) == want);
}

TEST_CASE("nifti: TotalSegmentator MR example and its mask, LPS (MANIFEST)", "[io][realdata]") {
  const std::string mr = osteomap::test::shared_file("totalsegmentator/example_mr_sm.nii.gz");
  const std::string seg = osteomap::test::shared_file("totalsegmentator/example_seg_mr.nii.gz");
  if (mr.empty() || seg.empty()) return;
  const ImageVolume img = io::read_image(mr);
  REQUIRE(img.grid.dims() == Index3{117, 91, 20});
  require_affine(img.grid, {{{-3, 0, 0, 168.5996}, {0, -3, 0, 166.3594}, {0, 0, 3, 28.9896}}});
  REQUIRE(min_max(img) == std::pair<float, float>(-47.0f, 833.0f));
  const LabelVolume lab = io::read_labels(seg);
  REQUIRE_NOTHROW(io::require_same_grid(img.grid, mr, lab.grid, seg));
  const auto c = label_counts(lab);
  REQUIRE(c.size() == 23);
  REQUIRE(c.at(19) == 2006);
  REQUIRE(c.at(20) == 652);
  REQUIRE(c.at(5) == 18480);
}

TEST_CASE("nifti: converted DICOM CT and its mask, LAS (MANIFEST)", "[io][realdata]") {
  const std::string ct = osteomap::test::shared_file("totalsegmentator/example_ct_dicom_converted.nii.gz");
  const std::string seg = osteomap::test::shared_file("totalsegmentator/example_seg_dicom.nii.gz");
  if (ct.empty() || seg.empty()) return;
  NiftiInfo info;
  const ImageVolume img = io::read_image(ct, &info);
  REQUIRE(info.datatype_name == "INT16");
  REQUIRE(img.grid.dims() == Index3{512, 512, 20});
  require_affine(img.grid, {{{-0.9766, 0, 0, 249.5117}, {0, 0.9766, 0, -61.5117}, {0, 0, 2, -804.5}}});
  REQUIRE(min_max(img) == std::pair<float, float>(-1024.0f, 1839.0f));
  const LabelVolume lab = io::read_labels(seg);
  REQUIRE_NOTHROW(io::require_same_grid(img.grid, ct, lab.grid, seg));
  const auto c = label_counts(lab);
  REQUIRE(c.at(32) == 23576);
  REQUIRE(c.at(33) == 9930);
}

TEST_CASE("nifti: real volumes survive a write/read round trip", "[io][realdata]") {
  const std::string p = osteomap::test::shared_file("verse/sub-verse004_seg-vert_msk.nii.gz");
  if (p.empty()) return;
  TempDir d("nifti_real_rt");
  const LabelVolume lab = io::read_labels(p);
  const std::string out = d.str("verse004.nii.gz");
  io::write_labels(out, lab, NiftiDatatype::UInt8);
  const LabelVolume back = io::read_labels(out);
  REQUIRE(back.data == lab.data);
  REQUIRE(back.grid.same_as(lab.grid, 1e-4));
}

// ================================================================================ hardening (issue 17)

TEST_CASE("nifti: a NaN qoffset or quaternion is refused as an invalid qform (niftilib reads 0)",
          "[io][nifti]") {
  TempDir d("nifti_q");
  const double nan = std::numeric_limits<double>::quiet_NaN();
  HandNifti h = small_int16();
  h.qform_code = 1;
  h.quatern = {0, 0, 0};
  h.qoffset = {-10, 20, nan};
  const std::string p = h.write(d, "nan_qoffset.nii");
  REQUIRE_THROWS_AS(io::read_image(p), InvalidInput);
  REQUIRE_THROWS_WITH(io::read_image(p), Contains(p + ": invalid qform: qoffset_z = nan"));
  h.qoffset = {-10, 20, 30};
  h.quatern = {nan, 0, 0};
  const std::string q = h.write(d, "nan_quatern.nii");
  REQUIRE_THROWS_WITH(io::read_labels(q), Contains(q + ": invalid qform: quatern_b = nan"));
  h.quatern = {2, 0, 0};
  const std::string r = h.write(d, "big_quatern.nii");
  REQUIRE_THROWS_WITH(io::read_image(r),
                      Contains(r + ": invalid qform: quatern_b^2 + quatern_c^2 + quatern_d^2 = 4"));
  // The same file with a valid sform: the sform is used and the qform is not looked at.
  h.quatern = {nan, 0, 0};
  h.sform_code = 1;
  h.srow = {{{1, 0, 0, 5}, {0, 2, 0, 6}, {0, 0, 3, 7}}};
  REQUIRE(io::read_image(h.write(d, "sform_wins.nii")).grid.to_world(1, 1, 1).isApprox(Vec3(6, 8, 10)));
  // A valid qform still reads (niftilib's matrix), with the offsets where the header puts them.
  HandNifti ok = small_int16();
  ok.qform_code = 1;
  ok.qoffset = {-10, 20, 30};
  REQUIRE(io::read_image(ok.write(d, "qform.nii")).grid.to_world(0, 0, 0).isApprox(Vec3(-10, 20, 30)));
  // A NaN in the sform used names the field.
  HandNifti s = small_int16();
  s.sform_code = 1;
  s.srow = {{{1, 0, 0, 5}, {0, nan, 0, 6}, {0, 0, 3, 7}}};
  const std::string sp = s.write(d, "nan_sform.nii");
  REQUIRE_THROWS_WITH(io::read_image(sp), Contains(sp + ": invalid sform: srow_y[1] = nan"));
}

TEST_CASE("nifti: the pair magic ni1 in a single .nii file is refused with the reason", "[io][nifti]") {
  TempDir d("nifti_ni1");
  HandNifti h = small_int16();
  h.magic = "ni1";
  const std::string p = h.write(d, "pair_magic.nii");
  REQUIRE_THROWS_AS(io::read_image(p), IoError);
  REQUIRE_THROWS_WITH(io::read_image(p),
                      Contains(p + ": the header's magic \"ni1\" says the voxels are in a separate .img"));
  write_gz(d.str("pair_magic.nii.gz"), h.bytes());
  REQUIRE_THROWS_WITH(io::read_labels(d.str("pair_magic.nii.gz")), Contains("separate .img file"));
  HandNifti h2 = small_int16();
  h2.version = 2;
  h2.magic = std::string("ni2\0\r\n\032\n", 8);
  REQUIRE_THROWS_WITH(io::read_image(h2.write(d, "pair2.nii")),
                      Contains("\"ni2\" says the voxels are in a separate"));
}

TEST_CASE("nifti: a tiny spacing and a huge affine are named as such, not 'zero' or 'singular'",
          "[io][nifti]") {
  TempDir d("nifti_aff");
  HandNifti h = small_int16();
  h.sform_code = 1;
  h.srow = {{{1e-10, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}}};
  const std::string tiny = h.write(d, "tiny.nii");
  REQUIRE_THROWS_WITH(
      io::read_image(tiny),
      Contains(tiny + ": sform: voxel spacing along array axis 0 is 1e-10 mm, below the 1e-6 mm"));
  h.srow = {{{1e30, 0, 0, 0}, {0, 1e30, 0, 0}, {0, 0, 1e30, 0}}};
  const std::string huge = h.write(d, "huge.nii");
  REQUIRE_THROWS_WITH(
      io::read_image(huge),
      Contains(huge + ": sform: voxel spacing along array axis 0 is 1e+30 mm, above the 1e6 mm"));
  h.srow = {{{1, 1, 0, 0}, {0, 1e-7, 0, 0}, {0, 0, 1, 0}}};  // axes 0 and 1 at 1e-7 rad
  const std::string sing = h.write(d, "singular.nii");
  REQUIRE_THROWS_WITH(io::read_image(sing),
                      Contains(sing + ": sform: singular affine: its axes are (nearly) linearly dependent"));
  h.srow = {{{1, 0, 0, 3e9}, {0, 1, 0, 0}, {0, 0, 1, 0}}};
  const std::string far = h.write(d, "far.nii");
  REQUIRE_THROWS_WITH(io::read_image(far), Contains(far + ": sform: the origin lies"));
  // pixdim-only headers go through the same check.
  HandNifti p = small_int16();
  p.pixdim = {1, 1e-10, 1, 1, 1, 0, 0, 0};
  const std::string pix = p.write(d, "tiny_pixdim.nii");
  REQUIRE_THROWS_WITH(io::read_image(pix),
                      Contains(pix + ": pixdim: voxel spacing along array axis 0 is 1e-10 mm"));
}

TEST_CASE("nifti: a volume beyond the memory budget is refused before anything is allocated", "[io][nifti]") {
  TempDir d("nifti_mem");
  // A 440 KB-class .nii.gz of zeros declaring 768³ uint8 voxels (1.8 GB as float32): the budget is lowered to
  // 1000 MB through the documented variable, so the refusal does not depend on this machine's memory.
  HandNifti h;
  h.dim = {3, 768, 768, 768, 1, 1, 1, 1};
  h.datatype = 2;  // DT_UINT8
  h.bitpix = 8;
  const std::vector<char> head = h.bytes();  // header + extender, no voxels
  const std::string p = d.str("bomb.nii.gz");
  {
    gzFile f = gzopen(p.c_str(), "wb1");
    REQUIRE(f != nullptr);
    gzwrite(f, head.data(), unsigned(head.size()));
    std::vector<char> zeros(std::size_t(1) << 22, 0);
    for (std::int64_t left = 768LL * 768 * 768; left > 0; left -= std::int64_t(zeros.size()))
      gzwrite(f, zeros.data(), unsigned(std::min<std::int64_t>(left, std::int64_t(zeros.size()))));
    REQUIRE(gzclose(f) == Z_OK);
  }
  CHECK(fs::file_size(p) < 2000000);
  ::setenv("OSTEOMAP_MAX_MEMORY_MB", "1000", 1);
  REQUIRE_THROWS_AS(io::read_labels(p), InvalidInput);
  REQUIRE_THROWS_WITH(io::read_image(p),
                      Contains(p + ": the volume needs 1.69531 GiB in memory (768x768x768 voxels of 4 "
                                   "bytes), more than the 0.976562 GiB available"));
  // A small volume is read under the same budget.
  HandNifti s = small_int16();
  REQUIRE(io::read_image(s.write(d, "small.nii")).data.size() == 24);
  ::unsetenv("OSTEOMAP_MAX_MEMORY_MB");
}
