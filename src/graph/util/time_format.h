#pragma once

#include <string>

#include "graph/trajectory/trajectory_io.h"

namespace mcoo {

// Wall-clock time now, in nanoseconds since the Unix epoch.
TimestampNs NowNs();

// "2024-05-01T12:34:56Z" (UTC, whole seconds), for logs and listings.
std::string FormatUtcTime(TimestampNs time_ns);

}  // namespace mcoo
