#include "osteomap/core/parallel.h"

#include <tbb/global_control.h>
#include <tbb/info.h>

namespace osteomap {

struct ThreadLimit::Impl {
  std::unique_ptr<tbb::global_control> control;
};

ThreadLimit::ThreadLimit(int max_threads) : impl_(new Impl) {
  if (max_threads > 0)
    impl_->control = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                           std::size_t(max_threads));
}

ThreadLimit::~ThreadLimit() = default;

int hardware_threads() {
  return tbb::info::default_concurrency();
}

}  // namespace osteomap
