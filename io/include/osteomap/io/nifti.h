#pragma once
//! \file nifti.h
//! \brief NIfTI-1 and NIfTI-2 volumes (.nii, .nii.gz) through niftilib.
//!
//! Affine rule (index→world, mm, RAS+): the sform when sform_code > 0; else the qform when qform_code > 0;
//! else (ANALYZE-style "method 1") diag(pixdim[1..3]) with zero origin, reported as "pixdim". Images get
//! scl_slope/scl_inter applied when scl_slope is finite and non-zero. Every integer and float datatype of
//! the standard is read (binary, complex, RGB(A) and FLOAT128 are rejected).
//!
//! Reading accepts .nii, .nii.gz and .hdr(.gz)/.img(.gz) pairs, little- or big-endian. The header is checked
//! before anything is allocated (magic — a single .nii file with the pair magic "ni1"/"ni2" is refused —,
//! dim[0] in 1..7, dims ≥ 1, one 3D volume — a 4th axis longer than 1 is rejected —, at most 2^34 voxels,
//! pixdim[1..3] finite and > 0); the voxel data must be complete (and, for .gz, pass zlib's CRC check);
//! the values must fit the memory budget (4 bytes per voxel plus 8 MiB of buffers, at most MemAvailable of
//! /proc/meminfo, or $OSTEOMAP_MAX_MEMORY_MB when set lower), checked before allocating, so a small .nii.gz
//! declaring a huge grid is refused. The affine used must be valid: a qform with a NaN/infinite quaternion
//! or offset (niftilib would read them as 0) or a non-unit quaternion, an sform with a non-finite entry, a
//! voxel spacing outside [1e-6, 1e6] mm, (nearly) linearly dependent axes or an origin beyond 1e9 mm are
//! InvalidInput saying which. NaN and infinite float voxels are kept as they are (niftilib's own loader
//! would silently turn them into 0, so osteomap reads the voxel bytes itself). A .nii.gz of 1- or 2-byte
//! values is inflated by libdeflate in one call into the end of the voxel buffer (no buffer beside it; when
//! osteomap is built with libdeflate-dev), everything else, and every damaged file, by zlib's streaming
//! inflate, whose messages are the ones reported; the voxels are the same either way.
//!
//! Writing produces NIfTI-1 (NIfTI-2 when a dimension exceeds 32767). NIfTI-1 stores the affine in float32,
//! so an affine survives a round trip exactly when its entries are float32 numbers, else to ~1e-7 relative.
#include <string>

#include "osteomap/core/volume.h"

namespace osteomap::io {

//! What the header said, for reports.
struct NiftiInfo {
  int version = 0;            //!< 1 or 2
  int datatype = 0;           //!< NIfTI datatype code (DT_INT16 = 4, ...)
  std::string datatype_name;  //!< "INT16", "FLOAT64", ...
  std::string affine_source;  //!< "sform", "qform" or "pixdim"
  //! The header's spatial units: "mm"; "m" or "um", whose affine was converted to mm (×1000, ×0.001); or
  //! "unknown" (code 0 or undefined), read as mm.
  std::string spatial_units;
  double scl_slope = 1.0;  //!< as applied (1 when the header had 0 or NaN, and for labels)
  double scl_inter = 0.0;
};

//! NIfTI datatype codes osteomap writes.
enum class NiftiDatatype : int {
  UInt8 = 2,
  Int16 = 4,
  Int32 = 8,
  Float32 = 16,
  Float64 = 64,
  Int8 = 256,
  UInt16 = 512,
  UInt32 = 768,
  Int64 = 1024,
  UInt64 = 1280
};

//! Reads a grey-level volume (CT HU or MRI), scaled by scl_slope/scl_inter, as float32.
//! \param info  if not null, receives what the header said
//! \throw IoError (missing, truncated, corrupt, wrong magic) or InvalidInput (absurd dimensions, a 4D series,
//!        zero/NaN spacing, unsupported datatype, singular or non-finite affine, a value beyond float32),
//!        one-line messages starting with the file path.
ImageVolume read_image(const std::string& path, NiftiInfo* info = nullptr);

//! Reads a label mask. Integer datatypes as stored (scl_slope ignored, as for masks it is meaningless);
//! float datatypes are accepted only when every value is an integer (the VerSe masks are float64).
//! \throw as read_image, and InvalidInput for a fractional or out-of-int32-range label value.
LabelVolume read_labels(const std::string& path, NiftiInfo* info = nullptr);

//! Writes a grey-level volume atomically (a temporary file beside `path`, renamed when complete), as .nii or
//! .nii.gz by the name. Integer datatypes round to nearest (halves away from zero) and are range-checked.
//! The affine is stored as the sform (code 1, scanner) and as the qform (code 1; exact when the affine is a
//! rotation × spacing, the nearest such otherwise); pixdim = spacing, units mm, scl_slope 1. A .nii.gz is one
//! ordinary gzip member at compression level 2, deflated in parallel 1 MiB blocks (each primed with the
//! previous 32 KiB), so the bytes do not depend on the thread count.
//! \throw IoError when the file cannot be created or written; InvalidInput for an empty volume, a name not
//!        ending in .nii/.nii.gz, or a value that does not fit the datatype (NaN into an integer type).
//!        Nothing is left at `path` (nor beside it) after a failure, and an existing file there is kept.
void write_image(const std::string& path, const ImageVolume& image,
                 NiftiDatatype type = NiftiDatatype::Float32);

//! Writes a label mask, atomically. A float datatype must hold every label exactly (|label| ≤ 2^24 for
//! FLOAT32). \throw as write_image.
void write_labels(const std::string& path, const LabelVolume& labels,
                  NiftiDatatype type = NiftiDatatype::Int16);

//! Checks that an image and its mask share one grid: same dimensions, affines equal within tol_mm at every
//! corner voxel. \throw InvalidInput "IMG and MASK are on different grids: <how they differ>".
void require_same_grid(const Grid& image, const std::string& image_path, const Grid& labels,
                       const std::string& labels_path, double tol_mm = 1e-3);

}  // namespace osteomap::io
