#include "osteomap/io/nifti.h"

#include <nifti2_io.h>
#include <zlib.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <mutex>
#include <string>
#include <type_traits>
#include <vector>

#include "osteomap/core/errors.h"
#include "osteomap/io/atomic_file.h"

namespace osteomap::io {

namespace {

namespace fs = std::filesystem;

// Same bound as Grid: beyond 2^34 voxels a header is rejected before anything is allocated.
constexpr std::int64_t kMaxVoxels = std::int64_t(1) << 34;
// NIfTI-1 stores dimensions as int16; larger volumes are written as NIfTI-2.
constexpr std::int64_t kMaxNifti1Dim = 32767;

// ------------------------------------------------------------------------------------------------ messages

template <class E>
[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw E(path + ": " + what);
}

std::string num(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.10g", v);
  return buf;
}

std::string voxel_string(const Grid& g, std::size_t linear) {
  const Index3 ijk = g.index3(std::int64_t(linear));
  return "voxel (" + std::to_string(ijk[0]) + ", " + std::to_string(ijk[1]) + ", " + std::to_string(ijk[2]) +
         ")";
}

std::string datatype_name(int dt) {
  return nifti_datatype_string(dt);
}

// ------------------------------------------------------------------------------------------------ datatypes

//! Calls f(T{}) with T the C++ type stored for NIfTI datatype code `dt`. Returns false (and calls nothing)
//! for datatypes osteomap does not handle: binary, complex, RGB(A), FLOAT128 and unknown codes.
template <class F>
bool visit_datatype(int dt, F&& f) {
  // clang-format off
  switch (dt) {
    case DT_UINT8: f(std::uint8_t{}); return true;
    case DT_INT8: f(std::int8_t{}); return true;
    case DT_INT16: f(std::int16_t{}); return true;
    case DT_UINT16: f(std::uint16_t{}); return true;
    case DT_INT32: f(std::int32_t{}); return true;
    case DT_UINT32: f(std::uint32_t{}); return true;
    case DT_INT64: f(std::int64_t{}); return true;
    case DT_UINT64: f(std::uint64_t{}); return true;
    case DT_FLOAT32: f(float{}); return true;
    case DT_FLOAT64: f(double{}); return true;
    default: return false;
  }
  // clang-format on
}

int bytes_per_voxel(int dt) {
  int n = 0;
  visit_datatype(dt, [&](auto tag) { n = int(sizeof(tag)); });
  return n;
}

//! True when the integer v is representable as an int32 (no warning-prone comparisons for narrow types).
template <class T>
bool fits_int32(T v) {
  if constexpr (std::is_signed_v<T> && sizeof(T) <= 4) {
    return true;
  } else if constexpr (!std::is_signed_v<T> && sizeof(T) < 4) {
    return true;
  } else if constexpr (std::is_signed_v<T>) {
    return v >= T(std::numeric_limits<std::int32_t>::min()) &&
           v <= T(std::numeric_limits<std::int32_t>::max());
  } else {
    return v <= T(std::numeric_limits<std::int32_t>::max());
  }
}

//! Range of integer type T as exact doubles: every representable value r satisfies lo ≤ r < hi_excl.
template <class T>
void integer_range(double& lo, double& hi_excl) {
  constexpr int digits = std::numeric_limits<T>::digits;  // 7 for int8, 64 for uint64, ...
  hi_excl = std::ldexp(1.0, digits);
  lo = std::is_signed_v<T> ? -hi_excl : 0.0;
}

// ------------------------------------------------------------------------------------------------ niftilib
// handles

void quiet_niftilib() {
  static std::once_flag once;
  std::call_once(once, [] {
    nifti_set_debug_level(0);
    nifti_set_allow_upper_fext(1);
  });
}

struct NimFree {
  void operator()(nifti_image* nim) const { nifti_image_free(nim); }
};
using NimPtr = std::unique_ptr<nifti_image, NimFree>;

struct GzClose {
  void operator()(gzFile_s* f) const { gzclose(f); }
};
using GzPtr = std::unique_ptr<gzFile_s, GzClose>;

//! zlib's complaint about an open stream ("" when there is none), without the file name it prefixes.
//! After a short read, Z_BUF_ERROR ("unexpected end of file") means the gzip stream was cut off.
std::string zlib_problem(gzFile_s* f, const std::string& file) {
  int code = Z_OK;
  std::string msg = gzerror(f, &code);
  if (code == Z_OK) return {};
  if (msg.compare(0, file.size() + 2, file + ": ") == 0) msg.erase(0, file.size() + 2);
  return msg.empty() ? "zlib error " + std::to_string(code) : msg;
}

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  return s;
}

// ------------------------------------------------------------------------------------------------ raw header

//! The header fields osteomap checks, read by us (not niftilib) so that nothing is trusted before validation.
struct RawHeader {
  int version = 0;  // 1 or 2
  std::int64_t dim[8] = {};
  int datatype = 0;
  double pixdim[8] = {};
  double vox_offset = 0.0;
  double scl_slope = 0.0;
  double scl_inter = 0.0;
  int nbyper = 0;
  std::int64_t nvox = 0;        // voxels of the 3D volume
  std::int64_t data_bytes = 0;  // nvox · nbyper
};

template <class Hdr>
void copy_common(const Hdr& h, RawHeader& r) {
  for (int d = 0; d < 8; ++d) {
    r.dim[d] = std::int64_t(h.dim[d]);
    r.pixdim[d] = double(h.pixdim[d]);
  }
  r.datatype = h.datatype;
  r.vox_offset = double(h.vox_offset);
  r.scl_slope = double(h.scl_slope);
  r.scl_inter = double(h.scl_inter);
}

std::int32_t byteswap32(std::int32_t v) {
  const auto u = std::uint32_t(v);
  return std::int32_t((u >> 24) | ((u >> 8) & 0xff00u) | ((u << 8) & 0xff0000u) | (u << 24));
}

//! Reads and validates the header of `path` (through zlib, so .nii and .nii.gz alike).
//! \throw IoError (cannot open, too short, no NIfTI magic) or InvalidInput (dimensions, datatype, pixdim).
RawHeader read_raw_header(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) fail<IoError>(path, "cannot open: no such file");
  if (fs::is_directory(path, ec)) fail<IoError>(path, "cannot open: is a directory");
  const std::string name = lower(fs::path(path).filename().string());
  if (!ends_with(name, ".nii") && !ends_with(name, ".nii.gz") && !ends_with(name, ".hdr") &&
      !ends_with(name, ".hdr.gz"))
    fail<IoError>(path, "not a NIfTI file name (expected .nii, .nii.gz, .hdr or .hdr.gz)");

