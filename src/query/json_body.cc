#include "query/json_body.h"

#include <charconv>
#include <cstdint>
#include <string>
#include <vector>

namespace mcoo::query {
namespace {

using nlohmann::json;
constexpr size_t kNone = std::string_view::npos;

bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; }
bool IsDigit(char c) { return c >= '0' && c <= '9'; }

size_t SkipSpace(std::string_view s, size_t i) {
  while (i < s.size() && IsSpace(s[i])) ++i;
  return i;
}

// s[i] == '"': the index after the closing quote, or kNone for a string
// that does not end or holds a control character. `plain`: no escapes.
size_t ScanString(std::string_view s, size_t i, bool* plain) {
  *plain = true;
  for (++i; i < s.size(); ++i) {
    const char c = s[i];
    if (c == '"') return i + 1;
    if (c == '\\') {
      *plain = false;
      ++i;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      return kNone;
    }
  }
  return kNone;
}

// Skips the value at s[i] (any JSON value, not validated: nlohmann parses
// it later); the index after it, or kNone.
size_t SkipValue(std::string_view s, size_t i) {
  int depth = 0;
  while (i < s.size()) {
    const char c = s[i];
    if (c == '"') {
      bool plain = true;
      i = ScanString(s, i, &plain);
      if (i == kNone) return kNone;
      if (depth == 0) return i;
    } else if (c == '[' || c == '{') {
      ++depth;
      ++i;
    } else if (c == ']' || c == '}') {
      if (depth == 0) return i;  // ends the enclosing object: a scalar ended
      ++i;
      if (--depth == 0) return i;
    } else if (depth == 0 && (c == ',' || IsSpace(c))) {
      return i;
    } else {
      ++i;
    }
  }
  return depth == 0 ? i : kNone;
}

// One JSON number at s[*i] (RFC 8259 grammar), typed like nlohmann's lexer:
// unsigned without a sign, integer with one, float with a fraction or an
// exponent. False (and nothing consumed that matters) when the text is not a
// number or does not fit the type nlohmann would choose.
bool ParseNumber(std::string_view s, size_t* i, json* out) {
  const size_t start = *i;
  size_t j = start;
  const bool negative = j < s.size() && s[j] == '-';
  if (negative) ++j;
  if (j >= s.size() || !IsDigit(s[j])) return false;
  if (s[j] == '0') {
    ++j;
  } else {
    while (j < s.size() && IsDigit(s[j])) ++j;
  }
  bool is_float = false;
  if (j < s.size() && s[j] == '.') {
    is_float = true;
    ++j;
    if (j >= s.size() || !IsDigit(s[j])) return false;
    while (j < s.size() && IsDigit(s[j])) ++j;
  }
  if (j < s.size() && (s[j] == 'e' || s[j] == 'E')) {
    is_float = true;
    ++j;
    if (j < s.size() && (s[j] == '+' || s[j] == '-')) ++j;
    if (j >= s.size() || !IsDigit(s[j])) return false;
    while (j < s.size() && IsDigit(s[j])) ++j;
  }
  const char* first = s.data() + start;
  const char* last = s.data() + j;
  if (is_float) {
    double value = 0.0;
    const auto [end, error] = std::from_chars(first, last, value);
    if (error != std::errc() || end != last) return false;
    *out = value;
  } else if (negative) {
    int64_t value = 0;
    const auto [end, error] = std::from_chars(first, last, value);
    if (error != std::errc() || end != last) return false;  // overflow: nlohmann's float
    *out = value;
  } else {
    uint64_t value = 0;
    const auto [end, error] = std::from_chars(first, last, value);
    if (error != std::errc() || end != last) return false;
    *out = value;
  }
  *i = j;
  return true;
}

// s[*i] == '[': an array of numbers only, at least kFastJsonArrayMin long.
// On success *i is past the ']'.
bool ParseNumberArray(std::string_view s, size_t* i, json* out) {
  size_t j = SkipSpace(s, *i + 1);
  json array = json::array();
  auto& values = array.get_ref<json::array_t&>();
  values.reserve(std::min<size_t>(s.size() / 2, 4096));
  while (true) {
    json value;
    if (!ParseNumber(s, &j, &value)) return false;
    values.push_back(std::move(value));
    j = SkipSpace(s, j);
    if (j >= s.size()) return false;
    if (s[j] == ']') break;
    if (s[j] != ',') return false;
    j = SkipSpace(s, j + 1);
  }
  if (values.size() < kFastJsonArrayMin) return false;
  *i = j + 1;
  *out = std::move(array);
  return true;
}

struct FastArray {
  std::string key;
  size_t begin = 0;  // the '['
  size_t end = 0;    // past the ']'
  json value;
};

// Finds the long number arrays among the values of the top-level object.
// False when the body is not an object, is malformed in a way the scan
// notices, or has a key the splice could get wrong (escaped, or repeated
// next to a fast array): the caller then parses the whole text.
bool FindFastArrays(std::string_view s, std::vector<FastArray>* arrays) {
  size_t i = SkipSpace(s, 0);
  if (i >= s.size() || s[i] != '{') return false;
  i = SkipSpace(s, i + 1);
  if (i < s.size() && s[i] == '}') return false;
  std::vector<std::string_view> keys;
  while (true) {
    if (i >= s.size() || s[i] != '"') return false;
    bool plain = true;
    const size_t key_end = ScanString(s, i, &plain);
    if (key_end == kNone || !plain) return false;
    const std::string_view key = s.substr(i + 1, key_end - i - 2);
    keys.push_back(key);
    i = SkipSpace(s, key_end);
    if (i >= s.size() || s[i] != ':') return false;
    i = SkipSpace(s, i + 1);
    if (i >= s.size()) return false;
    FastArray array;
    size_t after = i;
    if (s[i] == '[' && ParseNumberArray(s, &after, &array.value)) {
      array.key = std::string(key);
      array.begin = i;
      array.end = after;
      arrays->push_back(std::move(array));
      i = after;
    } else {
      i = SkipValue(s, i);
      if (i == kNone) return false;
    }
    i = SkipSpace(s, i);
    if (i >= s.size()) return false;
    if (s[i] == '}') break;
    if (s[i] != ',') return false;
    i = SkipSpace(s, i + 1);
  }
  // nlohmann keeps the last of repeated keys; keep the splice out of that.
  for (const FastArray& array : *arrays) {
    size_t count = 0;
    for (const std::string_view key : keys) count += key == array.key ? 1 : 0;
    if (count != 1) return false;
  }
  return !arrays->empty();
}

}  // namespace

json ParseJsonBody(std::string_view text) {
  std::vector<FastArray> arrays;
  if (!FindFastArrays(text, &arrays)) return json::parse(text);
  // The document with each fast array replaced by null: valid exactly when
  // the original is (null and a number array are both values), so a
  // failure is reported from the original text, with its positions.
  std::string rest;
  rest.reserve(text.size() / 8 + 64);
  size_t from = 0;
  for (const FastArray& array : arrays) {
    rest.append(text.substr(from, array.begin - from));
    rest.append("null");
    from = array.end;
  }
  rest.append(text.substr(from));
  json document;
  try {
    document = json::parse(rest);
  } catch (const json::exception&) {  // parse_error, out_of_range
    return json::parse(text);
  }
  for (FastArray& array : arrays) document[array.key] = std::move(array.value);
  return document;
}

}  // namespace mcoo::query
