#pragma once
// Two input reads at once: a volume's reading is one inflate stream, which one core runs, so reading the
// image and its mask side by side takes about the time of the larger one on two cores.
#include <tbb/task_group.h>

#include <exception>

namespace osteomap::io::internal {

//! Runs first() and second() at the same time (second() as a TBB task; with one worker thread, one after the
//! other) and returns when both have ended. Then rethrows first()'s exception if it threw, else second()'s:
//! the error reported is the one that reading them in this order would report.
template <class First, class Second>
void run_both(First&& first, Second&& second) {
  std::exception_ptr e1, e2;
  tbb::task_group tg;
  tg.run([&] {
    try {
      second();
    } catch (...) {
      e2 = std::current_exception();
    }
  });
  try {
    first();
  } catch (...) {
    e1 = std::current_exception();
  }
  tg.wait();
  if (e1) std::rethrow_exception(e1);
  if (e2) std::rethrow_exception(e2);
}

}  // namespace osteomap::io::internal
