// ParseJsonBody against nlohmann::json::parse: the same document (number
// types included) or the same parse_error, for search bodies, edge cases of
// the number grammar, and random corruptions of real bodies.

#include "query/json_body.h"

#include <gtest/gtest.h>

#include <random>
#include <string>
#include <vector>

namespace mcoo::query {
namespace {

using nlohmann::json;

// The outcome of a parse: the document's dump with every value's type, or
// the exception's message.
std::string Outcome(const std::function<json()>& parse) {
  try {
    const json document = parse();
    std::string typed;
    // dump() prints 1.0 as 1.0 and 1 as 1, but -0 and 0 alike: add types.
    const std::function<void(const json&)> walk = [&](const json& value) {
      typed += std::to_string(static_cast<int>(value.type()));
      if (value.is_structured()) {
        for (const auto& item : value.items()) walk(item.value());
      }
    };
    walk(document);
    return document.dump() + " types " + typed;
  } catch (const json::exception& error) {  // parse_error, out_of_range (1e400)
    return std::string("error ") + error.what();
  }
}

void ExpectSameAsNlohmann(const std::string& text) {
  EXPECT_EQ(Outcome([&] { return ParseJsonBody(text); }),
            Outcome([&] { return json::parse(text); }))
      << "body: " << text;
}

std::string Embedding(size_t n, uint32_t seed) {
  std::mt19937 random(seed);
  std::normal_distribution<double> normal(0.0, 0.05);
  json values = json::array();
  for (size_t i = 0; i < n; ++i) values.push_back(normal(random));
  return values.dump();
}

TEST(JsonBody, SearchBodiesAreTheDocumentNlohmannReads) {
  const std::string vector = Embedding(512, 1);
  ExpectSameAsNlohmann(R"({"embedding":)" + vector + R"(,"k":10})");
  ExpectSameAsNlohmann(R"({ "k" : 5 , "embedding" : )" + vector +
                       R"( , "filters": {"label": ["car", "bus"], "near": [1, 2, 3], "radius": 20},
                         "layer": "object", "version": 3 }  )");
  ExpectSameAsNlohmann("\n\t{\"embedding\"\r\n:\n" + vector + "\n}\n");
  // The embedding parses to the very doubles strtod gives.
  const json fast = ParseJsonBody(R"({"embedding":)" + vector + "}");
  const json slow = json::parse(R"({"embedding":)" + vector + "}");
  ASSERT_EQ(fast["embedding"].size(), 512u);
  for (size_t i = 0; i < 512; ++i) {
    ASSERT_EQ(fast["embedding"][i].get<double>(), slow["embedding"][i].get<double>()) << i;
  }
}

TEST(JsonBody, NumberTypesAndGrammarFollowNlohmann) {
  const std::vector<std::string> arrays = {
      "[1,2,3,4,5,6,7,8]",
      "[-1,-2,3,4,5,6,7,-0]",
      "[0.5,1e3,1E-3,2.5e+2,-0.0,0,18446744073709551615,-9223372036854775808]",
      "[18446744073709551616,1,2,3,4,5,6,7]",  // overflows uint64: a float
      "[-9223372036854775809,1,2,3,4,5,6,7]",  // overflows int64: a float
      "[1e400,1,2,3,4,5,6,7]",                 // out of double range
      "[4.9e-324,2.2250738585072014e-308,1,2,3,4,5,6]",
      "[1,2,3,4,5,6,7]",  // short: nlohmann's
      "[ 1 , 2 , 3 , 4 , 5 , 6 , 7 , 8 ]",
      "[01,2,3,4,5,6,7,8]",
      "[+1,2,3,4,5,6,7,8]",
      "[.5,2,3,4,5,6,7,8]",
      "[1.,2,3,4,5,6,7,8]",
      "[1e,2,3,4,5,6,7,8]",
      "[-,2,3,4,5,6,7,8]",
      "[NaN,2,3,4,5,6,7,8]",
      "[Infinity,2,3,4,5,6,7,8]",
      "[0x1F,2,3,4,5,6,7,8]",
      "[1,2,3,4,5,6,7,8,]",
      "[1,,2,3,4,5,6,7,8]",
      "[1 2,3,4,5,6,7,8,9]",
      "[1,2,3,4,5,6,7,8",
      "[1,2,3,4,5,6,7,\"8\"]",
      "[1,2,3,4,5,6,7,null]",
      "[1,2,3,4,5,6,7,[8]]",
      "[1,2,3,4,5,6,7,8]]",
  };
  for (const std::string& array : arrays) {
    ExpectSameAsNlohmann(R"({"embedding":)" + array + R"(,"k":3})");
    ExpectSameAsNlohmann(R"({"k":3,"embedding":)" + array + "}");
  }
}

TEST(JsonBody, StructureAroundTheArraysFollowsNlohmann) {
  const std::string v = "[1.5,2,3,4,5,6,7,8]";
  const std::vector<std::string> bodies = {
      "{\"a\":" + v + ",\"b\":" + v + "}",  // two fast arrays
      "{\"a\":" + v + ",\"a\":" + v + "}",  // repeated key
      "{\"a\":" + v + ",\"a\":1}",
      "{\"a\":1,\"a\":" + v + "}",
      "{\"emb\\u0065dding\":" + v + "}",            // escaped key
      "{\"s\":\"}],[\\\"\",\"a\":" + v + "}",       // brackets in strings
      "{\"o\":{\"a\":" + v + "},\"b\":" + v + "}",  // nested arrays stay
      "{\"a\":" + v + "}garbage",
      "{\"a\":" + v + "} {}",
      "{\"a\":" + v,
      "{\"a\":" + v + ",}",
      "{\"a\":" + v + " \"b\":1}",
      "{\"a\" " + v + "}",
      "{\"a\":" + v + ",\"b\":[1,2}",
      "{\"b\":[1,2},\"a\":" + v + "}",
      "{\"b\":{\"c\":]},\"a\":" + v + "}",
      "{\"b\":tru,\"a\":" + v + "}",
      "{\"b\":\"tab\there\",\"a\":" + v + "}",
      "[" + v + "]",
      v,
      "{}",
      "",
      " ",
      "{\"a\":" + v + ",\"b\":\"" + std::string("\xff\xfe") + "\"}",
  };
  for (const std::string& body : bodies) ExpectSameAsNlohmann(body);
}

TEST(JsonBody, RandomCorruptionsGiveNlohmannsAnswer) {
  const std::string vector = Embedding(24, 2);
  const std::string body = R"({"embedding":)" + vector +
                           R"(,"k":10,"filters":{"label":"car","near":[1,2,3]},"x":)" +
                           Embedding(9, 3) + "}";
  const std::string alphabet = "{}[],:\"\\-+.eE0123456789 ntuf";
  std::mt19937 random(7);
  for (int trial = 0; trial < 4000; ++trial) {
    std::string text = body;
    const int edits = 1 + static_cast<int>(random() % 3);
    for (int e = 0; e < edits; ++e) {
      const size_t at = random() % text.size();
      const char c = alphabet[random() % alphabet.size()];
      switch (random() % 3) {
        case 0:
          text[at] = c;
          break;
        case 1:
          text.insert(text.begin() + static_cast<std::ptrdiff_t>(at), c);
          break;
        default:
          text.erase(at, 1 + random() % 4);
          break;
      }
      if (text.empty()) text = "{";
    }
    ExpectSameAsNlohmann(text);
    if (HasFailure()) break;
  }
}

}  // namespace
}  // namespace mcoo::query
