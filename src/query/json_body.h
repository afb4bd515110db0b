#pragma once

// Request bodies to JSON, quickly for the bodies planners send most.
//
// An embedding search carries a 512-d vector: ~10 KB of decimals, and
// nlohmann's lexer copies every number into a std::string and hands it to
// strtod, which makes parsing cost more than the search it asks for.
// ParseJsonBody reads arrays of numbers that are values of the top-level
// object with std::from_chars (correctly rounded like strtod) and parses the
// rest of the document with nlohmann::json::parse, with the array spliced
// out. The result is the document nlohmann::json::parse returns, number
// types included (unsigned, integer, float); any body the fast scan does not
// fully recognise, and every malformed one, goes through
// nlohmann::json::parse whole, so errors are nlohmann's parse_error with its
// usual message and byte position.

#include <string_view>

#include <nlohmann/json.hpp>

namespace mcoo::query {

// Top-level arrays shorter than this go through nlohmann (not worth it).
inline constexpr size_t kFastJsonArrayMin = 8;

// The same result and exceptions as nlohmann::json::parse(text).
nlohmann::json ParseJsonBody(std::string_view text);

}  // namespace mcoo::query
