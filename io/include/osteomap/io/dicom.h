#pragma once
//! \file dicom.h
//! \brief DICOM series (a folder of single-frame CT/MR slices) read into a volume, through GDCM.
//!
//! The volume is the one dcm2niix writes for the series, voxel for voxel and affine for affine:
//! - slices are sorted by their position along the slice normal n = row direction × column direction
//!   (ImagePositionPatient · n, ascending), never by file name or InstanceNumber;
//! - voxel (i, j, k) is column i of row (Rows − 1 − j) of slice k: dcm2niix stores the rows bottom-up, so the
//!   row axis is flipped;
//! - the affine is the DICOM one (LPS, mm) with the first two world axes negated (RAS+, as volume.h states):
//!   axis i = PixelSpacing[1] × row direction, axis j = −PixelSpacing[0] × column direction, axis k = the
//!   mean step between the first and last slice positions (a single slice: SliceThickness, else 1 mm, along
//!   the normal), origin = the position of voxel (0, 0, 0);
//! - values are the stored pixel values (BitsStored, PixelRepresentation honoured) × RescaleSlope +
//!   RescaleIntercept of each slice (CT: HU), as float32.
//!
//! read_image (nifti.h) hands a folder, or a DICOM file (is_dicom_input), to read_dicom_series, so every
//! command that reads an image takes a series; read_labels refuses a DICOM file (DICOM-SEG is not read).
//!
//! The folder is searched recursively; files that are not DICOM, and DICOM files without image pixels
//! (DICOMDIR, reports), are skipped. What is refused, each with one line naming the folder (and the file at
//! fault): an empty folder or one without DICOM images (IoError); several series (InvalidInput listing each
//! SeriesInstanceUID with its description and file count: pass one file of the series instead of the folder,
//! or DicomReadOptions::series_uid); slices with differing Rows/Columns/PixelSpacing/BitsAllocated, several
//! frames per file, colour pixels; slices that are not parallel (orientation differing by more than 1e-4) or
//! a gantry tilt (slice positions off the normal by more than 0.01 mm); two slices at one position; missing
//! slices (a gap above 1.5 × the median spacing); uneven spacing (a step off the median by more than
//! DicomReadOptions::spacing_tolerance of it); pixel data GDCM cannot decode (IoError naming the transfer
//! syntax). The memory the volume needs (4 bytes a voxel) is checked against the budget of nifti.h before it
//! is allocated.
#include <cstddef>
#include <string>
#include <vector>

#include "osteomap/core/volume.h"

namespace osteomap::io {

struct DicomReadOptions {
  //! SeriesInstanceUID of the series to read when the folder holds several ("" = the folder must hold one).
  std::string series_uid;
  //! Largest deviation of a slice step from the median step, as a fraction of the median (1% by default).
  double spacing_tolerance = 0.01;
};

//! One series of a folder.
struct DicomSeriesSummary {
  std::string uid;          //!< SeriesInstanceUID (may be empty in anonymised data)
  std::string description;  //!< SeriesDescription
  std::string modality;     //!< "CT", "MR", ...
  std::size_t files = 0;    //!< image files of the series
  std::string first_file;   //!< one of its files (the first by name)
};

//! What was read.
struct DicomSeriesInfo {
  std::string folder;
  DicomSeriesSummary series;
  std::string transfer_syntax;  //!< UID and name of the first slice's transfer syntax
  std::size_t slices = 0;
  std::size_t skipped_files = 0;   //!< files that are not DICOM images (or of other series)
  double slice_spacing_mm = 0;     //!< mean step along the normal
  double rescale_slope = 1.0;      //!< of the first slice
  double rescale_intercept = 0.0;  //!< of the first slice
  bool rescale_varies = false;     //!< slope or intercept differ between slices (each slice's are applied)
};

//! True when `path` is a folder, or a file not named like NIfTI (.nii, .nii.gz, .hdr, .img) with the DICOM
//! preamble ("DICM" at byte 128): what read_image hands to read_dicom_series.
bool is_dicom_input(const std::string& path);

//! The image series of a folder (grouped by SeriesInstanceUID), sorted by UID. \throw IoError for a missing
//! or empty folder, or one without DICOM images.
std::vector<DicomSeriesSummary> list_dicom_series(const std::string& folder);

//! Reads one series into a volume on dcm2niix's grid (see the file comment).
//! \param path  a folder holding one series, or one DICOM file: then the series of that file in its folder
//! \throw IoError (unreadable, not DICOM, undecodable pixels) or InvalidInput (the cases of the file comment)
ImageVolume read_dicom_series(const std::string& path, const DicomReadOptions& options = {},
                              DicomSeriesInfo* info = nullptr);

}  // namespace osteomap::io
