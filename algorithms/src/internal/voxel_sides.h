#pragma once
// Voxel-side look-ups of the texture mapper over an index box of the image (the vertices' box, padded):
// SideCache computes the winding-number side of a voxel on first use; SideBits holds the exact side of every
// voxel of the box, two bits each. Outside the box both ask the classifier. Const queries are thread-safe.
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <atomic>
#include <cstdint>
#include <cstring>
#include <memory>
#include <vector>

#include "osteomap/algorithms/inside.h"

namespace osteomap::internal {

//! Per-voxel side of the box for the winding number, computed on first use.
class SideCache {
 public:
  SideCache(const VoxelClassifier& cls, const Index3& lo, const Index3& hi) : cls_(cls), lo_(lo) {
    for (int d = 0; d < 3; ++d) n_[d] = hi[std::size_t(d)] - lo[std::size_t(d)];
    lazy_ = std::make_unique<std::atomic<std::uint8_t>[]>(std::size_t(n_[0] * n_[1] * n_[2]));
    for (std::int64_t t = 0; t < n_[0] * n_[1] * n_[2]; ++t)
      lazy_[std::size_t(t)].store(255, std::memory_order_relaxed);
  }
  VoxelSide operator()(std::int64_t i, std::int64_t j, std::int64_t k) const {
    const std::int64_t a = i - lo_[0], b = j - lo_[1], c = k - lo_[2];
    if (a < 0 || b < 0 || c < 0 || a >= n_[0] || b >= n_[1] || c >= n_[2]) return cls_.side(i, j, k);
    const std::size_t t = std::size_t(c + n_[2] * (a + n_[0] * b));
    std::uint8_t s = lazy_[t].load(std::memory_order_relaxed);
    if (s == 255) {
      s = std::uint8_t(cls_.side(i, j, k));  // deterministic: every thread computes the same value
      lazy_[t].store(s, std::memory_order_relaxed);
    }
    return VoxelSide(s);
  }

 private:
  const VoxelClassifier& cls_;
  Index3 lo_;
  std::int64_t n_[3];
  std::unique_ptr<std::atomic<std::uint8_t>[]> lazy_;
};

//! Sides of the voxels of the box for the exact classifier, two bits per voxel (bit 0 inside, bit 1 outside,
//! neither for a voxel centre on the surface), in rows along k as classify_rows makes them. Every row starts
//! with a margin byte (four voxels of "neither") and ends with one, and the box has a margin row on every
//! side, so that the 3×3×3 cube around any voxel of the box is read without bounds checks. A byte holds four
//! voxels, so the band the search walks stays in cache.
class SideBits {
 public:
  //! Classifies the box [lo, hi), rows in parallel when asked.
  SideBits(const VoxelClassifier& cls, const Index3& lo, const Index3& hi, bool parallel)
      : cls_(cls), lo_(lo) {
    for (int d = 0; d < 3; ++d) n_[d] = hi[std::size_t(d)] - lo[std::size_t(d)];
    row_bytes_ = 2 + (n_[2] + 3) / 4;
    bytes_.assign(std::size_t(row_bytes_ * (n_[0] + 2) * (n_[1] + 2) + 8), 0);  // +8: 64-bit reads at the end
    // Slices j0 ≤ jj < j1 of the box, through one row buffer.
    auto classify_slices = [&](std::int64_t j0, std::int64_t j1) {
      std::vector<std::uint8_t> rows(std::size_t(n_[0] * n_[2]));
      for (std::int64_t jj = j0; jj < j1; ++jj) {
        cls.classify_rows({lo[0], lo[1] + jj, lo[2]}, {hi[0], lo[1] + jj + 1, hi[2]}, rows.data());
        for (std::int64_t ii = 0; ii < n_[0]; ++ii) pack(rows.data() + ii * n_[2], row(ii + 1, jj + 1) + 1);
      }
    };
    if (parallel)
      tbb::parallel_for(
          tbb::blocked_range<std::int64_t>(0, n_[1], 4),
          [&](const tbb::blocked_range<std::int64_t>& r) { classify_slices(r.begin(), r.end()); });
    else
      classify_slices(0, n_[1]);
  }
  //! The bits of voxels (i, j, k − 1), (i, j, k), (i, j, k + 1), two each (lowest first); (i, j, k) in the
  //! box or one voxel beyond it in i or j.
  unsigned triple(std::int64_t i, std::int64_t j, std::int64_t k) const {
    const std::int64_t bit = 2 * (k - lo_[2] + 3);  // voxel k − 1 sits at position k − lo_k + 3 in its row
    std::uint64_t w;
    std::memcpy(&w, row(i - lo_[0] + 1, j - lo_[1] + 1) + (bit >> 3), 8);
    return unsigned(w >> (bit & 7)) & 63u;
  }
  //! Side of any voxel (i, j, k): from the bits inside the box, from the classifier beyond it.
  VoxelSide side(std::int64_t i, std::int64_t j, std::int64_t k) const {
    const std::int64_t a = i - lo_[0], b = j - lo_[1], c = k - lo_[2];
    if (a < 0 || b < 0 || c < 0 || a >= n_[0] || b >= n_[1] || c >= n_[2]) return cls_.side(i, j, k);
    const unsigned s = unsigned(row(a + 1, b + 1)[1 + (c >> 2)] >> (2 * (c & 3))) & 3u;
    return s == 1 ? VoxelSide::Inside : s == 2 ? VoxelSide::Outside : VoxelSide::Boundary;
  }

 private:
  // One row of VoxelSide bytes (Outside 0, Inside 1, Boundary 2) to codes 2 − side, four per byte.
  void pack(const std::uint8_t* in, std::uint8_t* out) const {
    std::int64_t k = 0;
    for (; k + 8 <= n_[2]; k += 8) {
      std::uint64_t x;
      std::memcpy(&x, in + k, 8);
      x = 0x0202020202020202ull - x;                // per byte: the code, 0..2 (no borrows)
      x = (x | (x >> 6)) & 0x000F000F000F000Full;   // two codes per 16 bits
      x = (x | (x >> 12)) & 0x000000FF000000FFull;  // four per 32
      x = (x | (x >> 24)) & 0xFFFFull;              // eight
      out[k / 4] = std::uint8_t(x);
      out[k / 4 + 1] = std::uint8_t(x >> 8);
    }
    for (; k < n_[2]; ++k) out[k / 4] = std::uint8_t(out[k / 4] | ((2u - in[k]) << (2 * (k & 3))));
  }
  std::uint8_t* row(std::int64_t a, std::int64_t b) {
    return bytes_.data() + (a + (n_[0] + 2) * b) * row_bytes_;
  }
  const std::uint8_t* row(std::int64_t a, std::int64_t b) const {
    return bytes_.data() + (a + (n_[0] + 2) * b) * row_bytes_;
  }
  const VoxelClassifier& cls_;
  Index3 lo_;
  std::int64_t n_[3];
  std::int64_t row_bytes_ = 0;
  std::vector<std::uint8_t> bytes_;
};

}  // namespace osteomap::internal
