#include "internal/gaussian_smoothing.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <type_traits>

namespace osteomap::internal {

std::vector<double> gaussian_kernel(double sigma) {
  if (!(sigma > 0)) return {1.0};
  const int r = int(std::ceil(3.0 * sigma));
  std::vector<double> w(std::size_t(2 * r + 1));
  double sum = 0;
  for (int t = -r; t <= r; ++t) sum += w[std::size_t(t + r)] = std::exp(-0.5 * t * t / (sigma * sigma));
  for (double& x : w) x /= sum;
  return w;
}

namespace {

// One axis. The array is seen as [outer][len][inner], inner = the axis' stride: output row (o, t) is the
// `inner` contiguous values at line position t, computed from the rows (o, t + u) (vectorised over q for
// the y and z axes, one value at a time for x). Rows are independent, so any split of them among threads
// gives the same bytes.
template <class Acc>
void smooth_axis(const std::vector<float>& in, std::vector<float>& out, const Index3& n, int axis,
                 const std::vector<double>& w, SmoothingBorder border, bool parallel) {
  const std::int64_t r = std::int64_t(w.size() / 2);
  const std::int64_t len = n[std::size_t(axis)];
  const std::int64_t inner = axis == 0 ? 1 : axis == 1 ? n[0] : n[0] * n[1];
  const std::int64_t rows = n[0] * n[1] * n[2] / inner;  // outer × len
  const std::vector<Acc> wa(w.begin(), w.end());
  // Rows r0…r1−1, (o, t) stepped along without divisions.
  auto run = [&](std::int64_t r0, std::int64_t r1) {
    std::int64_t o = r0 / len, t = r0 % len;
    if (inner == 1) {  // x: one value per row
      for (std::int64_t row = r0; row < r1; ++row) {
        const float* line = in.data() + o * len;
        Acc acc = 0;
        if (t >= r && t + r < len) {
          for (std::int64_t u = -r; u <= r; ++u) acc += wa[std::size_t(u + r)] * Acc(line[t + u]);
        } else {
          for (std::int64_t u = -r; u <= r; ++u) {
            std::int64_t s = t + u;
            if (s < 0 || s >= len) {
              if (border == SmoothingBorder::Zero) continue;
              s = std::clamp<std::int64_t>(s, 0, len - 1);
            }
            acc += wa[std::size_t(u + r)] * Acc(line[s]);
          }
        }
        out[std::size_t(row)] = float(acc);
        if (++t == len) t = 0, ++o;
      }
      return;
    }
    std::vector<Acc> scratch(std::is_same_v<Acc, float> ? 0 : std::size_t(inner));
    for (std::int64_t row = r0; row < r1; ++row) {
      const float* line = in.data() + o * len * inner;
      float* dst = out.data() + row * inner;
      Acc* acc;
      if constexpr (std::is_same_v<Acc, float>)
        acc = dst;
      else
        acc = scratch.data();
      std::fill(acc, acc + inner, Acc(0));
      for (std::int64_t u = -r; u <= r; ++u) {
        std::int64_t s = t + u;
        if (s < 0 || s >= len) {
          if (border == SmoothingBorder::Zero) continue;
          s = std::clamp<std::int64_t>(s, 0, len - 1);
        }
        const Acc wu = wa[std::size_t(u + r)];
        const float* src = line + s * inner;
        for (std::int64_t q = 0; q < inner; ++q) acc[q] += wu * Acc(src[q]);
      }
      if constexpr (!std::is_same_v<Acc, float>)
        for (std::int64_t q = 0; q < inner; ++q) dst[q] = float(acc[q]);
      if (++t == len) t = 0, ++o;
    }
  };
  const std::int64_t grain = std::max<std::int64_t>(1, 4096 / inner);  // ≥ 4096 outputs per task
  if (parallel && rows > grain)
    tbb::parallel_for(tbb::blocked_range<std::int64_t>(0, rows, std::size_t(grain)),
                      [&](const tbb::blocked_range<std::int64_t>& b) { run(b.begin(), b.end()); });
  else
    run(0, rows);
}

}  // namespace

void gaussian_smooth(std::vector<float>& data, const Index3& n, const Vec3& sigma_vox, SmoothingBorder border,
                     SmoothingSum sum, bool parallel) {
  if (data.empty()) return;
  std::vector<float> tmp;
  for (int axis = 0; axis < 3; ++axis) {
    const std::vector<double> w = gaussian_kernel(sigma_vox[axis]);
    if (w.size() == 1 || n[std::size_t(axis)] == 0) continue;
    tmp.resize(data.size());
    if (sum == SmoothingSum::Float)
      smooth_axis<float>(data, tmp, n, axis, w, border, parallel);
    else
      smooth_axis<double>(data, tmp, n, axis, w, border, parallel);
    data.swap(tmp);
  }
}

}  // namespace osteomap::internal
