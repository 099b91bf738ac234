#include "osteomap/io/nifti.h"

#include <nifti2_io.h>
#include <sys/mman.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_pipeline.h>
#include <tbb/task_arena.h>
#include <tbb/task_group.h>
#include <unistd.h>
#include <zlib.h>
#ifdef OSTEOMAP_HAVE_LIBDEFLATE
#include <fcntl.h>
#include <libdeflate.h>
#endif

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <mutex>
#include <string>
#include <type_traits>
#include <vector>

#include "internal/memory_budget.h"
#include "osteomap/core/errors.h"
#include "osteomap/io/atomic_file.h"
#include "osteomap/io/dicom.h"
#include "osteomap/io/label_folder.h"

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

//! 6 significant digits, for limits in messages ("1e-10", "1.69528").
std::string short_num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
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
  int qform_code = 0, sform_code = 0;
  double quatern[3] = {};  // b, c, d
  double qoffset[3] = {};
  double srow[3][4] = {};
  char magic[4] = {};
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
  r.qform_code = int(h.qform_code);
  r.sform_code = int(h.sform_code);
  r.quatern[0] = double(h.quatern_b);
  r.quatern[1] = double(h.quatern_c);
  r.quatern[2] = double(h.quatern_d);
  r.qoffset[0] = double(h.qoffset_x);
  r.qoffset[1] = double(h.qoffset_y);
  r.qoffset[2] = double(h.qoffset_z);
  for (int c = 0; c < 4; ++c) {
    r.srow[0][c] = double(h.srow_x[c]);
    r.srow[1][c] = double(h.srow_y[c]);
    r.srow[2][c] = double(h.srow_z[c]);
  }
  std::memcpy(r.magic, h.magic, 4);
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
  if (one_file && r.magic[1] == 'i')  // "ni1" / "ni2": the voxels are in a separate .img file
    fail<IoError>(path,
                  std::string("the header's magic \"") + r.magic[0] + r.magic[1] + r.magic[2] +
                      "\" says the voxels are in a separate .img file (a .hdr/.img pair), but this is a "
                      "single-file .nii name: rename the pair to .hdr/.img, or fix the magic to \"n+" +
                      r.magic[2] + "\"");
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

// ------------------------------------------------------------------------------------------------ memory

//! v.resize(n) for a new, large buffer. On Linux the buffer is populated in one call: faulting hundreds of MB
//! in 4 KiB page by page is what reading and writing big volumes used to spend most of their time on
//! (seconds per GB on a VM), far more than zlib. Not marked for transparent huge pages: on this project's VMs
//! (bench/README.md, "Whole cases") 1.26 GB of huge pages took 0.06–2.6 s to populate, run to run (the host
//! re-supplying the 2 MB blocks the guest had reported free), 4 KiB pages a steady 0.33–0.37 s; the
//! VerSe-sized spine's read stage was 2.1–3.9 s with huge pages and 0.9–1.7 s without, run against run.
//! The call is a hint; where it is unknown or refused nothing changes.
template <class T>
void resize_large(std::vector<T>& v, std::size_t n) {
#if defined(__linux__) && defined(MADV_POPULATE_WRITE)
  constexpr std::uintptr_t kPage = std::uintptr_t(1) << 12;
  if (v.empty() && n * sizeof(T) >= (std::uintptr_t(1) << 23)) {
    v.reserve(n);
    const std::uintptr_t b = (reinterpret_cast<std::uintptr_t>(v.data()) + kPage - 1) & ~(kPage - 1);
    const std::uintptr_t e = reinterpret_cast<std::uintptr_t>(v.data() + n) & ~(kPage - 1);
    if (e > b) ::madvise(reinterpret_cast<void*>(b), e - b, MADV_POPULATE_WRITE);
  }
#endif
  v.resize(n);
}

// ------------------------------------------------------------------------------------------------ memory
// budget

}  // namespace

std::uint64_t internal::memory_budget_bytes() {
  std::uint64_t budget = 0;
  if (std::FILE* f = std::fopen("/proc/meminfo", "r")) {
    char line[256];
    while (std::fgets(line, sizeof line, f)) {
      unsigned long long kb = 0;
      if (std::sscanf(line, "MemAvailable: %llu kB", &kb) == 1) {
        budget = std::uint64_t(kb) * 1024u;
        break;
      }
    }
    std::fclose(f);
  }
  if (budget == 0) {
    const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGESIZE);
    if (pages > 0 && page > 0) budget = std::uint64_t(pages) * std::uint64_t(page);
  }
  if (const char* env = std::getenv("OSTEOMAP_MAX_MEMORY_MB")) {
    char* end = nullptr;
    const double mb = std::strtod(env, &end);
    if (end != env && mb > 0 && mb < 1e12) {
      const auto cap = std::uint64_t(mb * 1048576.0);
      budget = budget == 0 ? cap : std::min(budget, cap);
    }
  }
  return budget;
}