  errno = 0;
  GzPtr f(gzopen(path.c_str(), "rb"));
  if (!f) fail<IoError>(path, std::string("cannot open: ") + (errno ? std::strerror(errno) : "zlib failure"));
  unsigned char buf[sizeof(nifti_2_header)] = {};
  const int n = gzread(f.get(), buf, unsigned(sizeof buf));
  if (n < 0) fail<IoError>(path, "corrupt compressed data (zlib: " + zlib_problem(f.get(), path) + ")");
  const bool compressed = gzdirect(f.get()) == 0;
  if (compressed && !ends_with(name, ".gz"))
    fail<IoError>(path, "the file is gzip-compressed but its name does not end in .gz");
  const std::string cut = compressed ? zlib_problem(f.get(), path) : std::string();
  auto short_header = [&](int need) {
    fail<IoError>(path, "truncated header: " + std::to_string(n) + " of " + std::to_string(need) + " bytes" +
                            (cut.empty() ? std::string() : " (zlib: " + cut + ")"));
  };
  if (n < 4) {
    if (compressed) short_header(348);
    fail<IoError>(
        path, n == 0 ? std::string("empty file") : "not a NIfTI file: only " + std::to_string(n) + " bytes");
  }

  std::int32_t sizeof_hdr = 0;
  std::memcpy(&sizeof_hdr, buf, 4);
  const bool swapped = sizeof_hdr == byteswap32(348) || sizeof_hdr == byteswap32(540);
  if (swapped) sizeof_hdr = byteswap32(sizeof_hdr);

