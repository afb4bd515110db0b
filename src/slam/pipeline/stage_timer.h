#pragma once

// Wall-time statistics per pipeline stage, for `mcoo run --profile` and the
// run summary. Thread-safe: tracking and mapping threads record into one.

#include <chrono>
#include <map>
#include <mutex>
#include <string>
#include <vector>

namespace mcoo {

struct StageStats {
  std::string name;
  size_t count = 0;
  double total_ms = 0.0;
  double median_ms = 0.0;
  double p95_ms = 0.0;
  double max_ms = 0.0;
};

class StageTimer {
 public:
  void Record(const std::string& stage, double milliseconds);
  // Stages in the order they were first recorded.
  std::vector<StageStats> Stats() const;

 private:
  mutable std::mutex mutex_;
  std::vector<std::string> order_;
  std::map<std::string, std::vector<double>> samples_;
};

// Records the time from construction to Stop() (or destruction) under `stage`.
class ScopedStage {
 public:
  ScopedStage(StageTimer* timer, std::string stage)
      : timer_(timer), stage_(std::move(stage)), start_(std::chrono::steady_clock::now()) {}
  ~ScopedStage() { Stop(); }
  ScopedStage(const ScopedStage&) = delete;
  ScopedStage& operator=(const ScopedStage&) = delete;

  // Milliseconds since construction; records them the first time.
  double Stop();

 private:
  StageTimer* timer_;
  std::string stage_;
  std::chrono::steady_clock::time_point start_;
  bool stopped_ = false;
  double elapsed_ms_ = 0.0;
};

}  // namespace mcoo