namespace {

using internal::memory_budget_bytes;

//! Refuses, before anything is allocated, a volume whose values (bytes_per_value each, plus the read
//! buffers) would not fit the memory budget: a 440 KB .nii.gz of zeros can declare 768³ voxels (1.8 GB as
//! float32), an 8 MB one 32 GB.
void require_memory(const std::string& path, const RawHeader& raw, int bytes_per_value) {
  const std::uint64_t need =
      std::uint64_t(raw.nvox) * std::uint64_t(bytes_per_value) + 2 * (std::uint64_t(4) << 20);
  const std::uint64_t budget = memory_budget_bytes();
  if (budget > 0 && need > budget)
    fail<InvalidInput>(path, "the volume needs " + short_num(double(need) / 1073741824.0) +
                                 " GiB in memory (" + std::to_string(raw.dim[1]) + "x" +
                                 std::to_string(raw.dim[2]) + "x" + std::to_string(raw.dim[3]) +
                                 " voxels of " + std::to_string(bytes_per_value) + " bytes), more than the " +
                                 short_num(double(budget) / 1073741824.0) +
                                 " GiB available (free memory available, or $OSTEOMAP_MAX_MEMORY_MB)");
}

// ------------------------------------------------------------------------------------------------ reading

//! Voxel bytes are decompressed and converted in chunks of this size (a multiple of every voxel size; above
//! twice the zlib buffer, so that zlib inflates straight into the chunk).
constexpr std::int64_t kReadChunk = std::int64_t(4) << 20;
//! Deflate cannot expand data by more than 1032:1 (zlib's documented maximum): a compressed file claiming
//! more voxel bytes than that is truncated, whatever its header says.
constexpr double kMaxDeflateRatio = 1032.0;

//! Waits for a task group's tasks, also when an exception leaves the scope (before the buffers they use go).
struct TaskGroupWait {
  tbb::task_group& tg;
  ~TaskGroupWait() {
    try {
      tg.wait();
    } catch (...) {
    }
  }
};

//! Where the voxels end up: allocate() returns the destination's bytes (4 per voxel: float grey levels or
//! int32 labels), which stream_voxels may use as its inflate buffer (see inflate_in_place).
struct Destination {
  unsigned char* base = nullptr;
  std::size_t bytes = 0;
};

#ifdef OSTEOMAP_HAVE_LIBDEFLATE
//! A read-only mapping of a whole file (empty when it cannot be mapped).
struct MappedFile {
  const unsigned char* data = nullptr;
  std::size_t size = 0;
  explicit MappedFile(const std::string& path) {
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) return;
    const off_t n = ::lseek(fd, 0, SEEK_END);
    if (n > 0) {
      void* p = ::mmap(nullptr, std::size_t(n), PROT_READ, MAP_PRIVATE | MAP_POPULATE, fd, 0);
      if (p != MAP_FAILED) data = static_cast<const unsigned char*>(p), size = std::size_t(n);
    }
    ::close(fd);
  }
  ~MappedFile() {
    if (data) ::munmap(const_cast<unsigned char*>(data), size);
  }
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;
};

//! libdeflate's one-call inflate of the whole gzip file `data_file` into the end of the destination: the
//! stream (header, `offset` bytes, then the voxels) is written so that its last byte is the destination's
//! last, and the stored values are then converted in order, front to back, by the sink. Each voxel's stored
//! bytes lie at or after the bytes its converted value overwrites (nbyper < 4 bytes stored per voxel, 4
//! converted), so converting in order never overwrites a value not yet read. 2–3× faster than zlib's
//! streaming inflate (bench/README.md) and no buffer beyond the destination.
//! \return false when this path does not apply (stored values of 4 or more bytes, a destination too small
//! for the header before the voxels) or libdeflate does not read exactly one gzip member holding exactly the
//! header and the voxels (corrupt data, a bad CRC, a truncated file, several members, trailing bytes): the
//! caller then streams the voxels with zlib, whose messages say what is wrong.
bool inflate_in_place(const std::string& data_file, std::int64_t offset, std::int64_t expected, int nbyper,
                      const Destination& dst, unsigned char*& voxels) {
  if (!dst.base || nbyper >= 4 || std::int64_t(dst.bytes) < offset + expected) return false;
  const MappedFile in(data_file);
  if (!in.data) return false;
  unsigned char* stream = dst.base + dst.bytes - std::size_t(offset + expected);
  std::unique_ptr<libdeflate_decompressor, void (*)(libdeflate_decompressor*)> d(
      libdeflate_alloc_decompressor(), libdeflate_free_decompressor);
  if (!d) return false;
  std::size_t used = 0, produced = 0;
  const libdeflate_result rc = libdeflate_gzip_decompress_ex(
      d.get(), in.data, in.size, stream, std::size_t(offset + expected), &used, &produced);
  if (rc != LIBDEFLATE_SUCCESS || used != in.size || produced != std::size_t(offset + expected)) return false;
  voxels = stream + offset;
  return true;
}
#endif