  RawHeader r;
  if (sizeof_hdr == 348) {
    if (n < 348) short_header(348);
    nifti_1_header h;
    std::memcpy(&h, buf, sizeof h);
    if (std::memcmp(h.magic, "n+1", 4) != 0 && std::memcmp(h.magic, "ni1", 4) != 0)
      fail<IoError>(path,
                    "not a NIfTI-1 file: no \"n+1\" or \"ni1\" magic at byte 344 (ANALYZE 7.5 is not read)");
    if (swapped) nifti_swap_as_nifti1(&h);
    r.version = 1;
    copy_common(h, r);
  } else if (sizeof_hdr == 540) {
    if (n < 540) short_header(540);
    nifti_2_header h;
    std::memcpy(&h, buf, sizeof h);
    if (std::memcmp(h.magic, "n+2", 4) != 0 && std::memcmp(h.magic, "ni2", 4) != 0)
      fail<IoError>(path, "not a NIfTI-2 file: no \"n+2\" or \"ni2\" magic at byte 4");
    if (swapped) nifti_swap_as_nifti2(&h);
    r.version = 2;
    copy_common(h, r);
  } else {
    fail<IoError>(path, "not a NIfTI file: header size field is " + std::to_string(sizeof_hdr) +
                            " (348 for NIfTI-1, 540 for NIfTI-2)");
  }

  // Dimensions: 1..7 axes, the first three ≥ 1, any further axis of length 1 (one 3D volume).
  const std::int64_t ndim = r.dim[0];
  if (ndim < 1 || ndim > 7) fail<InvalidInput>(path, "dim[0] = " + std::to_string(ndim) + ", must be 1..7");
  for (std::int64_t d = ndim + 1; d < 8; ++d) r.dim[d] = 1;  // unused axes: ignored, as the standard says
  for (int d = 1; d <= 3; ++d)
    if (r.dim[d] < 1)
      fail<InvalidInput>(path,
                         "dim[" + std::to_string(d) + "] = " + std::to_string(r.dim[d]) + ", must be >= 1");
  if (r.dim[4] > 1)
    fail<InvalidInput>(path, "4D volume with " + std::to_string(r.dim[4]) +
                                 " time points; osteomap reads one 3D volume (extract one first)");
  for (int d = 4; d <= 7; ++d)
    if (r.dim[d] != 1)
      fail<InvalidInput>(path, "dim[" + std::to_string(d) + "] = " + std::to_string(r.dim[d]) +
                                   "; osteomap reads one 3D volume, every axis beyond the third must be 1");
  r.nvox = 1;
  for (int d = 1; d <= 3; ++d) {
    if (r.nvox > kMaxVoxels / r.dim[d])
      fail<InvalidInput>(path, "absurd dimensions " + std::to_string(r.dim[1]) + "x" +
                                   std::to_string(r.dim[2]) + "x" + std::to_string(r.dim[3]) +
                                   " (over 2^34 voxels)");
    r.nvox *= r.dim[d];
  }

  r.nbyper = bytes_per_voxel(r.datatype);
  if (r.nbyper == 0) {
    const char* dn = nifti_datatype_string(r.datatype);
    fail<InvalidInput>(path, "unsupported datatype " + std::string(dn) + " (code " +
                                 std::to_string(r.datatype) +
                                 "); osteomap reads integer and real scalar voxels only");
  }
  r.data_bytes = r.nvox * r.nbyper;  // ≤ 2^37: no overflow
  if (std::uint64_t(r.data_bytes) > std::uint64_t(std::numeric_limits<std::size_t>::max()))
    fail<InvalidInput>(path, "voxel data too large for this machine");

  for (int d = 1; d <= 3; ++d) {
    if (d > ndim && !(std::isfinite(r.pixdim[d]) && r.pixdim[d] > 0)) r.pixdim[d] = 1.0;  // unused axis
    if (!std::isfinite(r.pixdim[d]) || !(r.pixdim[d] > 0))
      fail<InvalidInput>(path, "voxel spacing pixdim[" + std::to_string(d) + "] = " + num(r.pixdim[d]) +
                                   ", must be finite and > 0");
  }

  const bool one_file = ends_with(name, ".nii") || ends_with(name, ".nii.gz");
  const double min_offset = one_file ? double(sizeof_hdr) : 0.0;
  if (!std::isfinite(r.vox_offset) || r.vox_offset < min_offset || r.vox_offset != std::floor(r.vox_offset))
    fail<IoError>(path, "corrupt header: vox_offset = " + num(r.vox_offset));
  return r;
}

