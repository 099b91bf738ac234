#pragma once
//! \file verse.h
//! \brief VerSe vertebra centroid files (`*_seg-subreg_ctd.json`) and nibabel axis codes.
//!
//! Format (VerSe 2020, anjany/verse): a JSON array; element 0 is `{"direction": ["P", "I", "R"]}`, the
//! nibabel axis codes of the image (the world direction in which voxel index i, j, k increases); every later
//! element is `{"label": L, "X": x, "Y": y, "Z": z}` in **0-based voxel indices** along array axes 0, 1, 2
//! (not millimetres): world mm = affine · (X, Y, Z, 1)ᵀ. Entries whose coordinates are NaN (a bare `NaN`
//! token as Python writes it, JSON `null`, or the string "NaN") are skipped. Older challenge files
//! (`verse004_ctd.json`, `*_iso-ctd.json`) have no direction element and a reoriented frame whose convention
//! the VerSe documentation contradicts: they are rejected unless the caller states the direction.
#include <array>
#include <string>
#include <vector>

#include "osteomap/core/orientation.h"
#include "osteomap/core/volume.h"

namespace osteomap::io {

//! One vertebra centroid.
struct VertebraCentroid {
  int label = 0;  //!< VerSe label (1–7 C1–C7, 8–19 T1–T12, 20–25 L1–L6, 28 T13)
  Vec3 voxel;     //!< continuous 0-based voxel indices along array axes 0, 1, 2
  Vec3 world_mm;  //!< = grid.to_world(voxel)
};

// axis_codes, axis_codes_string and parse_axis_codes live in core/orientation.h (osteomap namespace) and
// are visible here as io::axis_codes etc. for existing callers.
using osteomap::axis_codes;
using osteomap::axis_codes_string;
using osteomap::parse_axis_codes;

//! Reads a VerSe centroid file for an image on `grid`.
//! \param assume_direction axis codes to assume when the file has no direction element (old challenge
//!        files), e.g. "PIR"; ignored when the file states its direction. Either way the direction must equal
//!        axis_codes(grid), or the voxel indices would be read in another frame.
//! \return the centroids in file order, NaN entries left out.
//! \throw IoError (missing or unreadable file, not JSON), InvalidInput (no direction and none assumed, a
//!        direction that disagrees with the grid's axis codes, a malformed or duplicate entry), messages
//!        naming the file.
std::vector<VertebraCentroid> read_verse_centroids(const std::string& path, const Grid& grid,
                                                   const std::string& assume_direction = "");

//! Writes centroids in the VerSe format, atomically: element 0 the grid's axis codes, then one entry per
//! centroid, with X, Y, Z = grid.to_index(world_mm) (the `voxel` field is not used).
//! \throw InvalidInput on a non-finite position or a duplicate label, IoError when the file cannot be
//! written.
void write_verse_centroids(const std::string& path, const Grid& grid,
                           const std::vector<VertebraCentroid>& centroids);

}  // namespace osteomap::io
