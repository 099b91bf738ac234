#pragma once
//! \file label_folder.h
//! \brief A TotalSegmentator output folder of per-class masks read as one label volume.
//!
//! TotalSegmentator's default output is one binary mask per class, `<class>.nii.gz` (`liver.nii.gz`,
//! `vertebrae_L1.nii.gz`), in the folder it was given (`-o segmentations`). read_label_folder takes that
//! folder, or a folder holding it as `segmentations/`, and combines the masks into the label volume
//! TotalSegmentator's
//! `--ml` option would have written: each class gets its id in the `total` task (LabelConvention::TotalSeg),
//! or in `total_mr` (TotalMr) when a class name exists only there (`vertebrae`, `lung_left`, …), so the names
//! and the convention checks work as on the multilabel file.
//!
//! read_labels (nifti.h) hands a folder to read_label_folder, so every command that reads a mask takes one.
//!
//! Rules: every .nii/.nii.gz file of the folder must be named after a class of that one task and hold a
//! binary mask (values 0 and 1); other files (statistics.json, preview.png) are ignored. All masks must share
//! one grid (dimensions, and affines within 0.001 mm at every corner voxel). A voxel set in several masks
//! goes to the class of the **lowest id** among them; every overlapping pair is reported
//! (LabelFolderInfo::warnings). World millimetres, RAS+, as nifti.h.
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "osteomap/core/labels.h"
#include "osteomap/core/volume.h"

namespace osteomap::io {

struct LabelFolderInfo {
  std::string folder;                                //!< where the masks were read (DIR or DIR/segmentations)
  LabelConvention task = LabelConvention::TotalSeg;  //!< TotalSeg (`total`) or TotalMr (`total_mr`)
  std::map<int, std::string> files;                  //!< label → its mask file
  std::int64_t overlapping_voxels = 0;  //!< voxels set in several masks (k masks: counted k − 1 times)
  std::vector<std::string> warnings;    //!< one line per overlapping pair of classes
  std::size_t ignored_files = 0;        //!< files that are not NIfTI
};

//! True when `path` is a folder holding .nii/.nii.gz masks (directly or in `segmentations/`).
bool is_label_folder(const std::string& path);

//! The task of a folder's masks from their file names alone (nothing is read): TotalSeg or TotalMr.
//! \throw as read_label_folder for the names.
LabelConvention label_folder_task(const std::string& path);

//! Reads the per-class masks of a folder into one label volume (see the file comment).
//! \throw IoError (no such folder, no mask in it, an unreadable mask) or InvalidInput naming the file: a name
//!        that is no class of `total` nor `total_mr` (or classes of both tasks mixed), a mask that is not
//!        binary, masks on differing grids, a folder of DICOM files (DICOM-SEG is not read).
LabelVolume read_label_folder(const std::string& path, LabelFolderInfo* info = nullptr);

}  // namespace osteomap::io