[[noreturn]] void throw_truncated(const std::string& path, const std::string& data_file,
                                  std::int64_t expected, std::int64_t found) {
  std::string msg = "truncated: expected " + std::to_string(expected) + " bytes of voxel data, found " +
                    std::to_string(found);
  if (data_file != path) msg += " in " + data_file;
  fail<IoError>(path, msg);
}

//! Reads the `expected` voxel bytes that follow byte `offset` of `data_file` (decompressed when gzip'd), in
//! the file's byte order. niftilib's own loader is not used for this: nifti_read_buffer() silently replaces
//! NaN and infinite floats by 0, which would turn a NaN label into background and NaN grey values into 0. The
//! buffer grows with the data actually found, so a truncated file with an absurd header allocates little.
//! \throw IoError naming `path` for a truncated file or a corrupt compressed stream.
std::vector<unsigned char> read_voxel_bytes(const std::string& path, const std::string& data_file,
                                            std::int64_t offset, std::int64_t expected) {
  errno = 0;
  GzPtr f(gzopen(data_file.c_str(), "rb"));
  if (!f)
    fail<IoError>(path, "cannot open the voxel data file " + data_file + ": " +
                            (errno ? std::strerror(errno) : "zlib failure"));
  gzbuffer(f.get(), 1u << 17);
  // Reads up to `want` bytes into dst; returns how many arrived (short at the end of the file).
  // \throw IoError when zlib finds the compressed data corrupt (bad deflate data or CRC).
  auto read_into = [&](unsigned char* dst, std::int64_t want) {
    std::int64_t got = 0;
    while (got < want) {
      const int n = gzread(f.get(), dst + got, unsigned(std::min<std::int64_t>(want - got, 1 << 24)));
      if (n < 0)
        fail<IoError>(path, "corrupt compressed data (zlib: " + zlib_problem(f.get(), data_file) + ")");
      if (n == 0) break;
      got += n;
    }
    return got;
  };

  std::vector<unsigned char> scratch(1 << 16);
  for (std::int64_t skipped = 0; skipped < offset;) {
    const std::int64_t n = read_into(scratch.data(), std::min<std::int64_t>(offset - skipped, 1 << 16));
    if (n == 0) throw_truncated(path, data_file, expected, 0);
    skipped += n;
  }

  std::vector<unsigned char> data;
  std::int64_t got = 0;
  if (gzdirect(f.get())) {
    // Uncompressed: the size on disk tells whether everything is there before the buffer is allocated.
    std::error_code ec;
    const auto size = fs::file_size(data_file, ec);
    const std::int64_t found = ec ? 0 : std::max<std::int64_t>(0, std::int64_t(size) - offset);
    if (found < expected) throw_truncated(path, data_file, expected, found);
    data.resize(std::size_t(expected));
    got = read_into(data.data(), expected);
  } else {
    while (got < expected) {
      const std::int64_t next = std::min<std::int64_t>(expected, std::max<std::int64_t>(2 * got, 1 << 24));
      data.resize(std::size_t(next));
      const std::int64_t n = read_into(data.data() + got, next - got);
      got += n;
      if (got < next) break;
    }
  }
  if (got < expected) throw_truncated(path, data_file, expected, got);
  // Reading on to the end of the stream makes zlib verify the gzip trailer (CRC and length); a stream cut
  // inside its trailer still holds every voxel but is a damaged copy all the same.
  unsigned char extra = 0;
  if (gzread(f.get(), &extra, 1) < 0)
    fail<IoError>(path, "corrupt compressed data (zlib: " + zlib_problem(f.get(), data_file) + ")");
  if (!gzdirect(f.get()) && !zlib_problem(f.get(), data_file).empty())
    fail<IoError>(path, "truncated: the gzip stream ends inside its trailer (" +
                            zlib_problem(f.get(), data_file) + ")");
  return data;
}

//! Header read and validated (by us and by niftilib), voxel bytes in native order, affine chosen.
struct Loaded {
  RawHeader raw;
  NimPtr nim;  // header only: nim->data stays null
  std::vector<unsigned char> bytes;
  Grid grid;
  std::string affine_source;
};

Mat4 to_eigen(const nifti_dmat44& m) {
  Mat4 a;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) a(r, c) = m.m[r][c];
  return a;
}

nifti_dmat44 to_nifti(const Mat4& a) {
  nifti_dmat44 m;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m.m[r][c] = a(r, c);
  return m;
}

