// mcoo::ParallelFor: every index once, on up to the threads asked for, and
// a task's exception rethrown to the caller after all threads stopped.

#include "graph/util/parallel.h"

#include <gtest/gtest.h>

#include <atomic>
#include <stdexcept>
#include <vector>

namespace mcoo {
namespace {

TEST(ParallelForTest, RunsEveryIndexOnce) {
  for (const size_t threads : {size_t{1}, size_t{2}, size_t{8}}) {
    std::vector<std::atomic<int>> runs(1000);
    ParallelFor(runs.size(), threads, [&](size_t i) { ++runs[i]; });
    for (size_t i = 0; i < runs.size(); ++i) ASSERT_EQ(runs[i].load(), 1) << i << " " << threads;
  }
  ParallelFor(0, 4, [](size_t) { FAIL() << "no index to run"; });
}

TEST(ParallelForTest, RethrowsTheFirstExceptionAndStopsHandingOut) {
  for (const size_t threads : {size_t{1}, size_t{4}}) {
    std::atomic<size_t> ran{0};
    EXPECT_THROW(ParallelFor(10000000, threads,
                             [&](size_t i) {
                               ++ran;
                               if (i == 10) throw std::runtime_error("task 10 failed");
                             }),
                 std::runtime_error);
    EXPECT_LT(ran.load(), 10000000u) << threads;  // indices after the failure were not handed out
  }
}

}  // namespace
}  // namespace mcoo
