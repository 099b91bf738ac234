#pragma once
//! \file parallel.h
//! \brief Thread-count control. Every parallel loop in osteomap writes disjoint slots or uses deterministic
//! reductions, so results are bit-identical for any thread count.
#include <memory>

namespace osteomap {

//! Limits the number of worker threads for as long as the object lives (0 = all hardware threads).
class ThreadLimit {
 public:
  explicit ThreadLimit(int max_threads);
  ~ThreadLimit();
  ThreadLimit(const ThreadLimit&) = delete;
  ThreadLimit& operator=(const ThreadLimit&) = delete;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

//! Hardware threads available to this process.
int hardware_threads();

}  // namespace osteomap
