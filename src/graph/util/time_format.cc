#include "graph/util/time_format.h"

#include <chrono>
#include <ctime>

namespace mcoo {

TimestampNs NowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

std::string FormatUtcTime(TimestampNs time_ns) {
  TimestampNs seconds = time_ns / kNanosecondsPerSecond;
  if (time_ns < 0 && time_ns % kNanosecondsPerSecond != 0) --seconds;
  const std::time_t time = static_cast<std::time_t>(seconds);
  std::tm utc{};
  if (gmtime_r(&time, &utc) == nullptr) return std::to_string(time_ns) + " ns";
  char buffer[32];
  std::strftime(buffer, sizeof(buffer), "%Y-%m-%dT%H:%M:%SZ", &utc);
  return buffer;
}

}  // namespace mcoo
