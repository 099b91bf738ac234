#pragma once
//! \file nifti.h
//! \brief NIfTI-1 and NIfTI-2 volumes (.nii, .nii.gz) through niftilib.
//!
//! Affine rule (index→world, mm, RAS+): the sform when sform_code > 0; else the qform when qform_code > 0;
//! else (ANALYZE-style "method 1") diag(pixdim[1..3]) with zero origin, reported as "pixdim". Images get
//! scl_slope/scl_inter applied when scl_slope is finite and non-zero. Every integer and float datatype of
//! the standard is read (complex and RGB are rejected).
#include <string>

#include "osteomap/core/volume.h"

namespace osteomap::io {

//! What the header said, for reports.
struct NiftiInfo {
  int version = 0;             //!< 1 or 2
  int datatype = 0;            //!< NIfTI datatype code (DT_INT16 = 4, ...)
  std::string datatype_name;   //!< "INT16", "FLOAT64", ...
  std::string affine_source;   //!< "sform", "qform" or "pixdim"
  double scl_slope = 1.0;      //!< as applied (1 when the header had 0 or NaN)
  double scl_inter = 0.0;
};

//! NIfTI datatype codes osteomap writes.
enum class NiftiDatatype : int {
  UInt8 = 2, Int16 = 4, Int32 = 8, Float32 = 16, Float64 = 64, Int8 = 256, UInt16 = 512, UInt32 = 768,
  Int64 = 1024, UInt64 = 1280
};

//! Reads a grey-level volume (CT HU or MRI), scaled by scl_slope/scl_inter.
//! \throw IoError (missing, truncated, corrupt, wrong magic) or InvalidInput (absurd dimensions, zero/NaN
//!        spacing, unsupported datatype, non-finite affine), messages naming the file.
ImageVolume read_image(const std::string& path, NiftiInfo* info = nullptr);

//! Reads a label mask. Integer datatypes as stored (scl_slope ignored, as for masks it is meaningless);
//! float datatypes are accepted only when every value is an integer (the VerSe masks are float64).
//! \throw as read_image, and InvalidInput for a fractional or out-of-int32-range label value.
LabelVolume read_labels(const std::string& path, NiftiInfo* info = nullptr);

//! Writes a grey-level volume (values rounded and range-checked for integer datatypes), atomically.
//! The affine is stored as both sform and qform (qform exactly when the affine is a rotation × spacing).
//! \throw IoError on failure, InvalidInput when a value does not fit the datatype.
void write_image(const std::string& path, const ImageVolume& image, NiftiDatatype type = NiftiDatatype::Float32);

//! Writes a label mask, atomically. \throw as write_image.
void write_labels(const std::string& path, const LabelVolume& labels, NiftiDatatype type = NiftiDatatype::Int16);

//! Checks that an image and its mask share one grid: same dimensions, affines equal within tol_mm at every
//! corner voxel. \throw InvalidInput "IMG and MASK are on different grids: <how they differ>".
void require_same_grid(const Grid& image, const std::string& image_path, const Grid& labels,
                       const std::string& labels_path, double tol_mm = 1e-3);

}  // namespace osteomap::io