//! Streams the `expected` voxel bytes that follow byte `offset` of `data_file` (decompressed when gzip'd),
//! in order, in chunks of whole voxels swapped to native byte order (`swapsize` > 1: swap). niftilib's own
//! loader is not used for this: nifti_read_buffer() silently replaces NaN and infinite floats by 0, which
//! would turn a NaN label into background and NaN grey values into 0.
//! allocate() is called once it is known that the file can hold every voxel (the size on disk for raw data;
//! for gzip, the 1032:1 bound of deflate), so a truncated file with an absurd header allocates nothing; it
//! returns the Destination. Then sink(bytes, first_voxel, count) for each chunk, one chunk at a time, in
//! order; with zlib the conversion of a chunk overlaps with the decompression of the next (a TBB task). A
//! gzip file is first tried with libdeflate in place (inflate_in_place), where bytes point into the
//! destination itself. The sink must not throw.
//! \throw IoError naming `path` for a truncated file or a corrupt compressed stream.
template <class Allocate, class Sink>
void stream_voxels(const std::string& path, const std::string& data_file, std::int64_t offset,
                   std::int64_t expected, int nbyper, int swapsize, Allocate&& allocate, Sink&& sink) {
  errno = 0;
  GzPtr f(gzopen(data_file.c_str(), "rb"));
  if (!f)
    fail<IoError>(path, "cannot open the voxel data file " + data_file + ": " +
                            (errno ? std::strerror(errno) : "zlib failure"));
  {  // 1 MiB buffers for big files; small files need no more than their size (a fuzzer reads thousands)
    std::error_code size_ec;
    const auto file_bytes = fs::file_size(data_file, size_ec);
    const std::uintmax_t want = size_ec ? (std::uintmax_t(1) << 20) : file_bytes;
    gzbuffer(f.get(), unsigned(std::clamp<std::uintmax_t>(want, 8192, std::uintmax_t(1) << 20)));
  }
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

  std::vector<unsigned char> scratch(std::size_t(std::clamp<std::int64_t>(offset, 4096, 1 << 16)));
  for (std::int64_t skipped = 0; skipped < offset;) {
    const std::int64_t n =
        read_into(scratch.data(), std::min<std::int64_t>(offset - skipped, std::int64_t(scratch.size())));
    if (n == 0) throw_truncated(path, data_file, expected, 0);
    skipped += n;
  }

  std::error_code ec;
  const auto size = fs::file_size(data_file, ec);
  if (gzdirect(f.get())) {
    // Uncompressed: the size on disk tells whether everything is there.
    const std::int64_t found = ec ? 0 : std::max<std::int64_t>(0, std::int64_t(size) - offset);
    if (found < expected) throw_truncated(path, data_file, expected, found);
  } else if (!ec && double(offset) + double(expected) > kMaxDeflateRatio * double(size) + 65536.0) {
    // More than the file can hold: count what is there (in the small buffer) for the message.
    std::int64_t found = 0;
    for (std::int64_t n; (n = read_into(scratch.data(), std::int64_t(scratch.size()))) > 0;) found += n;
    throw_truncated(path, data_file, expected, found);
  }
  const Destination dst = allocate();

  const std::int64_t chunk = std::min(kReadChunk, expected);
#ifdef OSTEOMAP_HAVE_LIBDEFLATE
  if (unsigned char* voxels = nullptr;
      !gzdirect(f.get()) && inflate_in_place(data_file, offset, expected, nbyper, dst, voxels)) {
    for (std::int64_t first_byte = 0; first_byte < expected; first_byte += chunk) {
      unsigned char* bytes = voxels + first_byte;
      const std::int64_t count = std::min(chunk, expected - first_byte) / nbyper;
      if (swapsize > 1) nifti_swap_Nbytes(count, swapsize, bytes);
      sink(static_cast<const unsigned char*>(bytes), first_byte / nbyper, count);
    }
    return;  // libdeflate checked the gzip trailer (CRC and length)
  }
#else
  (void)dst;
#endif
  std::vector<unsigned char> buf[2];
  for (auto& b : buf) resize_large(b, std::size_t(chunk));
  tbb::task_group tg;
  TaskGroupWait wait_on_exit{tg};
  std::int64_t got = 0;
  for (int cur = 0; got < expected; cur ^= 1) {
    const std::int64_t want = std::min(chunk, expected - got);
    const std::int64_t n = read_into(buf[cur].data(), want);
    if (n < want) throw_truncated(path, data_file, expected, got + n);
    tg.wait();  // the previous chunk is converted: its buffer (the other one) is free
    unsigned char* bytes = buf[cur].data();
    const std::int64_t first = got / nbyper, count = n / nbyper;
    tg.run([&sink, bytes, first, count, swapsize] {
      if (swapsize > 1) nifti_swap_Nbytes(count, swapsize, bytes);
      sink(static_cast<const unsigned char*>(bytes), first, count);
    });
    got += n;
  }
  tg.wait();
  // Reading on to the end of the stream makes zlib verify the gzip trailer (CRC and length); a stream cut
  // inside its trailer still holds every voxel but is a damaged copy all the same.
  unsigned char extra = 0;
  if (gzread(f.get(), &extra, 1) < 0)
    fail<IoError>(path, "corrupt compressed data (zlib: " + zlib_problem(f.get(), data_file) + ")");
  if (!gzdirect(f.get()) && !zlib_problem(f.get(), data_file).empty())
    fail<IoError>(path, "truncated: the gzip stream ends inside its trailer (" +
                            zlib_problem(f.get(), data_file) + ")");
}

