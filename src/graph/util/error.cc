#include "graph/util/error.h"

namespace mcoo {

std::string InputMessage(const std::string& input, const std::string& problem) {
  return input.empty() ? problem : input + ": " + problem;
}

void ThrowInputError(const std::string& input, const std::string& problem) {
  throw InputError(InputMessage(input, problem));
}

}  // namespace mcoo
