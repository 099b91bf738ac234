#pragma once
//! \file orientation.h
//! \brief Axis codes of a grid (nibabel's aff2axcodes): which world direction (RAS+ scanner frame) each array
//! axis runs along.
#include <array>
#include <string>

#include "osteomap/core/volume.h"

namespace osteomap {

//! nibabel's `aff2axcodes` of the grid's affine: for each array axis, the world axis it mostly runs along
//! and its sign, 'R'/'L' (world x), 'A'/'P' (world y), 'S'/'I' (world z). As nibabel's io_orientation, the
//! linear part is first normalised by the voxel sizes and replaced by its nearest orthogonal matrix (polar
//! decomposition), then array axes 0, 1, 2 in turn take the world axis of their largest entry, which is
//! removed from further choice — so oblique and permuted affines get three distinct codes.
std::array<char, 3> axis_codes(const Grid& grid);

//! "PIR" for {'P','I','R'}.
std::string axis_codes_string(const std::array<char, 3>& codes);

//! Parses three axis codes, "PIR", "P,I,R" or "p i r" (case-insensitive): one of R/L, one of A/P, one of S/I.
//! \throw InvalidInput naming the text otherwise.
std::array<char, 3> parse_axis_codes(const std::string& text);

}  // namespace osteomap
