#pragma once

// Text-to-label matching, the search method used while a map has no text
// encoder: a query ("fire hydrants", "Automobile") is compared with class
// labels by token overlap after lower-casing, singularizing and expanding a
// small synonym table. Scores are in [0, 1]: 1 for the same words, less for
// partial overlap or a synonym.

#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace mcoo::query {

// Lower-case alphanumeric tokens with plural endings removed ("Fire
// Hydrants" -> {"fire", "hydrant"}).
std::vector<std::string> LabelTokens(std::string_view text);

// A token's singular form ("buses" -> "bus", "benches" -> "bench",
// "people" -> "person"); other tokens unchanged.
std::string Singular(std::string_view token);

// Similarity of a free-text query and a class label in [0, 1]:
// max over the query and its synonym expansions e of weight(e) * J(e, label),
// where J is the Jaccard overlap of the token sets and a synonym expansion
// weighs kSynonymWeight. 0 when nothing overlaps.
double LabelMatchScore(std::string_view query, std::string_view label);

// Sorted, unique LabelTokens of a label: the form LabelMatcher scores.
std::vector<std::string> LabelTokenSet(std::string_view label);

// A query prepared once (its tokens and synonym expansions) and scored
// against many labels: Score(LabelTokenSet(label)) equals
// LabelMatchScore(query, label), without re-tokenizing the query and
// re-reading the synonym table for every label.
class LabelMatcher {
 public:
  explicit LabelMatcher(std::string_view query);
  double Score(const std::vector<std::string>& label_token_set) const;

 private:
  // (weight, sorted unique tokens) of the query and of each expansion.
  std::vector<std::pair<double, std::vector<std::string>>> alternatives_;
};

// Weight of a match that comes through the synonym table instead of the
// query's own words.
constexpr double kSynonymWeight = 0.9;

// The labels the synonym table expands `query` to (for explanations and
// tests), normalized to singular tokens joined by spaces.
std::vector<std::string> SynonymExpansions(std::string_view query);

}  // namespace mcoo::query
