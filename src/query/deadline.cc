#include "query/deadline.h"

namespace mcoo::query {

Deadline Deadline::After(std::chrono::milliseconds budget, Clock::time_point start) {
  Deadline deadline;
  deadline.at_ = start + budget;
  deadline.budget_ = budget;
  return deadline;
}

void Deadline::Check(const std::string& what) const {
  if (!Expired()) return;
  throw DeadlineExceededError(what + ": the query ran past the server's time limit of " +
                              std::to_string(budget_.count()) +
                              " ms; narrow it (smaller radius or distance, a label or box "
                              "filter) or ask for fewer results");
}

}  // namespace mcoo::query