//! Header read and validated (by us and by niftilib), affine chosen; the voxels are streamed by read_voxels.
struct Loaded {
  RawHeader raw;
  NimPtr nim;  // header only: nim->data stays null
  Grid grid;
  std::string affine_source;
  std::string spatial_units;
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

//! Limits of the affines osteomap accepts (docs/limits.md): voxel spacing (norm of each column) within
//! [1e-6, 1e6] mm, the unit axes not (nearly) linearly dependent, the origin within 1e9 mm of the scanner
//! origin. Beyond them world ↔ index conversions lose every digit. \throw InvalidInput saying which.
void check_affine(const std::string& path, const std::string& source, const Mat4& a) {
  if (!a.topRows<3>().allFinite()) fail<InvalidInput>(path, source + ": the affine has non-finite entries");
  Mat3 unit;
  for (int c = 0; c < 3; ++c) {
    const double sp = a.block<3, 1>(0, c).norm();
    if (!(sp >= 1e-6))
      fail<InvalidInput>(path, source + ": voxel spacing along array axis " + std::to_string(c) + " is " +
                                   short_num(sp) + " mm, below the 1e-6 mm osteomap accepts");
    if (!(sp <= 1e6))
      fail<InvalidInput>(path, source + ": voxel spacing along array axis " + std::to_string(c) + " is " +
                                   short_num(sp) + " mm, above the 1e6 mm osteomap accepts");
    unit.col(c) = a.block<3, 1>(0, c) / sp;
  }
  const double det = unit.determinant();
  if (!(std::abs(det) > 1e-6))
    fail<InvalidInput>(path,
                       source +
                           ": singular affine: its axes are (nearly) linearly dependent (the determinant of "
                           "the unit axes is " +
                           short_num(det) + ")");
  const double origin = a.block<3, 1>(0, 3).norm();
  if (!(origin <= 1e9))
    fail<InvalidInput>(path, source + ": the origin lies " + short_num(origin) +
                                 " mm from the scanner origin, beyond the "
                                 "1e9 mm osteomap accepts");
}

//! The first voxel that cannot be converted: its index and what is wrong with it (" holds ..."). The
//! message is made once the grid is known, after the voxel data (truncation is reported first).
struct BadVoxel {
  std::int64_t index = -1;
  std::string what;
};

//! Reads `path`: header, then the voxels through sink(bytes, first_voxel, count) (see stream_voxels), after
//! prepare(header) (which allocates); then the affine. Errors come in that order: header, truncated or
//! corrupt voxel data, affine, and last (thrown here) the first voxel recorded in `bad`.
template <class Prepare, class Sink>
Loaded load(const std::string& path, Prepare&& prepare, Sink&& sink, const BadVoxel& bad) {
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
  const bool swap = nim.swapsize > 1 && nim.byteorder != nifti_short_order();
  stream_voxels(
      path, data_file, nim.iname_offset, raw.data_bytes, raw.nbyper, swap ? nim.swapsize : 0,
      [&] { return prepare(raw); }, sink);

  Mat4 a = Mat4::Identity();
  if (nim.sform_code > 0) {
    // niftilib copies the rows as they are; checked here so that the message names the field.
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c)
        if (!std::isfinite(raw.srow[r][c]))
          fail<InvalidInput>(path, std::string("invalid sform: srow_") + "xyz"[r] + "[" + std::to_string(c) +
                                       "] = " + num(raw.srow[r][c]));
    a = to_eigen(nim.sto_xyz);
    out.affine_source = "sform";
  } else if (nim.qform_code > 0) {
    // niftilib reads a NaN quaternion or offset as 0 (a silently moved or rotated image): refused.
    static const char* const qn[3] = {"quatern_b", "quatern_c", "quatern_d"};
    static const char* const on[3] = {"qoffset_x", "qoffset_y", "qoffset_z"};
    for (int k = 0; k < 3; ++k) {
      if (!std::isfinite(raw.quatern[k]))
        fail<InvalidInput>(path, std::string("invalid qform: ") + qn[k] + " = " + num(raw.quatern[k]));
      if (!std::isfinite(raw.qoffset[k]))
        fail<InvalidInput>(path, std::string("invalid qform: ") + on[k] + " = " + num(raw.qoffset[k]));
    }
    const double q2 =
        raw.quatern[0] * raw.quatern[0] + raw.quatern[1] * raw.quatern[1] + raw.quatern[2] * raw.quatern[2];
    if (q2 > 1.001)
      fail<InvalidInput>(path, "invalid qform: quatern_b^2 + quatern_c^2 + quatern_d^2 = " + num(q2) +
                                   " exceeds 1 (not a unit quaternion)");
    a = to_eigen(nim.qto_xyz);
    out.affine_source = "qform";
  } else {
    for (int d = 0; d < 3; ++d) a(d, d) = raw.pixdim[d + 1];
    out.affine_source = "pixdim";
  }
  // The affine is in the header's spatial units; osteomap's world is millimetres (as ITK's reader does).
  // Without this a file in metres would be read 1000x too small, and every distance and threshold with it.
  switch (nim.xyz_units) {
    case NIFTI_UNITS_METER:
      a.topRows<3>() *= 1000.0;
      out.spatial_units = "m";
      break;
    case NIFTI_UNITS_MICRON:
      a.topRows<3>() *= 1e-3;
      out.spatial_units = "um";
      break;
    case NIFTI_UNITS_MM:
      out.spatial_units = "mm";
      break;
    default:
      out.spatial_units = "unknown";  // read as mm, the convention of every scanner and segmenter
  }
  check_affine(path, out.affine_source, a);
  try {
    out.grid = Grid({raw.dim[1], raw.dim[2], raw.dim[3]}, a);
  } catch (const InvalidInput& e) {
    fail<InvalidInput>(path, out.affine_source + ": " + e.what());
  }
  if (bad.index >= 0) fail<InvalidInput>(path, voxel_string(out.grid, std::size_t(bad.index)) + bad.what);
  return out;
}

