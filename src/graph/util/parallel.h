#pragma once

// Runs fn(0) .. fn(count - 1) on up to `threads` threads (the caller's
// included), handing out indices in order; returns when all are done.
// Threads are started per call: for coarse, independent tasks (one per
// camera) or long loops (inserting 1e5 vectors into an HNSW graph). When
// fn throws, no further indices are handed out, and the first exception is
// rethrown once every thread has stopped.

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace mcoo {

// The number of threads to use for `requested` (0 or less = every hardware
// thread, at least one).
inline int WorkerCount(int requested) {
  if (requested > 0) return requested;
  return std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

template <typename Fn>
void ParallelFor(size_t count, size_t threads, const Fn& fn) {
  std::atomic<size_t> next{0};
  std::exception_ptr failure;
  std::mutex failure_mutex;
  const auto work = [&] {
    try {
      for (size_t i = next++; i < count; i = next++) fn(i);
    } catch (...) {
      std::lock_guard<std::mutex> lock(failure_mutex);
      if (!failure) failure = std::current_exception();
      next = count;
    }
  };
  std::vector<std::thread> workers;
  for (size_t t = 1; t < std::min(count, threads); ++t) workers.emplace_back(work);
  work();
  for (std::thread& worker : workers) worker.join();
  if (failure) std::rethrow_exception(failure);
}

}  // namespace mcoo
