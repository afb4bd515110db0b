#pragma once

#include <algorithm>
#include <cstddef>
#include <thread>

#include "graph/util/parallel.h"

namespace mcoo::synthetic {

using mcoo::WorkerCount;

// Runs task(i) for i in [0, count) on `threads` threads, handing out indices
// dynamically (mcoo::ParallelFor with int indices). Tasks must be
// independent; results then do not depend on the thread count. The first
// exception a task throws is rethrown here.
template <typename Task>
void ParallelFor(int count, int threads, Task&& task) {
  if (count <= 0) return;
  mcoo::ParallelFor(static_cast<size_t>(count), static_cast<size_t>(std::max(threads, 1)),
                    [&task](size_t i) { task(static_cast<int>(i)); });
}

}  // namespace mcoo::synthetic