Loaded load(const std::string& path) {
  quiet_niftilib();
  Loaded out;
  out.raw = read_raw_header(path);
  const RawHeader& raw = out.raw;

  out.nim.reset(nifti_image_read(path.c_str(), 0));
  if (!out.nim) fail<IoError>(path, "niftilib cannot read the header");
  nifti_image& nim = *out.nim;
  if (nim.nx != raw.dim[1] || nim.ny != raw.dim[2] || nim.nz != raw.dim[3] || nim.nvox != raw.nvox ||
      nim.datatype != raw.datatype || nim.nbyper != raw.nbyper)
    fail<IoError>(path, "niftilib and osteomap disagree on the header (corrupt file?)");

  const std::string data_file = nim.iname ? nim.iname : path;
  out.bytes = read_voxel_bytes(path, data_file, nim.iname_offset, raw.data_bytes);
  if (nim.swapsize > 1 && nim.byteorder != nifti_short_order())
    nifti_swap_Nbytes(raw.nvox, nim.swapsize, out.bytes.data());

  Mat4 a = Mat4::Identity();
  if (nim.sform_code > 0) {
    a = to_eigen(nim.sto_xyz);
    out.affine_source = "sform";
  } else if (nim.qform_code > 0) {
    a = to_eigen(nim.qto_xyz);
    out.affine_source = "qform";
  } else {
    for (int d = 0; d < 3; ++d) a(d, d) = raw.pixdim[d + 1];
    out.affine_source = "pixdim";
  }
  try {
    out.grid = Grid({raw.dim[1], raw.dim[2], raw.dim[3]}, a);
  } catch (const InvalidInput& e) {
    fail<InvalidInput>(path, out.affine_source + ": " + e.what());
  }
  return out;
}

void fill_info(NiftiInfo* info, const Loaded& l, double slope, double inter) {
  if (!info) return;
  info->version = l.raw.version;
  info->datatype = l.raw.datatype;
  info->datatype_name = datatype_name(l.raw.datatype);
  info->affine_source = l.affine_source;
  info->scl_slope = slope;
  info->scl_inter = inter;
}

// ------------------------------------------------------------------------------------------------
// conversions

//! Voxel i of a buffer of T in native byte order.
template <class T>
T value_at(const std::vector<unsigned char>& bytes, std::size_t i) {
  T v;
  std::memcpy(&v, bytes.data() + i * sizeof(T), sizeof(T));
  return v;
}

template <class T>
void convert_image(const std::vector<unsigned char>& src, std::vector<float>& dst, double slope, double inter,
                   const std::string& path, const Grid& g) {
  for (std::size_t i = 0; i < dst.size(); ++i) {
    const double v = double(value_at<T>(src, i)) * slope + inter;
    const float f = float(v);
    if (std::isfinite(v) && !std::isfinite(f))
      fail<InvalidInput>(path, voxel_string(g, i) + " holds " + num(v) + ", beyond the float32 range");
    dst[i] = f;
  }
}

template <class T>
void convert_labels(const std::vector<unsigned char>& src, std::vector<std::int32_t>& dst,
                    const std::string& path, const Grid& g) {
  for (std::size_t i = 0; i < dst.size(); ++i) {
    const T v = value_at<T>(src, i);
    if constexpr (std::is_floating_point_v<T>) {
      const double d = double(v);
      if (!std::isfinite(d) || d != std::floor(d))
        fail<InvalidInput>(path, voxel_string(g, i) + " holds " + num(d) + ", not an integer label");
      if (d < double(std::numeric_limits<std::int32_t>::min()) ||
          d > double(std::numeric_limits<std::int32_t>::max()))
        fail<InvalidInput>(path, voxel_string(g, i) + " holds label " + num(d) + ", outside the int32 range");
    } else {
      if (!fits_int32(v))
        fail<InvalidInput>(
            path, voxel_string(g, i) + " holds label " + std::to_string(v) + ", outside the int32 range");
    }
    dst[i] = std::int32_t(v);
  }
}

//! Converts one value to the stored type T, rounding to nearest for integer T.
//! \return false when the value does not fit T (or, for a label stored as float, is not exactly
//! representable).
template <class T, class V>
bool to_stored(V v, T& out) {
  if constexpr (std::is_floating_point_v<T>) {
    out = T(v);
    if constexpr (std::is_integral_v<V>) return std::int64_t(out) == std::int64_t(v);  // exact for labels
    return true;
  } else {
    const double r = std::round(double(v));
    double lo = 0, hi_excl = 0;
    integer_range<T>(lo, hi_excl);
    if (!(r >= lo && r < hi_excl)) return false;  // also rejects NaN
    out = T(r);
    return true;
  }
}