void fill_info(NiftiInfo* info, const Loaded& l, double slope, double inter) {
  if (!info) return;
  info->version = l.raw.version;
  info->datatype = l.raw.datatype;
  info->datatype_name = datatype_name(l.raw.datatype);
  info->affine_source = l.affine_source;
  info->spatial_units = l.spatial_units;
  info->scl_slope = slope;
  info->scl_inter = inter;
}

// ------------------------------------------------------------------------------------------------
// conversions

//! Converts `count` stored values of type T (native byte order) to grey levels dst[0..count), scaled;
//! records the first one beyond float32 in `bad` (and stops there).
template <class T>
void convert_image(const unsigned char* src, std::int64_t first, std::int64_t count, float* dst, double slope,
                   double inter, BadVoxel& bad) {
  for (std::int64_t i = 0; i < count; ++i) {
    T s;
    std::memcpy(&s, src + std::size_t(i) * sizeof(T), sizeof(T));
    const double v = double(s) * slope + inter;
    const float f = float(v);
    if (std::isfinite(v) && !std::isfinite(f)) {
      bad = {first + i, " holds " + num(v) + ", beyond the float32 range"};
      return;
    }
    dst[i] = f;
  }
}

//! The same for labels: integers as stored, integral floats; records the first value that is not an int32.
template <class T>
void convert_labels(const unsigned char* src, std::int64_t first, std::int64_t count, std::int32_t* dst,
                    BadVoxel& bad) {
  for (std::int64_t i = 0; i < count; ++i) {
    T v;
    std::memcpy(&v, src + std::size_t(i) * sizeof(T), sizeof(T));
    if constexpr (std::is_floating_point_v<T>) {
      const double d = double(v);
      if (!std::isfinite(d) || d != std::floor(d)) {
        bad = {first + i, " holds " + num(d) + ", not an integer label"};
        return;
      }
      if (d < double(std::numeric_limits<std::int32_t>::min()) ||
          d > double(std::numeric_limits<std::int32_t>::max())) {
        bad = {first + i, " holds label " + num(d) + ", outside the int32 range"};
        return;
      }
    } else {
      if (!fits_int32(v)) {
        bad = {first + i, " holds label " + std::to_string(v) + ", outside the int32 range"};
        return;
      }
    }
    dst[i] = std::int32_t(v);
  }
}

//! std::round (to nearest, halves away from zero) without the libm call: below 2^52 the fraction left by
//! truncation is exact, and above it every double is an integer already.
inline double round_half_away(double x) {
  if (!(std::abs(x) < 4503599627370496.0)) return std::round(x);  // 2^52; also NaN and ±inf
  const double t = std::copysign(double(std::int64_t(x)), x);     // keeps the sign of -0.4 → -0
  const double f = x - t;
  return f >= 0.5 ? t + 1.0 : f <= -0.5 ? t - 1.0 : t;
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
    const double r = round_half_away(double(v));
    double lo = 0, hi_excl = 0;
    integer_range<T>(lo, hi_excl);
    if (!(r >= lo && r < hi_excl)) return false;  // also rejects NaN
    out = T(r);
    return true;
  }
}

