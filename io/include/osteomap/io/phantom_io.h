#pragma once
//! \file phantom_io.h
//! \brief Writing the built-in phantoms (algorithms/phantom.h, algorithms/wrist_phantom.h) as NIfTI volumes
//! with their ground truth. World millimetres, NIfTI RAS+ affines.
#include <string>

#include "osteomap/algorithms/phantom.h"
#include "osteomap/algorithms/wrist_phantom.h"
#include "osteomap/io/provenance.h"

namespace osteomap::io {

//! Writes into dir (created if needed) as a whole (output_folder.h: all files or none):
//! - `phantom_ct.nii.gz`: CT in HU, INT16;
//! - `phantom_seg-vert_msk.nii.gz`: vertebra labels, INT16;
//! - `phantom_seg-regions_msk.nii.gz`: functional regions (1 body, 2 arch, 3 processes), UINT8;
//! - `phantom_seg-subreg_ctd.json`: body centroids in the VerSe centroid format (0-based voxel indices);
//! - `phantom.json`: every parameter, the seed, the grid, and per vertebra its label, name, state, body
//!   centroid (mm and voxel), T1/T2 thresholds (mm), band agreement and part dimensions.
//! - with a `record` (the command line's run): `summary.json` = {"command", "files", "provenance"}, the
//!   provenance block of every command (provenance.h), its snapshot taken when the other files are written.
//! \throw IoError when a file cannot be written.
void write_spine_phantom(const SpinePhantom& phantom, const std::string& dir, RunRecorder* record = nullptr);

//! Writes into dir (created if needed) as a whole (output_folder.h: all files or none):
//! - `baseline_image.nii.gz`, `followup_image.nii.gz`: intensities, FLOAT32;
//! - `baseline_labels.nii.gz`, `followup_labels.nii.gz`: bone labels 1–15, UINT8;
//! - `followup_eroded_truth.nii.gz`: 1 = eroded voxel, UINT8, follow-up grid;
//! - `followup_healed_truth.nii.gz`: 1 = regrown voxel (the healing site), UINT8, follow-up grid;
//! - `wrist_phantom.json`: options, seed, grid, intensities, per bone its label, name, centroids, shape,
//!   volumes and transform (4×4 row-major, baseline world mm → follow-up world mm), the sites, a units note.
//! - with a `record`: `summary.json` as for write_spine_phantom.
//! \throw IoError when a file cannot be written.
void write_wrist_phantom(const WristPhantom& phantom, const std::string& dir, RunRecorder* record = nullptr);

}  // namespace osteomap::io
