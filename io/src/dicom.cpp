// DICOM series → ImageVolume through GDCM (the only translation unit that includes GDCM).
#include "osteomap/io/dicom.h"

#include <gdcmDataSet.h>
#include <gdcmFile.h>
#include <gdcmImage.h>
#include <gdcmImageReader.h>
#include <gdcmReader.h>
#include <gdcmStringFilter.h>
#include <gdcmTag.h>
#include <gdcmTrace.h>
#include <gdcmTransferSyntax.h>
#include <gdcmUIDs.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <set>
#include <sstream>

#include "internal/memory_budget.h"
#include "osteomap/core/errors.h"
#include "osteomap/core/statistics.h"

namespace osteomap::io {

namespace {

namespace fs = std::filesystem;

const gdcm::Tag kPixelData(0x7fe0, 0x0010);
const gdcm::Tag kSeriesUid(0x0020, 0x000e);
const gdcm::Tag kSeriesDescription(0x0008, 0x103e);
const gdcm::Tag kModality(0x0008, 0x0060);
const gdcm::Tag kRows(0x0028, 0x0010);
const gdcm::Tag kColumns(0x0028, 0x0011);
const gdcm::Tag kPixelSpacing(0x0028, 0x0030);
const gdcm::Tag kPosition(0x0020, 0x0032);
const gdcm::Tag kOrientation(0x0020, 0x0037);
const gdcm::Tag kBitsAllocated(0x0028, 0x0100);
const gdcm::Tag kBitsStored(0x0028, 0x0101);
const gdcm::Tag kPixelRepresentation(0x0028, 0x0103);
const gdcm::Tag kSamplesPerPixel(0x0028, 0x0002);
const gdcm::Tag kNumberOfFrames(0x0028, 0x0008);
const gdcm::Tag kRescaleSlope(0x0028, 0x1053);
const gdcm::Tag kRescaleIntercept(0x0028, 0x1052);
const gdcm::Tag kSliceThickness(0x0018, 0x0050);

// Tolerances of the geometry checks (mm, or direction-cosine units).
constexpr double kOrientationTol = 1e-4;  // |Δ direction cosine| between slices
constexpr double kTiltTolMm = 0.01;       // slice position off the normal through the first slice
constexpr double kCosineUnitTol = 1e-3;   // |row| = |col| = 1, row · col = 0

[[noreturn]] void fail_input(const std::string& where, const std::string& what) {
  throw InvalidInput(where + ": " + what);
}
[[noreturn]] void fail_io(const std::string& where, const std::string& what) {
  throw IoError(where + ": " + what);
}

std::string num(double v, int digits = 6) {
  std::ostringstream s;
  s.precision(digits);
  s << v;
  return s.str();
}

//! GDCM reports through its own streams; osteomap says what matters in its exceptions.
void quiet_gdcm() {
  static std::once_flag once;
  std::call_once(once, [] {
    gdcm::Trace::DebugOff();
    gdcm::Trace::WarningOff();
    gdcm::Trace::ErrorOff();
  });
}

std::string trim(std::string s) {
  while (!s.empty() && (s.back() == ' ' || s.back() == '\0')) s.pop_back();
  std::size_t b = 0;
  while (b < s.size() && s[b] == ' ') ++b;
  return s.substr(b);
}

//! Backslash-separated decimal strings (DS, IS) as numbers; an empty vector when absent or not numeric.
std::vector<double> numbers(const std::string& s) {
  std::vector<double> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, '\\')) {
    item = trim(item);
    if (item.empty()) return {};
    char* end = nullptr;
    const double v = std::strtod(item.c_str(), &end);
    if (end == item.c_str() || *end != '\0' || !std::isfinite(v)) return {};
    out.push_back(v);
  }
  return out;
}

//! What the header pass keeps of one file.
struct Slice {
  std::string file;
  std::string series_uid, description, modality, transfer_syntax;
  long rows = 0, columns = 0, bits_allocated = 0, bits_stored = 0, pixel_representation = 0;
  long samples = 1, frames = 1;
  std::vector<double> pixel_spacing, position, orientation;
  double slope = 1.0, intercept = 0.0;
  double thickness = 0;  // SliceThickness, 0 when absent
  double s = 0;          // position along the normal
};