//! Checks that every value fits the stored type T. \throw InvalidInput naming the first that does not
//! (the lowest index, whatever the thread count).
template <class T, class V>
void check_storable(const std::vector<V>& src, const std::string& path, const Grid& g, int dt) {
  std::atomic<std::size_t> first_bad{src.size()};
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, src.size(), std::size_t(1) << 16),
                    [&](const tbb::blocked_range<std::size_t>& r) {
                      if (r.begin() >= first_bad.load(std::memory_order_relaxed)) return;
                      for (std::size_t i = r.begin(); i < r.end(); ++i) {
                        T t;
                        if (!to_stored(src[i], t)) {
                          std::size_t cur = first_bad.load(std::memory_order_relaxed);
                          while (i < cur && !first_bad.compare_exchange_weak(cur, i)) {
                          }
                          return;
                        }
                      }
                    });
  const std::size_t i = first_bad.load();
  if (i < src.size())
    fail<InvalidInput>(path, "value " + num(double(src[i])) + " at " + voxel_string(g, i) +
                                 " cannot be stored as " + datatype_name(dt));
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

//! Checks the file written: it exists and holds `expected` bytes (decompressed size from the gzip trailer).
void verify_written(const std::string& path, const std::string& file, std::int64_t expected, bool gz) {
  std::error_code ec;
  const auto size = fs::file_size(file, ec);
  if (ec) fail<IoError>(path, "write failed: the file was not created");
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

// ------------------------------------------------------------------------------------------------ writing

//! zlib level of the .nii.gz osteomap writes. On CT volumes (noise in the low bits) level 2 gives the size
//! of zlib's default level 6 (within 0.1% on the VerSe-sized bench volume) five times faster; masks come
//! out larger than at level 6 (1.4 vs 0.3 MB for 315 MB of int16 labels), which is still nothing.
constexpr int kGzipLevel = 2;
//! The stream (header + voxels) is deflated in independent jobs of this many bytes (a multiple of every
//! voxel size), in parallel, each primed with the 32 KiB before it (as pigz does) and ended on a byte
//! boundary (Z_SYNC_FLUSH), so that the jobs concatenate into one ordinary gzip member. The bytes written do
//! not depend on the thread count.
constexpr std::int64_t kWriteChunk = std::int64_t(1) << 20;
constexpr std::int64_t kDictBytes = 32768;

//! The bytes niftilib puts before the voxels of `nim` written as one .nii file: the NIfTI-1 header, or the
//! NIfTI-2 header when a dimension does not fit NIfTI-1 (as niftilib 3's writer decides), and the 4-byte
//! extender (no extensions), up to vox_offset.
std::vector<unsigned char> header_bytes(const std::string& path, nifti_image& nim) {
  nim.nifti_type = NIFTI_FTYPE_NIFTI1_1;
  nifti_set_iname_offset(&nim, 1);
  std::vector<unsigned char> out;
  nifti_1_header h1;
  // Dimensions beyond int16 go to NIfTI-2 directly (niftilib's conversion would print a notice first).
  const bool big = std::max({nim.nx, nim.ny, nim.nz}) > kMaxNifti1Dim;
  if (!big && nifti_convert_nim2n1hdr(&nim, &h1) == 0) {
    out.assign(reinterpret_cast<const unsigned char*>(&h1), reinterpret_cast<const unsigned char*>(&h1 + 1));
  } else {
    nifti_set_iname_offset(&nim, 2);
    nifti_2_header h2;
    if (nifti_convert_nim2n2hdr(&nim, &h2) != 0) fail<IoError>(path, "niftilib cannot make a header");
    // Single-file magic "n+2": niftilib writes the pair magic "ni2" unless nifti_type is NIFTI2_1, and with
    // that type nifti_set_iname_offset gives no single-file offset.
    std::memcpy(h2.magic, "n+2\0\r\n\032\n", 8);
    out.assign(reinterpret_cast<const unsigned char*>(&h2), reinterpret_cast<const unsigned char*>(&h2 + 1));
  }
  if (nim.iname_offset < std::int64_t(out.size()) + 4 || nim.iname_offset % 8 != 0)
    fail<IoError>(path, "niftilib sets an unexpected voxel offset " + std::to_string(nim.iname_offset));
  out.resize(std::size_t(nim.iname_offset), 0);  // extender {0, 0, 0, 0}: no extensions; padding
  return out;
}

struct FileClose {
  void operator()(std::FILE* f) const { std::fclose(f); }
};
using FilePtr = std::unique_ptr<std::FILE, FileClose>;

//! Writes header + voxels to `file`, deflated when gz. fill(first_voxel, count, dst) writes voxels in the
//! stored type and byte order; it is called in parallel on disjoint ranges.
//! \throw IoError naming `path` when writing fails.
template <class Fill>
void write_stream(const std::string& path, std::FILE* file, const std::vector<unsigned char>& header,
                  std::int64_t nvox, int nbyper, bool gz, Fill&& fill) {
  const std::int64_t hdr = std::int64_t(header.size()), total = hdr + nvox * nbyper;
  // Bytes [b, e) of the stream: header then voxels (hdr and b are multiples of nbyper: whole voxels).
  auto fill_stream = [&](std::int64_t b, std::int64_t e, unsigned char* dst) {
    if (b < hdr) {
      const std::int64_t n = std::min(e, hdr) - b;
      std::memcpy(dst, header.data() + b, std::size_t(n));
      dst += n;
      b += n;
    }
    if (b < e) fill((b - hdr) / nbyper, (e - b) / nbyper, dst);
  };
  auto put = [&](const void* p, std::size_t n) {
    if (n && std::fwrite(p, 1, n, file) != n)
      fail<IoError>(path, std::string("write failed: ") + std::strerror(errno) + " (disk full?)");
  };
  if (gz) {
    const unsigned char xfl = kGzipLevel == 9 ? 2 : kGzipLevel < 2 ? 4 : 0;  // as zlib's gzip header
    const unsigned char head[10] = {0x1f, 0x8b, 8, 0, 0, 0, 0, 0, xfl, 3};  // deflate, no name, mtime 0, Unix
    put(head, sizeof head);
  }
  struct Job {
    std::int64_t begin = 0, end = 0;
    std::vector<unsigned char> bytes;  // deflated (gz) or plain
    uLong crc = 0;
  };
  const std::int64_t njobs = (total + kWriteChunk - 1) / kWriteChunk;
  std::int64_t next = 0;
  uLong crc = crc32(0L, Z_NULL, 0);
  const int tokens = 2 * tbb::this_task_arena::max_concurrency();
  tbb::parallel_pipeline(
      std::size_t(std::max(tokens, 2)),
      tbb::make_filter<void, std::int64_t>(tbb::filter_mode::serial_in_order,
                                           [&](tbb::flow_control& fc) -> std::int64_t {
                                             if (next >= njobs) {
                                               fc.stop();
                                               return 0;
                                             }
                                             return next++;
                                           }) &
          tbb::make_filter<std::int64_t, Job>(
              tbb::filter_mode::parallel,
              [&](std::int64_t c) {
                Job job;
                job.begin = c * kWriteChunk;
                job.end = std::min(total, job.begin + kWriteChunk);
                const std::size_t n = std::size_t(job.end - job.begin);
                if (!gz) {
                  job.bytes.resize(n);
                  fill_stream(job.begin, job.end, job.bytes.data());
                  return job;
                }
                std::vector<unsigned char> in(n + std::size_t(kDictBytes));
                const std::int64_t dict = std::min(kDictBytes, job.begin);
                fill_stream(job.begin - dict, job.end, in.data());
                job.crc = crc32(0L, in.data() + dict, uInt(n));
                z_stream z{};
                if (deflateInit2(&z, kGzipLevel, Z_DEFLATED, -15, 8, Z_DEFAULT_STRATEGY) != Z_OK)
                  fail<IoError>(path, "write failed: zlib cannot start (out of memory?)");
                if (dict > 0) deflateSetDictionary(&z, in.data(), uInt(dict));
                const bool last = job.end == total;
                job.bytes.resize(deflateBound(&z, uLong(n)) + 64);
                z.next_in = in.data() + dict;
                z.avail_in = uInt(n);
                std::size_t done = 0;
                int rc = Z_OK;
                for (;;) {
                  z.next_out = job.bytes.data() + done;
                  z.avail_out = uInt(job.bytes.size() - done);
                  rc = deflate(&z, last ? Z_FINISH : Z_SYNC_FLUSH);
                  done = job.bytes.size() - z.avail_out;
                  if (z.avail_out != 0 || rc == Z_STREAM_END) break;
                  job.bytes.resize(job.bytes.size() * 2);
                }
                deflateEnd(&z);
                if (rc != (last ? Z_STREAM_END : Z_OK) || z.avail_in != 0)
                  fail<IoError>(path, "write failed: zlib error " + std::to_string(rc));
                job.bytes.resize(done);
                return job;
              }) &
          tbb::make_filter<Job, void>(tbb::filter_mode::serial_in_order, [&](const Job& job) {
            put(job.bytes.data(), job.bytes.size());
            if (gz) crc = crc32_combine(crc, job.crc, z_off_t(job.end - job.begin));
          }));
  if (gz) {
    const auto isize = std::uint32_t(std::uint64_t(total));
    const unsigned char tail[8] = {(unsigned char)(crc),         (unsigned char)(crc >> 8),
                                   (unsigned char)(crc >> 16),   (unsigned char)(crc >> 24),
                                   (unsigned char)(isize),       (unsigned char)(isize >> 8),
                                   (unsigned char)(isize >> 16), (unsigned char)(isize >> 24)};
    put(tail, sizeof tail);
  }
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
  visit_datatype(dt, [&](auto tag) { check_storable<decltype(tag)>(vol.data, path, g, dt); });

  // The header as niftilib makes it (no voxel buffer: the voxels are converted chunk by chunk).
  const std::int64_t dims[8] = {3, g.nx(), g.ny(), g.nz(), 1, 1, 1, 1};
  NimPtr nim(nifti_make_new_nim(dims, dt, 0));
  if (!nim) fail<IoError>(path, "cannot allocate the NIfTI image (out of memory?)");
  set_geometry(*nim, g);
  nim->scl_slope = 1.0;
  nim->scl_inter = 0.0;
  nim->cal_min = nim->cal_max = 0.0;
  std::snprintf(nim->descrip, sizeof nim->descrip, "osteomap %s", OSTEOMAP_VERSION);

  AtomicPath out(path);
  errno = 0;
  FilePtr file(std::fopen(out.temp().c_str(), "wb"));
  if (!file) {
    const std::string dir = fs::path(path).parent_path().string();
    fail<IoError>(path, "cannot create a file in " + (dir.empty() ? std::string(".") : dir) + ": " +
                            std::strerror(errno));
  }
  if (nifti_set_filenames(nim.get(), out.temp().c_str(), 0, 1) != 0)
    fail<IoError>(path, "niftilib rejects the file name " + out.temp());
  const std::vector<unsigned char> header = header_bytes(path, *nim);
  const int nbyper = nim->nbyper;
  visit_datatype(dt, [&](auto tag) {
    using T = decltype(tag);
    write_stream(path, file.get(), header, g.size(), nbyper, ext == ".nii.gz",
                 [&](std::int64_t first, std::int64_t count, unsigned char* dst) {
                   for (std::int64_t i = 0; i < count; ++i) {
                     T t{};
                     to_stored(vol.data[std::size_t(first + i)], t);  // checked above
                     std::memcpy(dst + std::size_t(i) * sizeof(T), &t, sizeof(T));
                   }
                 });
  });
  errno = 0;
  if (std::fclose(file.release()) != 0)
    fail<IoError>(path, std::string("write failed: ") + std::strerror(errno) + " (disk full?)");
  verify_written(path, out.temp(), std::int64_t(header.size()) + g.size() * nbyper, ext == ".nii.gz");
  out.commit();
}

}  // namespace

