#pragma once

// First-come-first-served admission of compute-heavy requests.
//
// The server's worker pool (--threads, 8 by default) may hold more slow
// requests than there are cores: computing all at once, the scheduler would
// share the cores among them and every answer would take several times its
// own compute time, with a long scheduling tail. A gate with as many slots as
// cores runs the
// queries in arrival order instead: the mean latency stays the same (the
// work is the same), but each request waits only for those that came before
// it, and the threads that wait sleep and leave the cores to the network
// I/O. A request that would wait past its deadline gives up (503).
//
//   AdmissionGate gate(2);
//   AdmissionGate::Pass pass(gate, deadline, "search");  // may throw
//   ... compute ...                                       // slot freed on scope exit

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>
#include <string>

#include "query/deadline.h"

namespace mcoo::query {

class AdmissionGate {
 public:
  // `slots` >= 1 requests run at once.
  explicit AdmissionGate(int slots);
  AdmissionGate(const AdmissionGate&) = delete;
  AdmissionGate& operator=(const AdmissionGate&) = delete;

  // Waits for a slot in arrival order; false when `deadline` passes first
  // (the request then holds no slot).
  bool Enter(const Deadline& deadline);
  // Frees a slot taken by Enter, handing it to the longest waiter.
  void Leave();

  int slots() const { return slots_; }
  // Requests waiting now.
  size_t waiting() const;

  // Holds a slot for its lifetime; throws DeadlineExceededError naming
  // `what` when the deadline passes while waiting.
  class Pass {
   public:
    Pass(AdmissionGate& gate, const Deadline& deadline, const std::string& what);
    ~Pass() { gate_.Leave(); }
    Pass(const Pass&) = delete;
    Pass& operator=(const Pass&) = delete;

   private:
    AdmissionGate& gate_;
  };

 private:
  struct Waiter {
    std::condition_variable wake;
    bool admitted = false;
  };

  const int slots_;
  mutable std::mutex mutex_;
  int free_;
  std::deque<Waiter*> queue_;
};

}  // namespace mcoo::query