std::string rel(const fs::path& file, const fs::path& folder) {
  std::error_code ec;
  const fs::path r = fs::relative(file, folder, ec);
  return ec || r.empty() ? file.string() : r.string();
}

//! Reads the header of a file up to its pixels. false when it is not DICOM, or a DICOM file without pixels.
bool read_header(const fs::path& file, Slice& out) {
  gdcm::Reader reader;
  reader.SetFileName(file.string().c_str());
  if (!reader.ReadUpToTag(kPixelData, {kPixelData})) return false;
  const gdcm::DataSet& ds = reader.GetFile().GetDataSet();
  // ReadUpToTag stops before the pixels: an image is a file with an image pixel module (Rows, Columns).
  if (!ds.FindDataElement(kRows) || !ds.FindDataElement(kColumns)) return false;
  gdcm::StringFilter sf;
  sf.SetFile(reader.GetFile());
  auto str = [&](const gdcm::Tag& t) { return ds.FindDataElement(t) ? trim(sf.ToString(t)) : std::string(); };
  auto integer = [&](const gdcm::Tag& t, long fallback) {
    const auto v = numbers(str(t));
    return v.size() == 1 ? long(v[0]) : fallback;
  };
  out.file = file.string();
  out.series_uid = str(kSeriesUid);
  out.description = str(kSeriesDescription);
  out.modality = str(kModality);
  const gdcm::TransferSyntax& ts = reader.GetFile().GetHeader().GetDataSetTransferSyntax();
  out.transfer_syntax = ts.GetString() ? ts.GetString() : "?";
  gdcm::UIDs name;
  if (ts.GetString() && name.SetFromUID(ts.GetString()) && name.GetName())
    out.transfer_syntax += std::string(" (") + name.GetName() + ")";
  out.rows = integer(kRows, 0);
  out.columns = integer(kColumns, 0);
  out.bits_allocated = integer(kBitsAllocated, 0);
  out.bits_stored = integer(kBitsStored, out.bits_allocated);
  out.pixel_representation = integer(kPixelRepresentation, 0);
  out.samples = integer(kSamplesPerPixel, 1);
  out.frames = integer(kNumberOfFrames, 1);
  out.pixel_spacing = numbers(str(kPixelSpacing));
  out.position = numbers(str(kPosition));
  out.orientation = numbers(str(kOrientation));
  const auto slope = numbers(str(kRescaleSlope)), intercept = numbers(str(kRescaleIntercept));
  out.slope = slope.size() == 1 && slope[0] != 0.0 ? slope[0] : 1.0;
  out.intercept = intercept.size() == 1 ? intercept[0] : 0.0;
  const auto thickness = numbers(str(kSliceThickness));
  out.thickness = thickness.size() == 1 && thickness[0] > 0 ? thickness[0] : 0.0;
  return true;
}

//! Every regular file under the folder, sorted by path (recursively).
std::vector<fs::path> files_under(const fs::path& folder) {
  std::error_code ec;
  if (!fs::exists(folder, ec)) fail_io(folder.string(), "no such folder");
  if (!fs::is_directory(folder, ec)) fail_io(folder.string(), "not a folder");
  std::vector<fs::path> files;
  for (fs::recursive_directory_iterator it(folder, fs::directory_options::skip_permission_denied, ec), end;
       !ec && it != end; it.increment(ec))
    if (it->is_regular_file(ec)) files.push_back(it->path());
  if (ec) fail_io(folder.string(), "cannot list the folder: " + ec.message());
  std::sort(files.begin(), files.end());
  if (files.empty()) fail_io(folder.string(), "empty folder: no DICOM files");
  return files;
}

//! The headers of every DICOM image file under the folder; `skipped` counts the other files.
std::vector<Slice> read_headers(const fs::path& folder, std::size_t& skipped) {
  quiet_gdcm();
  const std::vector<fs::path> files = files_under(folder);
  std::vector<Slice> slices;
  skipped = 0;
  for (const auto& f : files) {
    Slice s;
    if (read_header(f, s))
      slices.push_back(std::move(s));
    else
      ++skipped;
  }
  if (slices.empty())
    fail_io(folder.string(), "no DICOM image among its " + std::to_string(files.size()) + " files (e.g. " +
                                 rel(files.front(), folder) + ")");
  return slices;
}

