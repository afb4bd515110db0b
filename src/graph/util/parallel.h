#pragma once

// Runs fn(0) .. fn(count - 1) on up to `threads` threads (the caller's
// included), handing out indices in order; returns when all are done.
// For a few coarse, independent tasks (one per camera): threads are
// started per call.

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <thread>
#include <vector>

namespace mcoo {

template <typename Fn>
void ParallelFor(size_t count, size_t threads, const Fn& fn) {
  std::atomic<size_t> next{0};
  const auto work = [&] {
    for (size_t i = next++; i < count; i = next++) fn(i);
  };
  std::vector<std::thread> workers;
  for (size_t t = 1; t < std::min(count, threads); ++t) workers.emplace_back(work);
  work();
  for (std::thread& worker : workers) worker.join();
}

}  // namespace mcoo