ImageVolume read_image(const std::string& path, NiftiInfo* info) {
  if (is_dicom_input(path)) {
    ImageVolume v = read_dicom_series(path);
    if (info) {
      *info = NiftiInfo{};
      info->datatype_name = "DICOM";
      info->affine_source = "dicom";
      info->spatial_units = "mm";
    }
    return v;
  }
  ImageVolume out;
  BadVoxel bad;
  double slope = 1.0, inter = 0.0;
  int datatype = 0;
  auto prepare = [&](const RawHeader& raw) {
    require_memory(path, raw, int(sizeof(float)));
    slope = raw.scl_slope;
    inter = raw.scl_inter;
    if (!(std::isfinite(slope) && slope != 0.0)) {
      slope = 1.0;
      inter = 0.0;
    } else if (!std::isfinite(inter)) {
      inter = 0.0;
    }
    datatype = raw.datatype;
    resize_large(out.data, std::size_t(raw.nvox));
    return Destination{reinterpret_cast<unsigned char*>(out.data.data()), out.data.size() * sizeof(float)};
  };
  auto sink = [&](const unsigned char* bytes, std::int64_t first, std::int64_t count) {
    if (bad.index >= 0) return;
    visit_datatype(datatype, [&](auto tag) {
      convert_image<decltype(tag)>(bytes, first, count, out.data.data() + first, slope, inter, bad);
    });
  };
  const Loaded l = load(path, prepare, sink, bad);
  out.grid = l.grid;
  fill_info(info, l, slope, inter);
  return out;
}