std::vector<DicomSeriesSummary> summarise(const std::vector<Slice>& slices, const fs::path& folder) {
  std::map<std::string, DicomSeriesSummary> by_uid;
  for (const auto& s : slices) {
    auto& d = by_uid[s.series_uid];
    if (d.files == 0) {
      d.uid = s.series_uid;
      d.description = s.description;
      d.modality = s.modality;
      d.first_file = rel(s.file, folder);
    }
    ++d.files;
  }
  std::vector<DicomSeriesSummary> out;
  for (auto& [uid, d] : by_uid) out.push_back(d);
  return out;
}

using V3 = Eigen::Vector3d;

V3 v3(const std::vector<double>& v, std::size_t first) {
  return V3(v[first], v[first + 1], v[first + 2]);
}

//! Checks one slice on its own and against the first one.
void check_slice(const Slice& s, const Slice& first, const fs::path& folder) {
  const std::string where = folder.string() + ": " + rel(s.file, folder);
  if (s.frames != 1)
    fail_input(where,
               std::to_string(s.frames) +
                   " frames in one file (enhanced multi-frame DICOM is not read: convert the series with "
                   "dcm2niix and give the NIfTI)");
  if (s.samples != 1)
    fail_input(where, std::to_string(s.samples) + " samples per pixel (colour): a CT/MR series has one");
  if (s.rows <= 0 || s.columns <= 0) fail_input(where, "no Rows/Columns");
  if (s.pixel_spacing.size() != 2 || !(s.pixel_spacing[0] > 0) || !(s.pixel_spacing[1] > 0))
    fail_input(where, "no valid PixelSpacing (0028,0030)");
  if (s.position.size() != 3) fail_input(where, "no valid ImagePositionPatient (0020,0032)");
  if (s.orientation.size() != 6) fail_input(where, "no valid ImageOrientationPatient (0020,0037)");
  const V3 r = v3(s.orientation, 0), c = v3(s.orientation, 3);
  if (std::abs(r.norm() - 1) > kCosineUnitTol || std::abs(c.norm() - 1) > kCosineUnitTol ||
      std::abs(r.dot(c)) > kCosineUnitTol)
    fail_input(where, "ImageOrientationPatient is not two orthogonal unit vectors");
  if (&s == &first) return;
  const std::string other = rel(first.file, folder);
  if (s.rows != first.rows || s.columns != first.columns)
    fail_input(where, std::to_string(s.rows) + " rows x " + std::to_string(s.columns) + " columns, but " +
                          other + " has " + std::to_string(first.rows) + " x " +
                          std::to_string(first.columns) + ": slices of different sizes are not one volume");
  if (std::abs(s.pixel_spacing[0] - first.pixel_spacing[0]) > 1e-6 * first.pixel_spacing[0] ||
      std::abs(s.pixel_spacing[1] - first.pixel_spacing[1]) > 1e-6 * first.pixel_spacing[1])
    fail_input(where, "pixel spacing " + num(s.pixel_spacing[0]) + "\\" + num(s.pixel_spacing[1]) +
                          " mm, but " + other + " has " + num(first.pixel_spacing[0]) + "\\" +
                          num(first.pixel_spacing[1]) +
                          ": slices of different pixel sizes are not one volume");
  if (s.bits_allocated != first.bits_allocated || s.pixel_representation != first.pixel_representation)
    fail_input(where, "pixel format differs from " + other);
  double d = 0;
  for (int a = 0; a < 6; ++a) d = std::max(d, std::abs(s.orientation[a] - first.orientation[a]));
  if (d > kOrientationTol) {
    const V3 n0 = v3(first.orientation, 0).cross(v3(first.orientation, 3)).normalized();
    const V3 n1 = r.cross(c).normalized();
    const double deg = std::acos(std::clamp(n0.dot(n1), -1.0, 1.0)) * 180.0 / M_PI;
    fail_input(where, "slices are not parallel: its ImageOrientationPatient differs from " + other +
                          "'s (normals " + num(deg, 3) + " degrees apart)");
  }
}

