#pragma once

#include <sstream>
#include <string>
#include <vector>

#include "cli/app.h"

namespace mcoo::cli {

// What one in-process `mcoo` invocation returned and printed.
struct CliResult {
  int code;
  std::string out;
  std::string err;
};

// Runs `mcoo` in-process with these arguments (no program name).
inline CliResult RunCli(const std::vector<std::string>& args) {
  std::ostringstream out;
  std::ostringstream err;
  const int code = RunMcoo(args, out, err);
  return {code, out.str(), err.str()};
}

}  // namespace mcoo::cli
