#pragma once
// Separable Gaussian smoothing of a float voxel array: the one implementation of the algorithm sources
// (extract_surfaces' label indicator, register_intensity's image crops).
#include <cstdint>
#include <vector>

#include "osteomap/core/volume.h"

namespace osteomap::internal {

//! Normalised Gaussian weights w_t = exp(−t²/2σ²) / Σ_s exp(−s²/2σ²) for t = −r…r, r = ⌈3σ⌉ (σ in voxels);
//! {1} when σ ≤ 0 (no smoothing).
std::vector<double> gaussian_kernel(double sigma_vox);

//! Values beyond the ends of a line of the array: zero, or the nearest end's value (replicated border).
enum class SmoothingBorder { Zero, Replicate };
//! Precision of each output's weighted sum (the weights rounded to it too): float (vectorises over rows;
//! enough for a [0, 1] indicator) or double (then rounded once to float).
enum class SmoothingSum { Float, Double };

//! Smooths `data`, an n[0] × n[1] × n[2] array (element i + n[0]·(j + n[1]·k)), in place with the kernel
//! gaussian_kernel(σ_d) along axis d = 0, 1, 2 in turn (σ per axis, voxels; an axis with σ ≤ 0 is left as
//! it is). Each output is Σ_{u=−r…r} w_u · x_{t+u} accumulated in this order, out-of-line terms taken as
//! `border` says (skipped when zero). Parallel (TBB) over rows when asked: the same bytes either way.
void gaussian_smooth(std::vector<float>& data, const Index3& n, const Vec3& sigma_vox, SmoothingBorder border,
                     SmoothingSum sum, bool parallel);

}  // namespace osteomap::internal