//! Stored values of one decoded slice → float, BitsStored and sign honoured, rescaled.
template <class T>
void convert_slice(const char* buf, std::size_t n, float* dst, long rows, long cols, const Slice& s) {
  const bool is_signed = std::is_signed<T>::value;
  const int bits = int(sizeof(T) * 8);
  const int stored = s.bits_stored > 0 && s.bits_stored < bits ? int(s.bits_stored) : bits;
  for (long r = 0; r < rows; ++r) {
    float* out = dst + std::size_t(rows - 1 - r) * std::size_t(cols);  // rows bottom-up, as dcm2niix
    for (long c = 0; c < cols; ++c) {
      T t;
      std::memcpy(&t, buf + (std::size_t(r) * std::size_t(cols) + std::size_t(c)) * sizeof(T), sizeof(T));
      double v;
      if (stored < bits) {
        std::uint64_t u = std::uint64_t(std::make_unsigned_t<T>(t)) & ((std::uint64_t(1) << stored) - 1);
        if (is_signed && (u >> (stored - 1)) & 1u)
          v = double(std::int64_t(u) - (std::int64_t(1) << stored));
        else
          v = double(u);
      } else {
        v = double(t);
      }
      out[c] = float(v * s.slope + s.intercept);
    }
  }
  (void)n;
}

//! Decodes one slice into dst (rows × columns floats). \throw IoError naming the file.
void decode_slice(const Slice& s, float* dst, const fs::path& folder) {
  const std::string where = folder.string() + ": " + rel(s.file, folder);
  gdcm::ImageReader reader;
  reader.SetFileName(s.file.c_str());
  if (!reader.Read())
    fail_io(where, "GDCM cannot read the image (transfer syntax " + s.transfer_syntax + ")");
  const gdcm::Image& img = reader.GetImage();
  if (img.GetDimension(0) != unsigned(s.columns) || img.GetDimension(1) != unsigned(s.rows))
    fail_io(where, "the pixel data's size differs from Rows/Columns");
  const gdcm::PixelFormat& pf = img.GetPixelFormat();
  if (pf.GetSamplesPerPixel() != 1)
    fail_input(where, "colour pixels: a CT/MR series has one sample per pixel");
  std::vector<char> buf(img.GetBufferLength());
  if (!img.GetBuffer(buf.data()))
    fail_io(where, "GDCM cannot decode the pixel data (transfer syntax " + s.transfer_syntax + ")");
  const std::size_t n = std::size_t(s.rows) * std::size_t(s.columns);
  auto need = [&](std::size_t bytes) {
    if (buf.size() < n * bytes) fail_io(where, "pixel data shorter than Rows x Columns");
  };
  switch (pf.GetScalarType()) {
    case gdcm::PixelFormat::UINT8:
      need(1);
      convert_slice<std::uint8_t>(buf.data(), n, dst, s.rows, s.columns, s);
      break;
    case gdcm::PixelFormat::INT8:
      need(1);
      convert_slice<std::int8_t>(buf.data(), n, dst, s.rows, s.columns, s);
      break;
    case gdcm::PixelFormat::UINT16:
      need(2);
      convert_slice<std::uint16_t>(buf.data(), n, dst, s.rows, s.columns, s);
      break;
    case gdcm::PixelFormat::INT16:
      need(2);
      convert_slice<std::int16_t>(buf.data(), n, dst, s.rows, s.columns, s);
      break;
    case gdcm::PixelFormat::UINT32:
      need(4);
      convert_slice<std::uint32_t>(buf.data(), n, dst, s.rows, s.columns, s);
      break;
    case gdcm::PixelFormat::INT32:
      need(4);
      convert_slice<std::int32_t>(buf.data(), n, dst, s.rows, s.columns, s);
      break;
    default:
      fail_input(where, std::string("pixel format ") + pf.GetScalarTypeAsString() + " is not read");
  }
}

}  // namespace

bool is_dicom_input(const std::string& path) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) return true;
  if (!fs::is_regular_file(path, ec)) return false;
  std::string lower = fs::path(path).filename().string();
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return char(std::tolower(c)); });
  for (const char* ext : {".nii", ".nii.gz", ".hdr", ".hdr.gz", ".img", ".img.gz"}) {
    const std::string e = ext;
    if (lower.size() >= e.size() && lower.compare(lower.size() - e.size(), e.size(), e) == 0) return false;
  }
  std::ifstream f(path, std::ios::binary);
  char buf[132] = {};
  if (!f.read(buf, sizeof buf)) return false;
  return std::memcmp(buf + 128, "DICM", 4) == 0;
}