template <class T, class V>
void fill_output(const std::vector<V>& src, T* dst, const std::string& path, const Grid& g, int dt) {
  for (std::size_t i = 0; i < src.size(); ++i) {
    if (!to_stored(src[i], dst[i]))
      fail<InvalidInput>(path, "value " + num(double(src[i])) + " at " + voxel_string(g, i) +
                                   " cannot be stored as " + datatype_name(dt));
  }
}

//! Sets sform (the affine, code 1), qform (its quaternion form, code 1), pixdim and units of `nim`.
void set_geometry(nifti_image& nim, const Grid& g) {
  const nifti_dmat44 m = to_nifti(g.index_to_world());
  nim.sform_code = NIFTI_XFORM_SCANNER_ANAT;
  nim.sto_xyz = m;
  nim.sto_ijk = nifti_dmat44_inverse(m);

  double qb, qc, qd, qx, qy, qz, dx, dy, dz, qfac;
  nifti_dmat44_to_quatern(m, &qb, &qc, &qd, &qx, &qy, &qz, &dx, &dy, &dz, &qfac);
  nim.qform_code = NIFTI_XFORM_SCANNER_ANAT;
  nim.quatern_b = qb;
  nim.quatern_c = qc;
  nim.quatern_d = qd;
  nim.qoffset_x = qx;
  nim.qoffset_y = qy;
  nim.qoffset_z = qz;
  nim.qfac = qfac;

  const Vec3 sp = g.spacing();
  nim.dx = nim.pixdim[1] = sp[0];
  nim.dy = nim.pixdim[2] = sp[1];
  nim.dz = nim.pixdim[3] = sp[2];
  nim.pixdim[0] = qfac;
  nim.qto_xyz = nifti_quatern_to_dmat44(qb, qc, qd, qx, qy, qz, sp[0], sp[1], sp[2], qfac);
  nim.qto_ijk = nifti_dmat44_inverse(nim.qto_xyz);
  nim.xyz_units = NIFTI_UNITS_MM;
  nim.time_units = NIFTI_UNITS_UNKNOWN;
}

//! Checks the file niftilib wrote: it exists and holds `expected` bytes (decompressed size from the gzip
//! trailer).
void verify_written(const std::string& path, const std::string& file, std::int64_t expected, bool gz) {
  std::error_code ec;
  const auto size = fs::file_size(file, ec);
  if (ec) fail<IoError>(path, "write failed: niftilib did not create the file");
  if (!gz) {
    if (std::int64_t(size) != expected)
      fail<IoError>(path, "write failed: " + std::to_string(size) + " of " + std::to_string(expected) +
                              " bytes written (disk full?)");
    return;
  }
  std::ifstream in(file, std::ios::binary);
  unsigned char head[2] = {}, tail[4] = {};
  in.read(reinterpret_cast<char*>(head), 2);
  if (size >= 18) {
    in.seekg(std::streamoff(size - 4));
    in.read(reinterpret_cast<char*>(tail), 4);
  }
  const std::uint32_t isize = std::uint32_t(tail[0]) | std::uint32_t(tail[1]) << 8 |
                              std::uint32_t(tail[2]) << 16 | std::uint32_t(tail[3]) << 24;
  if (!in || size < 18 || head[0] != 0x1f || head[1] != 0x8b ||
      isize != std::uint32_t(std::uint64_t(expected)))
    fail<IoError>(path, "write failed: incomplete compressed file (disk full?)");
}

