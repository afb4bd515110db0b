#include "query/text_match.h"

#include <algorithm>
#include <cctype>
#include <map>
#include <utility>

namespace mcoo::query {
namespace {

// Irregular plurals of words that occur in street-scene labels.
const std::map<std::string, std::string, std::less<>>& IrregularPlurals() {
  static const std::map<std::string, std::string, std::less<>> kPlurals = {
      {"people", "person"}, {"persons", "person"}, {"men", "man"},
      {"women", "woman"},   {"children", "child"}, {"leaves", "leaf"},
      {"buses", "bus"},     {"busses", "bus"},     {"boxes", "box"},
  };
  return kPlurals;
}

// Query words (singular, space-joined) -> the labels they also mean. The
// classes are those of the synthetic world and common detector vocabularies;
// a real text encoder replaces this table once a map configures one.
const std::vector<std::pair<std::string, std::vector<std::string>>>& SynonymTable() {
  static const std::vector<std::pair<std::string, std::vector<std::string>>> kTable = {
      {"hydrant", {"fire hydrant"}},
      {"fireplug", {"fire hydrant"}},
      {"automobile", {"car"}},
      {"auto", {"car"}},
      {"vehicle", {"car", "truck", "bus", "motorcycle"}},
      {"motor vehicle", {"car", "truck", "bus", "motorcycle"}},
      {"lorry", {"truck"}},
      {"van", {"car", "truck"}},
      {"coach", {"bus"}},
      {"bike", {"bicycle", "motorcycle"}},
      {"cycle", {"bicycle"}},
      {"motorbike", {"motorcycle"}},
      {"scooter", {"motorcycle"}},
      {"pedestrian", {"person"}},
      {"human", {"person"}},
      {"man", {"person"}},
      {"woman", {"person"}},
      {"child", {"person"}},
      {"seat", {"bench"}},
      {"sign", {"traffic sign"}},
      {"road sign", {"traffic sign"}},
      {"street sign", {"traffic sign"}},
      {"signal", {"traffic light"}},
      {"traffic signal", {"traffic light"}},
      {"stoplight", {"traffic light"}},
      {"lamp", {"street lamp"}},
      {"streetlight", {"street lamp"}},
      {"street light", {"street lamp"}},
      {"lamppost", {"street lamp"}},
      {"lamp post", {"street lamp"}},
      {"bin", {"trash bin"}},
      {"trash can", {"trash bin"}},
      {"garbage can", {"trash bin"}},
      {"rubbish bin", {"trash bin"}},
      {"dustbin", {"trash bin"}},
      {"cone", {"traffic cone"}},
      {"post", {"bollard"}},
      {"letterbox", {"mailbox"}},
      {"postbox", {"mailbox"}},
      {"plant", {"potted plant", "tree"}},
      {"shrub", {"potted plant", "tree"}},
      {"bush", {"potted plant", "tree"}},
      {"vegetation", {"tree", "potted plant"}},
  };
  return kTable;
}

std::string Join(const std::vector<std::string>& tokens) {
  std::string joined;
  for (const std::string& token : tokens) {
    if (!joined.empty()) joined += ' ';
    joined += token;
  }
  return joined;
}

// True when `phrase` occurs in `tokens` as consecutive tokens.
bool ContainsPhrase(const std::vector<std::string>& tokens,
                    const std::vector<std::string>& phrase) {
  if (phrase.empty() || phrase.size() > tokens.size()) return false;
  for (size_t start = 0; start + phrase.size() <= tokens.size(); ++start) {
    if (std::equal(phrase.begin(), phrase.end(), tokens.begin() + static_cast<long>(start))) {
      return true;
    }
  }
  return false;
}

}  // namespace

std::string Singular(std::string_view token) {
  const auto irregular = IrregularPlurals().find(token);
  if (irregular != IrregularPlurals().end()) return irregular->second;
  const auto ends_with = [&](std::string_view suffix) {
    return token.size() > suffix.size() + 1 && token.substr(token.size() - suffix.size()) == suffix;
  };
  std::string word(token);
  if (ends_with("ies")) return word.substr(0, word.size() - 3) + "y";
  // "benches", "boxes", "glasses", "bushes": the plural added "es".
  if (ends_with("ches") || ends_with("shes") || ends_with("xes") || ends_with("sses") ||
      ends_with("zes")) {
    return word.substr(0, word.size() - 2);
  }
  // "bus", "glass", "bonus", "gas": words that end in s without being plurals.
  const auto keeps_s = [&](std::string_view suffix) {
    return token.size() >= suffix.size() && token.substr(token.size() - suffix.size()) == suffix;
  };
  if (token.size() <= 3 || keeps_s("ss") || keeps_s("us") || keeps_s("is")) return word;
  if (keeps_s("s")) return word.substr(0, word.size() - 1);
  return word;
}

std::vector<std::string> LabelTokens(std::string_view text) {
  std::vector<std::string> tokens;
  std::string current;
  const auto flush = [&]() {
    if (!current.empty()) tokens.push_back(Singular(current));
    current.clear();
  };
  for (const char c : text) {
    const auto byte = static_cast<unsigned char>(c);
    if (std::isalnum(byte) != 0) {
      current += static_cast<char>(std::tolower(byte));
    } else {
      flush();
    }
  }
  flush();
  return tokens;
}

std::vector<std::string> SynonymExpansions(std::string_view query) {
  const std::vector<std::string> tokens = LabelTokens(query);
  std::vector<std::string> expansions;
  for (const auto& [phrase, labels] : SynonymTable()) {
    if (!ContainsPhrase(tokens, LabelTokens(phrase))) continue;
    for (const std::string& label : labels) {
      const std::string normalized = Join(LabelTokens(label));
      if (std::find(expansions.begin(), expansions.end(), normalized) == expansions.end()) {
        expansions.push_back(normalized);
      }
    }
  }
  return expansions;
}

std::vector<std::string> LabelTokenSet(std::string_view label) {
  std::vector<std::string> tokens = LabelTokens(label);
  std::sort(tokens.begin(), tokens.end());
  tokens.erase(std::unique(tokens.begin(), tokens.end()), tokens.end());
  return tokens;
}

LabelMatcher::LabelMatcher(std::string_view query) {
  alternatives_.emplace_back(1.0, LabelTokenSet(query));
  for (const std::string& expansion : SynonymExpansions(query)) {
    alternatives_.emplace_back(kSynonymWeight, LabelTokenSet(expansion));
  }
}

double LabelMatcher::Score(const std::vector<std::string>& label_token_set) const {
  double best = 0.0;
  for (const auto& [weight, tokens] : alternatives_) {
    if (tokens.empty() || label_token_set.empty()) continue;
    // Jaccard overlap of two sorted sets.
    size_t common = 0;
    auto a = tokens.begin();
    auto b = label_token_set.begin();
    while (a != tokens.end() && b != label_token_set.end()) {
      if (*a < *b) {
        ++a;
      } else if (*b < *a) {
        ++b;
      } else {
        ++common;
        ++a;
        ++b;
      }
    }
    const double jaccard = static_cast<double>(common) /
                           static_cast<double>(tokens.size() + label_token_set.size() - common);
    best = std::max(best, weight * jaccard);
  }
  return best;
}

double LabelMatchScore(std::string_view query, std::string_view label) {
  return LabelMatcher(query).Score(LabelTokenSet(label));
}

}  // namespace mcoo::query
