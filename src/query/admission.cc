#include "query/admission.h"

#include <algorithm>

#include "graph/util/error.h"

namespace mcoo::query {

AdmissionGate::AdmissionGate(int slots) : slots_(slots), free_(slots) {
  if (slots < 1) ThrowInputError("admission slots", "must be >= 1, got " + std::to_string(slots));
}

bool AdmissionGate::Enter(const Deadline& deadline) {
  std::unique_lock<std::mutex> lock(mutex_);
  if (free_ > 0 && queue_.empty()) {
    --free_;
    return true;
  }
  if (deadline.Expired()) return false;
  Waiter self;
  queue_.push_back(&self);
  while (!self.admitted) {
    if (deadline.never()) {
      self.wake.wait(lock);
    } else if (self.wake.wait_until(lock, *deadline.at()) == std::cv_status::timeout &&
               !self.admitted) {
      queue_.erase(std::find(queue_.begin(), queue_.end(), &self));
      return false;
    }
  }
  return true;
}

void AdmissionGate::Leave() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (queue_.empty()) {
    ++free_;
    return;
  }
  // The slot passes straight to the oldest waiter: a newcomer cannot take
  // it between this release and that waiter's wake-up.
  Waiter* next = queue_.front();
  queue_.pop_front();
  next->admitted = true;
  next->wake.notify_one();
}

size_t AdmissionGate::waiting() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return queue_.size();
}

AdmissionGate::Pass::Pass(AdmissionGate& gate, const Deadline& deadline, const std::string& what)
    : gate_(gate) {
  if (!gate.Enter(deadline)) {
    throw DeadlineExceededError(what + ": waited " + std::to_string(deadline.budget().count()) +
                                " ms for a free worker (the server is overloaded)");
  }
}

}  // namespace mcoo::query