LabelVolume read_labels(const std::string& path, NiftiInfo* info) {
  if (fs::is_directory(path)) {
    LabelVolume v = read_label_folder(path);
    if (info) {
      *info = NiftiInfo{};
      info->datatype_name = "FOLDER";
      info->affine_source = "masks";
      info->spatial_units = "mm";
    }
    return v;
  }
  if (is_dicom_input(path))
    fail<InvalidInput>(
        path,
        "a DICOM file given as a label mask: DICOM-SEG is not read; convert the segmentation to "
        "NIfTI");
  LabelVolume out;
  BadVoxel bad;
  int datatype = 0;
  auto prepare = [&](const RawHeader& raw) {
    require_memory(path, raw, int(sizeof(std::int32_t)));
    datatype = raw.datatype;
    resize_large(out.data, std::size_t(raw.nvox));
    return Destination{reinterpret_cast<unsigned char*>(out.data.data()),
                       out.data.size() * sizeof(std::int32_t)};
  };
  auto sink = [&](const unsigned char* bytes, std::int64_t first, std::int64_t count) {
    if (bad.index >= 0) return;
    visit_datatype(datatype, [&](auto tag) {
      convert_labels<decltype(tag)>(bytes, first, count, out.data.data() + first, bad);
    });
  };
  const Loaded l = load(path, prepare, sink, bad);
  out.grid = l.grid;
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