template <class V>
void write_volume(const std::string& path, const Volume<V>& vol, NiftiDatatype type) {
  quiet_niftilib();
  const Grid& g = vol.grid;
  if (g.size() == 0) fail<InvalidInput>(path, "cannot write an empty volume");
  if (std::int64_t(vol.data.size()) != g.size())
    fail<InvalidInput>(
        path, "volume has " + std::to_string(vol.data.size()) + " values for a " + g.dims_string() + " grid");
  const std::string ext = lower_extension(path);
  if (ext != ".nii" && ext != ".nii.gz") fail<InvalidInput>(path, "output name must end in .nii or .nii.gz");
  const int dt = int(type);
  if (bytes_per_voxel(dt) == 0)
    fail<InvalidInput>(path, "unsupported output datatype code " + std::to_string(dt));

  const std::int64_t dims[8] = {3, g.nx(), g.ny(), g.nz(), 1, 1, 1, 1};
  NimPtr nim(nifti_make_new_nim(dims, dt, 1));
  if (!nim || !nim->data) fail<IoError>(path, "cannot allocate the NIfTI image (out of memory?)");
  visit_datatype(dt, [&](auto tag) {
    using T = decltype(tag);
    fill_output(vol.data, static_cast<T*>(nim->data), path, g, dt);
  });
  set_geometry(*nim, g);
  nim->scl_slope = 1.0;
  nim->scl_inter = 0.0;
  nim->cal_min = nim->cal_max = 0.0;
  std::snprintf(nim->descrip, sizeof nim->descrip, "osteomap %s", OSTEOMAP_VERSION);
  const bool big = std::max({g.nx(), g.ny(), g.nz()}) > kMaxNifti1Dim;

  AtomicPath out(path);
  {
    // Create the file ourselves first: niftilib does not report why it cannot (errno is ours here).
    errno = 0;
    std::FILE* probe = std::fopen(out.temp().c_str(), "wb");
    if (!probe) {
      const std::string dir = fs::path(path).parent_path().string();
      fail<IoError>(path, "cannot create a file in " + (dir.empty() ? std::string(".") : dir) + ": " +
                              std::strerror(errno));
    }
    std::fclose(probe);
  }
  if (nifti_set_filenames(nim.get(), out.temp().c_str(), 0, 1) != 0)
    fail<IoError>(path, "niftilib rejects the file name " + out.temp());
  // Always NIFTI1_1 (one .nii file): niftilib 3.0 writes a NIfTI-2 header by itself when a dimension does not
  // fit NIfTI-1 (printing a two-line notice on stderr that its debug level does not silence); asking for
  // NIFTI2_1 instead makes it write the header and the voxels as two files under one name.
  nim->nifti_type = NIFTI_FTYPE_NIFTI1_1;
  nifti_image_write(nim.get());
  const std::int64_t header = big ? 544 : 352;  // header + 4-byte extender, no extensions
  verify_written(path, out.temp(), header + g.size() * std::int64_t(nim->nbyper), ext == ".nii.gz");
  out.commit();
}

}  // namespace

ImageVolume read_image(const std::string& path, NiftiInfo* info) {
  Loaded l = load(path);
  double slope = l.raw.scl_slope, inter = l.raw.scl_inter;
  if (!(std::isfinite(slope) && slope != 0.0)) {
    slope = 1.0;
    inter = 0.0;
  } else if (!std::isfinite(inter)) {
    inter = 0.0;
  }
  ImageVolume out;
  out.grid = l.grid;
  out.data.resize(std::size_t(l.raw.nvox));
  visit_datatype(l.raw.datatype, [&](auto tag) {
    using T = decltype(tag);
    convert_image<T>(l.bytes, out.data, slope, inter, path, l.grid);
  });
  fill_info(info, l, slope, inter);
  return out;
}

LabelVolume read_labels(const std::string& path, NiftiInfo* info) {
  Loaded l = load(path);
  LabelVolume out;
  out.grid = l.grid;
  out.data.resize(std::size_t(l.raw.nvox));
  visit_datatype(l.raw.datatype, [&](auto tag) {
    using T = decltype(tag);
    convert_labels<T>(l.bytes, out.data, path, l.grid);
  });
  fill_info(info, l, 1.0, 0.0);
  return out;
}

void write_image(const std::string& path, const ImageVolume& image, NiftiDatatype type) {
  write_volume(path, image, type);
}

void write_labels(const std::string& path, const LabelVolume& labels, NiftiDatatype type) {
  write_volume(path, labels, type);
}

void require_same_grid(const Grid& image, const std::string& image_path, const Grid& labels,
                       const std::string& labels_path, double tol_mm) {
  const std::string diff = image.describe_difference(labels, tol_mm);
  if (!diff.empty())
    throw InvalidInput(image_path + " and " + labels_path + " are on different grids: " + diff);
}

}  // namespace osteomap::io
