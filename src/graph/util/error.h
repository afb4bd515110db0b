#pragma once

#include <stdexcept>
#include <string>

namespace mcoo {

// Bad input from outside the program: a file, a field, an option or a request.
// The message names the input and the problem; the CLI prints it on one line
// and exits non-zero. Bugs use assertions instead.
class InputError : public std::runtime_error {
 public:
  explicit InputError(const std::string& message) : std::runtime_error(message) {}
};

// Raised when a feature exists in the CLI but is not implemented yet.
class NotImplementedError : public std::runtime_error {
 public:
  explicit NotImplementedError(const std::string& what_is_missing)
      : std::runtime_error(what_is_missing + " is not implemented yet") {}
};

// Builds "<input>: <problem>" messages consistently.
std::string InputMessage(const std::string& input, const std::string& problem);

// Throws InputError(InputMessage(input, problem)).
[[noreturn]] void ThrowInputError(const std::string& input, const std::string& problem);

}  // namespace mcoo