std::vector<DicomSeriesSummary> list_dicom_series(const std::string& folder) {
  std::size_t skipped = 0;
  const std::vector<Slice> slices = read_headers(folder, skipped);
  return summarise(slices, folder);
}

ImageVolume read_dicom_series(const std::string& path, const DicomReadOptions& options,
                              DicomSeriesInfo* info) {
  if (!(options.spacing_tolerance >= 0 && options.spacing_tolerance < 0.5))
    throw InvalidOption("spacing tolerance must be in [0, 0.5)", "spacing_tolerance");
  std::error_code ec;
  fs::path folder = path;
  std::string uid = options.series_uid;
  if (!fs::is_directory(path, ec)) {
    // One file: the series it belongs to, in its folder.
    Slice one;
    quiet_gdcm();
    if (!fs::is_regular_file(path, ec)) fail_io(path, "no such file or folder");
    if (!read_header(path, one)) fail_io(path, "not a DICOM image file");
    folder = fs::path(path).parent_path();
    if (folder.empty()) folder = ".";
    if (uid.empty()) uid = one.series_uid;
  }
  const std::string where = folder.string();
  std::size_t skipped = 0;
  std::vector<Slice> all = read_headers(folder, skipped);
  const std::vector<DicomSeriesSummary> series = summarise(all, folder);
  const DicomSeriesSummary* chosen = nullptr;
  if (!uid.empty() || series.size() == 1) {
    for (const auto& s : series)
      if (s.uid == (uid.empty() ? series.front().uid : uid)) chosen = &s;
    if (!chosen) fail_input(where, "no series with SeriesInstanceUID " + uid);
  } else {
    std::string list;
    for (const auto& s : series)
      list += (list.empty() ? "" : "; ") + (s.uid.empty() ? std::string("(no UID)") : s.uid) + " \"" +
              s.description + "\" " + s.modality + ", " + std::to_string(s.files) + " files, e.g. " +
              s.first_file;
    fail_input(where, "holds " + std::to_string(series.size()) + " series (" + list +
                          "): give one file of the series to read instead of the folder");
  }
  std::vector<Slice> slices;
  for (auto& s : all)
    if (s.series_uid == chosen->uid)
      slices.push_back(std::move(s));
    else
      ++skipped;

  // Geometry: every slice checked, then sorted along the normal.
  for (const auto& s : slices) check_slice(s, slices.front(), folder);
  const Slice& f0 = slices.front();
  const V3 row = v3(f0.orientation, 0), col = v3(f0.orientation, 3);
  const V3 normal = row.cross(col).normalized();
  for (auto& s : slices) s.s = v3(s.position, 0).dot(normal);
  std::stable_sort(slices.begin(), slices.end(), [](const Slice& a, const Slice& b) { return a.s < b.s; });
  const std::size_t n = slices.size();
  // A single slice: its SliceThickness along the normal (as dcm2niix), 1 mm when absent.
  V3 step = (f0.thickness > 0 ? f0.thickness : 1.0) * normal;
  if (n > 1) {
    std::vector<double> gaps(n - 1);
    for (std::size_t k = 0; k + 1 < n; ++k) gaps[k] = slices[k + 1].s - slices[k].s;
    const double median = osteomap::median(gaps);  // statistics.h
    for (std::size_t k = 0; k + 1 < n; ++k) {
      const std::string a = rel(slices[k].file, folder), b = rel(slices[k + 1].file, folder);
      if (gaps[k] <= kTiltTolMm)
        fail_input(where, a + " and " + b + " lie at the same position (" + num(slices[k].s) +
                              " mm along the normal): several echoes, phases or acquisitions in one series?");
    }
    for (std::size_t k = 0; k + 1 < n; ++k) {
      const std::string a = rel(slices[k].file, folder), b = rel(slices[k + 1].file, folder);
      if (gaps[k] > 1.5 * median)
        fail_input(where, "missing slice(s) between " + a + " and " + b + ": a gap of " + num(gaps[k]) +
                              " mm where the median spacing is " + num(median) + " mm");
    }
    for (std::size_t k = 0; k + 1 < n; ++k) {
      const std::string a = rel(slices[k].file, folder), b = rel(slices[k + 1].file, folder);
      if (std::abs(gaps[k] - median) > options.spacing_tolerance * median)
        fail_input(where, "uneven slice spacing: " + num(gaps[k]) + " mm between " + a + " and " + b +
                              ", the median is " + num(median) + " mm (tolerance " +
                              num(100 * options.spacing_tolerance) + "% of it)");
    }
    const V3 p0s = v3(slices.front().position, 0);
    for (std::size_t k = 1; k < n; ++k) {
      const V3 d = v3(slices[k].position, 0) - p0s;
      const V3 off = d - d.dot(normal) * normal;
      if (off.norm() > kTiltTolMm) {
        const double deg = std::atan2(off.norm(), std::abs(d.dot(normal))) * 180.0 / M_PI;
        fail_input(
            where,
            rel(slices[k].file, folder) + " lies " + num(off.norm(), 4) + " mm off the normal through " +
                rel(slices.front().file, folder) + ": gantry tilt of " + num(deg, 3) +
                " degrees (or sheared slices), not read; resample the series (dcm2niix corrects a tilt)");
      }
    }
    step = (v3(slices.back().position, 0) - p0s) / double(n - 1);
  }

  // Memory, then the pixels.
  const std::int64_t nx = f0.columns, ny = f0.rows, nz = std::int64_t(n);
  const std::uint64_t need = std::uint64_t(nx) * std::uint64_t(ny) * std::uint64_t(nz) * sizeof(float) +
                             std::uint64_t(2) * std::uint64_t(nx) * std::uint64_t(ny) * 8u;
  const std::uint64_t budget = internal::memory_budget_bytes();
  if (budget > 0 && need > budget)
    fail_input(where, "the series needs " + num(double(need) / 1073741824.0, 3) + " GiB in memory (" +
                          std::to_string(nx) + "x" + std::to_string(ny) + "x" + std::to_string(nz) +
                          " voxels of 4 bytes), more than the " + num(double(budget) / 1073741824.0, 3) +
                          " GiB available (free memory available, or $OSTEOMAP_MAX_MEMORY_MB)");

  // The affine, DICOM LPS → RAS+ (negate x and y).
  const double drow = f0.pixel_spacing[0], dcol = f0.pixel_spacing[1];
  Mat4 lps = Mat4::Identity();
  lps.block<3, 1>(0, 0) = dcol * row;
  lps.block<3, 1>(0, 1) = -drow * col;
  lps.block<3, 1>(0, 2) = step;
  lps.block<3, 1>(0, 3) = v3(slices.front().position, 0) + double(ny - 1) * drow * col;
  Mat4 lps_to_ras = Mat4::Identity();
  lps_to_ras(0, 0) = -1;
  lps_to_ras(1, 1) = -1;
  ImageVolume out;
  try {
    out.grid = Grid({nx, ny, nz}, lps_to_ras * lps);
  } catch (const InvalidInput& e) {
    e.reraise_within(where);
  }
  out.data.resize(std::size_t(out.grid.size()));
  const std::size_t per_slice = std::size_t(nx) * std::size_t(ny);
  // Slices decode independently into disjoint parts of the volume (deterministic for any thread count); the
  // first error by slice order is the one thrown.
  std::vector<std::exception_ptr> errors(n);
  std::atomic<std::size_t> first_failed{n};
  tbb::parallel_for(std::size_t(0), n, [&](std::size_t k) {
    if (k > first_failed.load()) return;  // slices before a failure are always decoded
    try {
      decode_slice(slices[k], out.data.data() + k * per_slice, folder);
    } catch (...) {
      errors[k] = std::current_exception();
      std::size_t cur = first_failed.load();
      while (k < cur && !first_failed.compare_exchange_weak(cur, k)) {
      }
    }
  });
  for (const auto& e : errors)
    if (e) std::rethrow_exception(e);

  if (info) {
    *info = DicomSeriesInfo{};
    info->folder = where;
    info->series = *chosen;
    info->transfer_syntax = f0.transfer_syntax;
    info->slices = n;
    info->skipped_files = skipped;
    info->slice_spacing_mm = step.norm();
    info->rescale_slope = slices.front().slope;
    info->rescale_intercept = slices.front().intercept;
    for (const auto& s : slices)
      if (s.slope != slices.front().slope || s.intercept != slices.front().intercept)
        info->rescale_varies = true;
  }
  return out;
}

}  // namespace osteomap::io
