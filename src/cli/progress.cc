#include "cli/progress.h"

#include <algorithm>
#include <cstdio>
#include <ostream>

namespace mcoo::cli {

ProgressBar::ProgressBar(std::string label, size_t total, std::ostream& err, bool enabled)
    : label_(std::move(label)),
      total_(std::max<size_t>(total, 1)),
      err_(err),
      enabled_(enabled),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_ - std::chrono::seconds(1)) {}

ProgressBar::~ProgressBar() {
  if (!finished_) Finish();
}

void ProgressBar::Update(size_t done) {
  done_ = std::min(done, total_);
  const auto now = std::chrono::steady_clock::now();
  if (now - last_draw_ < std::chrono::milliseconds(100) && done_ < total_) return;
  last_draw_ = now;
  Draw();
}

void ProgressBar::Finish() {
  if (finished_) return;
  finished_ = true;
  if (!enabled_) return;
  Draw();
  err_ << "\n" << std::flush;
}

void ProgressBar::Draw() {
  if (!enabled_) return;
  constexpr int kWidth = 30;
  const double fraction = static_cast<double>(done_) / static_cast<double>(total_);
  const int filled = static_cast<int>(fraction * kWidth);
  const double elapsed_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  char buffer[128];
  std::snprintf(buffer, sizeof(buffer), "] %3d%% %zu/%zu %.1fs", static_cast<int>(fraction * 100),
                done_, total_, elapsed_s);
  err_ << "\r" << label_ << " [" << std::string(filled, '#') << std::string(kWidth - filled, '.')
       << buffer << std::flush;
}

}  // namespace mcoo::cli
