#pragma once
// Small shared helpers of the algorithm sources: a per-index loop that runs in parallel (TBB) or serially,
// and printf-style number formatting for messages.
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cstddef>
#include <cstdio>
#include <string>

namespace osteomap::internal {

//! f(i) for i in [0, n), in parallel when asked (chunks of at least `grain` indices). f must write only
//! slot i of its outputs: the results are then the same for any thread count.
template <class F>
void for_each_index(std::size_t n, bool parallel, F&& f, std::size_t grain = 256) {
  if (parallel && n > 1) {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, grain),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                        for (std::size_t i = r.begin(); i < r.end(); ++i) f(i);
                      });
  } else {
    for (std::size_t i = 0; i < n; ++i) f(i);
  }
}

//! v printed with a printf format for one double (default "%.3g").
inline std::string format_number(double v, const char* format = "%.3g") {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

}  // namespace osteomap::internal
