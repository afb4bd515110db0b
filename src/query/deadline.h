#pragma once

// A time limit on the work of one query, so that a request asking for an
// expensive answer (a class_near over the whole map with a huge distance, a
// filter scan of 1e5 nodes behind a slow client) cannot hold a server
// thread for longer than the server allows.
//
//   const Deadline deadline = Deadline::After(std::chrono::milliseconds(2000));
//   DeadlineTicker tick(deadline, "class_near");
//   for (...) { tick(); ... }   // throws DeadlineExceededError once late
//
// A default-constructed Deadline never expires (the CLI, tests).

#include <chrono>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>

namespace mcoo::query {

// The work ran past its deadline (HTTP 503 "deadline_exceeded").
class DeadlineExceededError : public std::runtime_error {
 public:
  explicit DeadlineExceededError(const std::string& message) : std::runtime_error(message) {}
};

class Deadline {
 public:
  using Clock = std::chrono::steady_clock;

  Deadline() = default;
  // Expires `budget` after `start`.
  static Deadline After(std::chrono::milliseconds budget, Clock::time_point start = Clock::now());

  bool never() const { return !at_; }
  // When it expires (nullopt: never).
  const std::optional<Clock::time_point>& at() const { return at_; }
  bool Expired() const { return at_ && Clock::now() >= *at_; }
  // The budget it was made with (0 for never).
  std::chrono::milliseconds budget() const { return budget_; }
  // Throws DeadlineExceededError naming `what` when expired.
  void Check(const std::string& what) const;

 private:
  std::optional<Clock::time_point> at_;
  std::chrono::milliseconds budget_{0};
};

// Checks a deadline from inside a loop, reading the clock only every
// `stride` calls, starting with the first (a clock read costs ~20 ns; a
// loop step far less).
class DeadlineTicker {
 public:
  DeadlineTicker(const Deadline& deadline, std::string what, uint32_t stride = 1024)
      : deadline_(deadline), what_(std::move(what)), stride_(stride) {}
  void operator()() {
    // The first call checks too: a deadline already past stops at once.
    if (deadline_.never() || count_++ % stride_ != 0) return;
    deadline_.Check(what_);
  }

 private:
  const Deadline& deadline_;
  std::string what_;
  uint32_t stride_;
  uint32_t count_ = 0;
};

}  // namespace mcoo::query
