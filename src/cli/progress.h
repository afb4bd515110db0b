#pragma once

#include <chrono>
#include <cstddef>
#include <iosfwd>
#include <string>

namespace mcoo::cli {

// A one-line "\r" progress bar on stderr, drawn only when stderr is a
// terminal, throttled to about 10 redraws per second.
class ProgressBar {
 public:
  ProgressBar(std::string label, size_t total, std::ostream& err, bool enabled);
  ~ProgressBar();
  ProgressBar(const ProgressBar&) = delete;
  ProgressBar& operator=(const ProgressBar&) = delete;

  // Sets the number of finished steps (clamped to the total).
  void Update(size_t done);
  // Draws the final state and ends the line.
  void Finish();

 private:
  void Draw();

  std::string label_;
  size_t total_;
  size_t done_ = 0;
  std::ostream& err_;
  bool enabled_;
  bool finished_ = false;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_draw_;
};

}  // namespace mcoo::cli
