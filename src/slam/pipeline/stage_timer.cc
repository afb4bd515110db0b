#include "slam/pipeline/stage_timer.h"

#include <algorithm>
#include <cmath>

namespace mcoo {
namespace {

// Nearest-rank percentile of sorted samples.
double Percentile(const std::vector<double>& sorted, double fraction) {
  if (sorted.empty()) return 0.0;
  const size_t rank = static_cast<size_t>(std::ceil(fraction * static_cast<double>(sorted.size())));
  return sorted[std::clamp<size_t>(rank, 1, sorted.size()) - 1];
}

}  // namespace

void StageTimer::Record(const std::string& stage, double milliseconds) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto [it, inserted] = samples_.try_emplace(stage);
  if (inserted) order_.push_back(stage);
  it->second.push_back(milliseconds);
}

std::vector<StageStats> StageTimer::Stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<StageStats> stats;
  for (const std::string& stage : order_) {
    std::vector<double> sorted = samples_.at(stage);
    std::sort(sorted.begin(), sorted.end());
    StageStats entry;
    entry.name = stage;
    entry.count = sorted.size();
    for (const double value : sorted) entry.total_ms += value;
    entry.median_ms = Percentile(sorted, 0.5);
    entry.p95_ms = Percentile(sorted, 0.95);
    entry.max_ms = sorted.empty() ? 0.0 : sorted.back();
    stats.push_back(entry);
  }
  return stats;
}

double ScopedStage::Stop() {
  if (!stopped_) {
    stopped_ = true;
    elapsed_ms_ = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() -
                                                            start_)
                      .count();
    if (timer_ != nullptr) timer_->Record(stage_, elapsed_ms_);
  }
  return elapsed_ms_;
}

}  // namespace mcoo
