#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

namespace mcoo {

// Removes leading and trailing whitespace (space, tab, CR, LF).
std::string Trim(std::string_view text);

// Splits on a single character; keeps empty fields ("a,,b" -> 3 fields).
std::vector<std::string> Split(std::string_view text, char delimiter);

// Splits on runs of whitespace; drops empty fields.
std::vector<std::string> SplitWhitespace(std::string_view text);

// Strict number parsing: the whole (trimmed) text must be a finite number.
std::optional<double> ParseDouble(std::string_view text);
std::optional<long long> ParseInt(std::string_view text);

// Parses "a,b,c" into exactly `count` finite numbers; throws InputError naming
// `what` (e.g. "--point") otherwise.
std::vector<double> ParseNumberList(std::string_view text, size_t count, const std::string& what);

bool StartsWith(std::string_view text, std::string_view prefix);
bool EndsWith(std::string_view text, std::string_view suffix);
std::string ToLower(std::string_view text);

}  // namespace mcoo
