// A TotalSegmentator folder of per-class masks → one label volume.
#include "osteomap/io/label_folder.h"

#include <algorithm>
#include <filesystem>
#include <set>

#include "osteomap/core/errors.h"
#include "osteomap/io/dicom.h"
#include "osteomap/io/nifti.h"

namespace osteomap::io {

namespace {

namespace fs = std::filesystem;

//! The class name of a NIfTI file name ("liver.nii.gz" → "liver"), or "" when it is not NIfTI.
std::string nifti_stem(const std::string& name) {
  for (const char* ext : {".nii.gz", ".nii"}) {
    const std::string e = ext;
    if (name.size() > e.size() && name.compare(name.size() - e.size(), e.size(), e) == 0)
      return name.substr(0, name.size() - e.size());
  }
  return {};
}

//! The folder that holds the masks: DIR/segmentations when it is a folder, else DIR.
fs::path mask_folder(const fs::path& dir) {
  std::error_code ec;
  const fs::path sub = dir / "segmentations";
  return fs::is_directory(sub, ec) ? sub : dir;
}

struct MaskFile {
  fs::path path;
  std::string name;
};

std::vector<MaskFile> mask_files(const fs::path& folder, std::size_t& ignored) {
  std::vector<MaskFile> out;
  std::error_code ec;
  ignored = 0;
  for (fs::directory_iterator it(folder, ec), end; !ec && it != end; it.increment(ec)) {
    if (!it->is_regular_file(ec)) continue;
    const std::string stem = nifti_stem(it->path().filename().string());
    if (stem.empty())
      ++ignored;
    else
      out.push_back({it->path(), stem});
  }
  if (ec) throw IoError(folder.string() + ": cannot list the folder: " + ec.message());
  std::sort(out.begin(), out.end(), [](const MaskFile& a, const MaskFile& b) { return a.path < b.path; });
  return out;
}

//! The task of a folder's class names: `total` unless a class exists only in `total_mr`.
LabelConvention folder_task(const std::vector<MaskFile>& files, const std::string& where) {
  std::vector<std::string> unknown, only_total, only_mr;
  for (const auto& f : files) {
    const bool t = totalseg_class_id(f.name, LabelConvention::TotalSeg).has_value();
    const bool m = totalseg_class_id(f.name, LabelConvention::TotalMr).has_value();
    if (!t && !m) unknown.push_back(f.path.filename().string());
    if (t && !m) only_total.push_back(f.name);
    if (m && !t) only_mr.push_back(f.name);
  }
  if (!unknown.empty()) {
    std::string list;
    for (std::size_t i = 0; i < unknown.size() && i < 5; ++i) list += (i ? ", " : "") + unknown[i];
    if (unknown.size() > 5) list += ", … (" + std::to_string(unknown.size()) + " files)";
    throw InvalidInput(where + ": " + list +
                       ": not named after a class of TotalSegmentator's total or total_mr "
                       "task (<class>.nii.gz, e.g. liver.nii.gz, vertebrae_L1.nii.gz)");
  }
  if (!only_total.empty() && !only_mr.empty())
    throw InvalidInput(where + ": mixes classes of the total task (" + only_total.front() +
                       ") and of total_mr (" + only_mr.front() + "): one folder holds the masks of one task");
  return only_mr.empty() ? LabelConvention::TotalSeg : LabelConvention::TotalMr;
}

}  // namespace

bool is_label_folder(const std::string& path) {
  std::error_code ec;
  if (!fs::is_directory(path, ec)) return false;
  std::size_t ignored = 0;
  return !mask_files(mask_folder(path), ignored).empty();
}

LabelConvention label_folder_task(const std::string& path) {
  std::error_code ec;
  if (!fs::is_directory(path, ec)) throw IoError(path + ": no such folder");
  const fs::path folder = mask_folder(path);
  std::size_t ignored = 0;
  const std::vector<MaskFile> files = mask_files(folder, ignored);
  if (files.empty()) throw IoError(folder.string() + ": no .nii/.nii.gz mask in the folder");
  return folder_task(files, folder.string());
}

LabelVolume read_label_folder(const std::string& path, LabelFolderInfo* info) {
  std::error_code ec;
  if (!fs::is_directory(path, ec)) throw IoError(path + ": no such folder");
  const fs::path folder = mask_folder(path);
  const std::string where = folder.string();
  std::size_t ignored = 0;
  const std::vector<MaskFile> files = mask_files(folder, ignored);
  if (files.empty()) {
    bool dicom = false;
    for (fs::directory_iterator it(folder, ec), end; !ec && it != end && !dicom; it.increment(ec))
      dicom = it->is_regular_file(ec) && is_dicom_input(it->path().string());
    if (dicom)
      throw InvalidInput(where +
                         ": DICOM files given as a label mask: DICOM-SEG is not read; convert the "
                         "segmentation to NIfTI (one multilabel file, or one mask per class)");
    throw IoError(where +
                  ": no .nii/.nii.gz mask in the folder (a TotalSegmentator output folder holds "
                  "<class>.nii.gz files)");
  }

  const LabelConvention task = folder_task(files, where);

  std::vector<std::pair<int, const MaskFile*>> by_id;
  for (const auto& f : files) by_id.emplace_back(*totalseg_class_id(f.name, task), &f);
  std::sort(by_id.begin(), by_id.end(), [](const auto& a, const auto& b) { return a.first < b.first; });

  LabelVolume out;
  std::map<std::pair<int, int>, std::int64_t> overlaps;
  std::string first_file;
  for (const auto& [id, f] : by_id) {
    const std::string file = f->path.string();
    const LabelVolume mask = read_labels(file);
    if (out.data.empty()) {
      out = LabelVolume(mask.grid, 0);
      first_file = file;
    } else if (!mask.grid.same_as(out.grid)) {
      throw InvalidInput(file + ": not on the grid of " + first_file + ": " +
                         mask.grid.describe_difference(out.grid) +
                         " (the masks of one folder share one grid)");
    }
    for (std::size_t v = 0; v < mask.data.size(); ++v) {
      const std::int32_t m = mask.data[v];
      if (m == 0) continue;
      if (m != 1) {
        const Index3 ijk = mask.grid.index3(std::int64_t(v));
        throw InvalidInput(file + ": not a binary mask: value " + std::to_string(m) + " at voxel (" +
                           std::to_string(ijk[0]) + ", " + std::to_string(ijk[1]) + ", " +
                           std::to_string(ijk[2]) + ") (a TotalSegmentator class mask holds 0 and 1)");
      }
      std::int32_t& o = out.data[v];
      if (o == 0)
        o = id;
      else
        ++overlaps[{o, id}];  // the lower id (set first) keeps the voxel
    }
  }
  if (info) {
    *info = LabelFolderInfo{};
    info->folder = where;
    info->task = task;
    for (const auto& [id, f] : by_id) info->files[id] = f->path.string();
    info->ignored_files = ignored;
    for (const auto& [pair, count] : overlaps) {
      info->overlapping_voxels += count;
      info->warnings.push_back(where + ": " + std::to_string(count) + " voxels are in both " +
                               *totalseg_class_name(pair.first, task) + " and " +
                               *totalseg_class_name(pair.second, task) + ": given to " +
                               *totalseg_class_name(pair.first, task) + " (label " +
                               std::to_string(pair.first) + ", the lower id)");
    }
  }
  return out;
}

}  // namespace osteomap::io
