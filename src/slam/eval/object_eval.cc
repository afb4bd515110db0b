#include "slam/eval/object_eval.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iterator>
#include <limits>
#include <set>
#include <sstream>
#include <tuple>
#include <utility>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "graph/util/error.h"
#include "graph/util/string_util.h"
#include "slam/objects/ellipsoid.h"
#include "slam/objects/ellipsoid_estimation.h"
#include "slam/objects/hungarian.h"
#include "slam/objects/object_embedding.h"
#include "slam/sequence/perception.h"
#include "slam/sequence/sequence.h"

namespace mcoo {
namespace {

using Json = nlohmann::json;

std::string FormatNumber(double value) {
  std::ostringstream text;
  text << value;
  return text.str();
}

// Labels compare case-insensitively without surrounding blanks.
std::string NormalizeLabel(const std::string& label) { return ToLower(Trim(label)); }

double Pairs(double n) { return n * (n - 1.0) / 2.0; }

// Minimal JSON readers with "<source>: <path>: <problem>" errors.
class GtReader {
 public:
  explicit GtReader(std::string source) : source_(std::move(source)) {}

  [[noreturn]] void Fail(const std::string& path, const std::string& problem) const {
    ThrowInputError(source_, path.empty() ? problem : path + ": " + problem);
  }
  const Json& Require(const Json& object, const std::string& key, const std::string& path) const {
    const auto it = object.find(key);
    if (it == object.end() || it->is_null()) Fail(path + "." + key, "missing required field");
    return *it;
  }
  double Number(const Json& value, const std::string& path) const {
    if (!value.is_number()) Fail(path, "expected a number");
    const double number = value.get<double>();
    if (!std::isfinite(number)) Fail(path, "not a finite number");
    return number;
  }
  Eigen::VectorXd Numbers(const Json& value, size_t count, const std::string& path) const {
    if (!value.is_array() || value.size() != count) {
      Fail(path, "expected an array of " + std::to_string(count) + " numbers");
    }
    Eigen::VectorXd numbers(static_cast<Eigen::Index>(count));
    for (size_t i = 0; i < count; ++i) {
      numbers(static_cast<Eigen::Index>(i)) =
          Number(value[i], path + "[" + std::to_string(i) + "]");
    }
    return numbers;
  }
  int64_t Int(const Json& value, const std::string& path) const {
    if (!value.is_number_integer()) Fail(path, "expected an integer");
    return value.get<int64_t>();
  }

 private:
  std::string source_;
};

std::string SessionList(const SceneGraph& graph) {
  std::string list;
  for (const NodeId id : graph.NodesOfType(NodeType::kSession)) {
    if (!list.empty()) list += ", ";
    list += graph.GetNode(id).As<SessionAttributes>().name + " (" + std::to_string(id) + ")";
  }
  return list.empty() ? "none" : list;
}

}  // namespace

void ObjectEvalOptions::Check() const {
  if (!(std::isfinite(max_centre_distance_m) && max_centre_distance_m > 0.0)) {
    ThrowInputError("max_centre_distance_m", "must be a finite number of metres > 0, got " +
                                                 FormatNumber(max_centre_distance_m));
  }
  if (iou_samples < 16 || iou_samples > 10'000'000) {
    ThrowInputError("iou_samples", "must be in [16, 10000000], got " + std::to_string(iou_samples));
  }
  if (min_visible_frames < 1) {
    ThrowInputError("min_visible_frames",
                    "must be at least 1, got " + std::to_string(min_visible_frames));
  }
  const std::string bins = RangeBinsProblem(range_bins_m);
  if (!bins.empty()) ThrowInputError("range_bins_m", bins);
}

std::string RangeBinsProblem(const std::vector<double>& edges) {
  if (edges.size() > 1000) return "at most 1000 edges, got " + std::to_string(edges.size());
  for (size_t k = 0; k < edges.size(); ++k) {
    if (!(std::isfinite(edges[k]) && edges[k] > 0.0)) {
      return "edge " + std::to_string(k + 1) + " must be a finite number > 0, got " +
             FormatNumber(edges[k]);
    }
    if (k > 0 && !(edges[k] > edges[k - 1])) {
      return "edges must increase: edge " + std::to_string(k + 1) + " (" + FormatNumber(edges[k]) +
             ") after " + FormatNumber(edges[k - 1]);
    }
  }
  return "";
}

const char* MissCauseName(MissCause cause) {
  switch (cause) {
    case MissCause::kUnmapped:
      return "unmapped";
    case MissCause::kMerged:
      return "merged";
    case MissCause::kMisplaced:
      return "misplaced";
    case MissCause::kMislabelled:
      return "mislabelled";
  }
  return "unmapped";
}

const char* FalseCauseName(FalseCause cause) {
  switch (cause) {
    case FalseCause::kPiece:
      return "piece";
    case FalseCause::kMisplaced:
      return "misplaced";
    case FalseCause::kMislabelled:
      return "mislabelled";
    case FalseCause::kFalseDetections:
      return "false detections";
  }
  return "false detections";
}

Json RatioStats::ToJson() const {
  return {{"median", median}, {"mean", mean}, {"min", min}, {"max", max}, {"count", count}};
}

RatioStats ComputeRatioStats(std::vector<double> values) {
  RatioStats stats;
  stats.count = values.size();
  if (values.empty()) return stats;
  std::sort(values.begin(), values.end());
  const size_t n = values.size();
  stats.median = n % 2 == 1 ? values[n / 2] : 0.5 * (values[n / 2 - 1] + values[n / 2]);
  double sum = 0.0;
  for (const double v : values) sum += v;
  stats.mean = sum / static_cast<double>(n);
  stats.min = values.front();
  stats.max = values.back();
  return stats;
}

Json AssociationEvaluation::ToJson() const {
  return {{"frames", frames},
          {"detections", detections},
          {"true_detections", true_detections},
          {"assigned_detections", assigned_detections},
          {"observations", observations},
          {"unresolved_observations", unresolved_observations},
          {"pairs_same_object", pairs_same_object},
          {"pairs_same_instance", pairs_same_instance},
          {"pairs_both", pairs_both},
          {"precision", precision},
          {"recall", recall},
          {"f1", f1}};
}

namespace {

// Ranks with ties sharing their mean rank.
std::vector<double> Ranks(const std::vector<double>& values) {
  std::vector<size_t> order(values.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return values[a] < values[b]; });
  std::vector<double> ranks(values.size());
  for (size_t i = 0; i < order.size();) {
    size_t j = i;
    while (j + 1 < order.size() && values[order[j + 1]] == values[order[i]]) ++j;
    for (size_t k = i; k <= j; ++k) ranks[order[k]] = 0.5 * static_cast<double>(i + j);
    i = j + 1;
  }
  return ranks;
}

// Pearson correlation of the ranks; 0 when either list is constant.
double SpearmanCorrelation(const std::vector<double>& a, const std::vector<double>& b) {
  const std::vector<double> ra = Ranks(a);
  const std::vector<double> rb = Ranks(b);
  const double n = static_cast<double>(a.size());
  double ma = 0.0, mb = 0.0;
  for (size_t i = 0; i < a.size(); ++i) {
    ma += ra[i] / n;
    mb += rb[i] / n;
  }
  double sab = 0.0, saa = 0.0, sbb = 0.0;
  for (size_t i = 0; i < a.size(); ++i) {
    sab += (ra[i] - ma) * (rb[i] - mb);
    saa += (ra[i] - ma) * (ra[i] - ma);
    sbb += (rb[i] - mb) * (rb[i] - mb);
  }
  return saa > 0.0 && sbb > 0.0 ? sab / std::sqrt(saa * sbb) : 0.0;
}

std::optional<UncertaintyEvaluation> EvaluateUncertainty(
    const ObjectEvaluation& result, const std::vector<GroundTruthObject>& gt,
    const std::vector<EstimatedObject>& estimates) {
  UncertaintyEvaluation u;
  std::vector<double> sigmas, errors, normalized;
  for (const ObjectMatch& m : result.matches) {
    const std::optional<Eigen::Matrix3d>& s = estimates[m.est_index].centre_covariance;
    if (!s || !s->allFinite()) continue;
    const Eigen::Vector3d e =
        estimates[m.est_index].ellipsoid.center - gt[m.gt_index].ellipsoid.center;
    sigmas.push_back(objects::LargestSigma(*s));
    errors.push_back(m.centre_error_m);
    normalized.push_back(std::sqrt(std::max(0.0, e.dot(s->ldlt().solve(e)))));
  }
  if (normalized.empty()) return std::nullopt;
  u.matched_objects = normalized.size();
  u.normalized_error_median = ComputeErrorStats(normalized).median;
  u.within_3_sigma = static_cast<double>(std::count_if(normalized.begin(), normalized.end(),
                                                       [](double x) { return x <= 3.0; })) /
                     static_cast<double>(normalized.size());
  std::set<size_t> misplaced;
  for (const MissedObject& m : result.missed_visible) {
    if (m.cause != MissCause::kMisplaced || !m.est_index) continue;
    const std::optional<Eigen::Matrix3d>& s = estimates[*m.est_index].centre_covariance;
    if (!s || !s->allFinite() || !misplaced.insert(*m.est_index).second) continue;
    sigmas.push_back(objects::LargestSigma(*s));
    errors.push_back(m.distance_m);
  }
  u.ranked_objects = sigmas.size();
  if (sigmas.size() >= 3) u.rank_correlation = SpearmanCorrelation(sigmas, errors);
  return u;
}

// The embedding figures over the matched pairs whose both sides carry one
// of one dimension (objects_gt.json gives every true embedding one).
std::optional<EmbeddingEvaluation> EvaluateEmbeddings(
    const ObjectEvaluation& result, const std::vector<GroundTruthObject>& gt,
    const std::vector<EstimatedObject>& estimates) {
  std::vector<size_t> candidates;  // ground-truth objects with an embedding
  for (size_t i = 0; i < gt.size(); ++i) {
    if (!gt[i].embedding.empty()) candidates.push_back(i);
  }
  std::vector<double> cosines;
  size_t own = 0;
  size_t same_class = 0;
  for (const ObjectMatch& match : result.matches) {
    const std::vector<float>& estimate = estimates[match.est_index].embedding;
    const GroundTruthObject& truth = gt[match.gt_index];
    if (estimate.empty() || estimate.size() != truth.embedding.size()) continue;
    cosines.push_back(objects::EmbeddingCosine(estimate, truth.embedding));
    double best = -2.0;
    size_t nearest = match.gt_index;
    for (const size_t i : candidates) {
      const double cosine = objects::EmbeddingCosine(estimate, gt[i].embedding);
      if (cosine > best) {
        best = cosine;
        nearest = i;
      }
    }
    own += nearest == match.gt_index ? 1 : 0;
    same_class += gt[nearest].class_name == truth.class_name ? 1 : 0;
  }
  if (cosines.empty()) return std::nullopt;
  EmbeddingEvaluation evaluation;
  evaluation.matched_objects = cosines.size();
  evaluation.nearest_is_own = static_cast<double>(own) / static_cast<double>(cosines.size());
  evaluation.nearest_has_class =
      static_cast<double>(same_class) / static_cast<double>(cosines.size());
  evaluation.gt_with_embedding = candidates.size();
  evaluation.cosine = ComputeRatioStats(std::move(cosines));
  return evaluation;
}

}  // namespace

Json EmbeddingEvaluation::ToJson() const {
  return {{"matched_objects", matched_objects},
          {"cosine", cosine.ToJson()},
          {"nearest_is_own", nearest_is_own},
          {"nearest_has_class", nearest_has_class},
          {"gt_with_embedding", gt_with_embedding}};
}

Json UncertaintyEvaluation::ToJson() const {
  return {{"rank_correlation", rank_correlation ? Json(*rank_correlation) : Json(nullptr)},
          {"ranked_objects", ranked_objects},
          {"matched_objects", matched_objects},
          {"normalized_error_median", normalized_error_median},
          {"within_3_sigma", within_3_sigma}};
}

ObjectEvaluation EvaluateObjects(const std::vector<GroundTruthObject>& gt,
                                 const std::vector<EstimatedObject>& estimates,
                                 const ObjectEvalOptions& options,
                                 const std::vector<DetectionTruth>* detections,
                                 const std::vector<Eigen::Vector3d>* drive_positions) {
  options.Check();
  ObjectEvaluation result;
  result.options = options;
  result.gt_objects = gt.size();
  result.estimated_objects = estimates.size();
  const double gate = options.max_centre_distance_m;

  std::vector<std::string> gt_class(gt.size());
  std::vector<std::string> est_class(estimates.size());
  for (size_t i = 0; i < gt.size(); ++i) gt_class[i] = NormalizeLabel(gt[i].class_name);
  for (size_t j = 0; j < estimates.size(); ++j) est_class[j] = NormalizeLabel(estimates[j].label);
  const auto compatible = [&](size_t i, size_t j) {
    return !options.match_classes || gt_class[i] == est_class[j];
  };
  const auto distance = [&](size_t i, size_t j) {
    return (gt[i].ellipsoid.center - estimates[j].ellipsoid.center).norm();
  };

  // One Hungarian problem per class (one overall without class matching).
  // Pairs outside the gate cost more than all gated pairs together, so the
  // assignment first maximizes the number of gated matches, then minimizes
  // their total distance; assigned pairs outside the gate are dropped.
  std::map<std::string, std::pair<std::vector<size_t>, std::vector<size_t>>> groups;
  for (size_t i = 0; i < gt.size(); ++i) {
    groups[options.match_classes ? gt_class[i] : std::string()].first.push_back(i);
  }
  for (size_t j = 0; j < estimates.size(); ++j) {
    groups[options.match_classes ? est_class[j] : std::string()].second.push_back(j);
  }
  std::vector<int> match_of_gt(gt.size(), -1);
  std::vector<int> match_of_est(estimates.size(), -1);
  for (const auto& [name, members] : groups) {
    const auto& [rows, cols] = members;
    if (rows.empty() || cols.empty()) continue;
    const double far = gate * static_cast<double>(rows.size() + cols.size() + 1) * 10.0;
    Eigen::MatrixXd cost(static_cast<Eigen::Index>(rows.size()),
                         static_cast<Eigen::Index>(cols.size()));
    for (size_t r = 0; r < rows.size(); ++r) {
      for (size_t c = 0; c < cols.size(); ++c) {
        const double d = distance(rows[r], cols[c]);
        cost(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) = d <= gate ? d : far;
      }
    }
    const std::vector<int> assignment = objects::SolveAssignment(cost);
    for (size_t r = 0; r < rows.size(); ++r) {
      if (assignment[r] < 0) continue;
      const size_t j = cols[static_cast<size_t>(assignment[r])];
      if (distance(rows[r], j) > gate) continue;
      match_of_gt[rows[r]] = static_cast<int>(j);
      match_of_est[j] = static_cast<int>(rows[r]);
    }
  }

  std::vector<double> centre_errors;
  std::vector<double> ious;
  for (size_t i = 0; i < gt.size(); ++i) {
    if (match_of_gt[i] < 0) {
      result.missed_gt.push_back(i);
      continue;
    }
    const size_t j = static_cast<size_t>(match_of_gt[i]);
    ObjectMatch match;
    match.gt_index = i;
    match.est_index = j;
    match.centre_error_m = distance(i, j);
    match.iou = objects::EllipsoidIoU(gt[i].ellipsoid, estimates[j].ellipsoid, options.iou_samples);
    centre_errors.push_back(match.centre_error_m);
    ious.push_back(match.iou);
    result.matches.push_back(match);
  }
  // Duplicates: an unmatched estimate within the gate of a matched
  // ground-truth object it could have matched (same class when matching by
  // class) - a second copy of an object the map already has.
  std::vector<bool> is_duplicate(estimates.size(), false);
  for (size_t j = 0; j < estimates.size(); ++j) {
    if (match_of_est[j] >= 0) continue;
    for (size_t i = 0; i < gt.size() && !is_duplicate[j]; ++i) {
      if (match_of_gt[i] >= 0 && compatible(i, j) && distance(i, j) <= gate) {
        is_duplicate[j] = true;
      }
    }
    (is_duplicate[j] ? result.duplicate_estimates : result.false_estimates).push_back(j);
  }
  result.precision = estimates.empty() ? 0.0
                                       : static_cast<double>(result.matches.size()) /
                                             static_cast<double>(estimates.size());
  result.recall = gt.empty()
                      ? 0.0
                      : static_cast<double>(result.matches.size()) / static_cast<double>(gt.size());
  result.centre_error_m = ComputeErrorStats(centre_errors);
  result.iou = ComputeRatioStats(ious);

  // Visibility and association over the observed frames.
  std::vector<bool> visible(gt.size(), false);
  if (detections != nullptr) {
    const std::set<int64_t> observed = ObservedTimestamps(estimates);
    std::map<DetectionKey, const DetectionTruth*> by_key;
    std::set<int64_t> frames;
    for (const DetectionTruth& detection : *detections) {
      if (observed.count(detection.key.timestamp_ns) == 0) continue;
      by_key[detection.key] = &detection;
      frames.insert(detection.key.timestamp_ns);
    }
    std::map<int64_t, size_t> gt_index_of_instance;
    for (size_t i = 0; i < gt.size(); ++i) gt_index_of_instance[gt[i].instance_id] = i;

    std::vector<std::set<int64_t>> frames_of_gt(gt.size());
    // Per ground-truth object: its true detections, and which estimates hold them.
    std::vector<size_t> detections_of_gt(gt.size(), 0);
    std::vector<std::map<size_t, size_t>> holders(gt.size());  // estimate -> detections held
    // Per estimate: ground-truth object -> its detections held.
    std::vector<std::map<size_t, size_t>> held_of_estimate(estimates.size());
    // The index in `counts` holding the most detections, the nearest (by
    // `distance_to`) on ties; none when `counts` is empty.
    const auto most_held = [](const std::map<size_t, size_t>& counts, const auto& distance_to) {
      std::optional<size_t> best;
      size_t most = 0;
      for (const auto& [index, count] : counts) {
        if (count > most || (count == most && distance_to(index) < distance_to(*best))) {
          most = count;
          best = index;
        }
      }
      return std::make_pair(best, most);
    };
    AssociationEvaluation association;
    association.frames = observed.size();
    association.detections = by_key.size();
    // The estimate holding each detection; the first one wins if several
    // claim it (a map should never do that).
    std::map<DetectionKey, size_t> owner;
    for (size_t j = 0; j < estimates.size(); ++j) {
      for (const DetectionKey& key : estimates[j].observations) {
        ++association.observations;
        if (by_key.count(key) == 0) {
          ++association.unresolved_observations;
          continue;
        }
        owner.emplace(key, j);
      }
    }
    std::map<int64_t, double> per_instance;
    std::map<size_t, double> per_object;
    std::map<std::pair<size_t, int64_t>, double> per_both;
    // Per estimate: the false detections it holds.
    std::vector<size_t> false_held(estimates.size(), 0);
    for (const auto& [key, detection] : by_key) {
      if (!detection->instance_id) {
        const auto held = owner.find(key);
        if (held != owner.end()) ++false_held[held->second];
        continue;
      }
      const int64_t instance = *detection->instance_id;
      ++association.true_detections;
      ++per_instance[instance];
      const auto found = gt_index_of_instance.find(instance);
      const bool known = found != gt_index_of_instance.end();
      if (known) {
        frames_of_gt[found->second].insert(key.timestamp_ns);
        ++detections_of_gt[found->second];
      }
      const auto held = owner.find(key);
      if (held == owner.end()) continue;  // a singleton: no pairs
      if (known) {
        ++holders[found->second][held->second];
        ++held_of_estimate[held->second][found->second];
      }
      ++association.assigned_detections;
      ++per_object[held->second];
      ++per_both[{held->second, instance}];
    }
    for (const auto& [instance, n] : per_instance) association.pairs_same_instance += Pairs(n);
    for (const auto& [object, n] : per_object) association.pairs_same_object += Pairs(n);
    for (const auto& [pair, n] : per_both) association.pairs_both += Pairs(n);
    association.precision = association.pairs_same_object > 0.0
                                ? association.pairs_both / association.pairs_same_object
                                : 0.0;
    association.recall = association.pairs_same_instance > 0.0
                             ? association.pairs_both / association.pairs_same_instance
                             : 0.0;
    const double sum = association.precision + association.recall;
    association.f1 = sum > 0.0 ? 2.0 * association.precision * association.recall / sum : 0.0;
    result.association = association;

    for (size_t i = 0; i < gt.size(); ++i) {
      visible[i] = frames_of_gt[i].size() >= static_cast<size_t>(options.min_visible_frames);
    }
    size_t visible_count = 0;
    size_t matched_visible = 0;
    for (size_t i = 0; i < gt.size(); ++i) {
      if (!visible[i]) continue;
      ++visible_count;
      if (match_of_gt[i] >= 0) ++matched_visible;
    }
    result.visible_gt = visible_count;
    result.matched_visible_gt = matched_visible;
    for (const int min_frames : kMinFramesSteps) {
      FramesBin bin;
      bin.min_frames = min_frames;
      for (size_t i = 0; i < gt.size(); ++i) {
        if (frames_of_gt[i].size() < static_cast<size_t>(min_frames)) continue;
        ++bin.gt_objects;
        if (match_of_gt[i] >= 0) ++bin.matched;
      }
      if (bin.gt_objects > 0) {
        bin.recall = static_cast<double>(bin.matched) / static_cast<double>(bin.gt_objects);
      }
      result.by_min_frames.push_back(bin);
    }
    // The missed ones, by who holds their detections.
    for (size_t i = 0; i < gt.size(); ++i) {
      if (!visible[i] || match_of_gt[i] >= 0) continue;
      MissedObject missed;
      missed.gt_index = i;
      missed.frames = frames_of_gt[i].size();
      missed.detections = detections_of_gt[i];
      std::tie(missed.est_index, missed.held) =
          most_held(holders[i], [&](size_t j) { return distance(i, j); });
      if (missed.est_index) {
        const size_t j = *missed.est_index;
        missed.distance_m = distance(i, j);
        // Another object's: matched to one, or holding at least as many of
        // one's detections.
        bool others = match_of_est[j] >= 0;
        for (const auto& [k, count] : held_of_estimate[j]) others |= k != i && count >= missed.held;
        missed.cause = others                                           ? MissCause::kMerged
                       : !compatible(i, j) && missed.distance_m <= gate ? MissCause::kMislabelled
                                                                        : MissCause::kMisplaced;
      }
      result.missed_visible.push_back(missed);
    }
    // The false positives, by whose detections they hold.
    for (const size_t j : result.false_estimates) {
      FalseEstimate entry;
      entry.est_index = j;
      entry.false_detections = false_held[j];
      std::tie(entry.gt_index, entry.held) =
          most_held(held_of_estimate[j], [&](size_t i) { return distance(i, j); });
      if (entry.gt_index) {
        const size_t i = *entry.gt_index;
        entry.distance_m = distance(i, j);
        entry.cause = match_of_gt[i] >= 0                             ? FalseCause::kPiece
                      : !compatible(i, j) && entry.distance_m <= gate ? FalseCause::kMislabelled
                                                                      : FalseCause::kMisplaced;
      }
      result.false_positives.push_back(entry);
    }
    result.recall_visible = visible_count > 0 ? static_cast<double>(matched_visible) /
                                                    static_cast<double>(visible_count)
                                              : 0.0;
  }

  // Per class: ground truth by class, estimates by label.
  std::map<std::string, ClassEvaluation> classes;
  std::map<std::string, std::vector<double>> class_errors;
  std::map<std::string, std::vector<double>> class_ious;
  for (size_t i = 0; i < gt.size(); ++i) {
    ClassEvaluation& c = classes[gt_class[i]];
    ++c.gt_objects;
    if (detections != nullptr) {
      c.visible_gt = c.visible_gt.value_or(0) + (visible[i] ? 1 : 0);
      c.matched_visible_gt =
          c.matched_visible_gt.value_or(0) + (visible[i] && match_of_gt[i] >= 0 ? 1 : 0);
    }
  }
  for (size_t j = 0; j < estimates.size(); ++j) {
    ClassEvaluation& c = classes[est_class[j]];
    ++c.estimated_objects;
    if (match_of_est[j] >= 0) ++c.matched_estimates;
    if (is_duplicate[j]) ++c.duplicates;
  }
  for (const ObjectMatch& match : result.matches) {
    const std::string& name = gt_class[match.gt_index];
    ++classes[name].matched_gt;
    class_errors[name].push_back(match.centre_error_m);
    class_ious[name].push_back(match.iou);
  }
  for (auto& [name, c] : classes) {
    c.name = name;
    if (detections != nullptr && !c.visible_gt) {
      c.visible_gt = 0;
      c.matched_visible_gt = 0;
    }
    c.precision = c.estimated_objects > 0 ? static_cast<double>(c.matched_estimates) /
                                                static_cast<double>(c.estimated_objects)
                                          : 0.0;
    c.recall = c.gt_objects > 0
                   ? static_cast<double>(c.matched_gt) / static_cast<double>(c.gt_objects)
                   : 0.0;
    c.centre_error_m = ComputeErrorStats(class_errors[name]);
    c.iou = ComputeRatioStats(class_ious[name]);
    result.classes.push_back(c);
  }

  // By range: each object's closest approach to the drive (its finite
  // positions), O(objects x positions); a distance on an edge falls in the
  // bin above it.
  std::vector<Eigen::Vector3d> drive;
  if (drive_positions != nullptr) {
    for (const Eigen::Vector3d& p : *drive_positions) {
      if (p.allFinite()) drive.push_back(p);
    }
  }
  if (!drive.empty()) {
    const std::vector<double>& edges = options.range_bins_m;
    result.by_range.resize(edges.size() + 1);
    for (size_t k = 0; k < result.by_range.size(); ++k) {
      RangeBin& bin = result.by_range[k];
      bin.from_m = k == 0 ? 0.0 : edges[k - 1];
      if (k < edges.size()) bin.to_m = edges[k];
      if (detections != nullptr) bin.visible_gt = bin.matched_visible_gt = 0;
    }
    std::vector<double> closest_of_gt(gt.size(), std::numeric_limits<double>::infinity());
    for (size_t i = 0; i < gt.size(); ++i) {
      double& closest = closest_of_gt[i];
      for (const Eigen::Vector3d& p : drive) {
        closest = std::min(closest, (gt[i].ellipsoid.center - p).norm());
      }
      const size_t k = static_cast<size_t>(std::upper_bound(edges.begin(), edges.end(), closest) -
                                           edges.begin());
      RangeBin& bin = result.by_range[k];
      const bool matched = match_of_gt[i] >= 0;
      ++bin.gt_objects;
      if (matched) ++bin.matched;
      if (detections != nullptr && visible[i]) {
        ++*bin.visible_gt;
        if (matched) ++*bin.matched_visible_gt;
      }
    }
    for (MissedObject& missed : result.missed_visible) {
      missed.closest_approach_m = closest_of_gt[missed.gt_index];
    }
  }
  result.uncertainty = EvaluateUncertainty(result, gt, estimates);
  result.embeddings = EvaluateEmbeddings(result, gt, estimates);
  return result;
}

Json ObjectEvaluation::ToJson(const std::vector<GroundTruthObject>& gt,
                              const std::vector<EstimatedObject>& estimates) const {
  Json json;
  json["options"] = {{"max_distance_m", options.max_centre_distance_m},
                     {"match_classes", options.match_classes},
                     {"iou_samples", options.iou_samples},
                     {"min_visible_frames", options.min_visible_frames}};
  json["gt_objects"] = gt_objects;
  json["estimated_objects"] = estimated_objects;
  json["matched"] = matches.size();
  json["duplicates"] = duplicate_estimates.size();
  json["false_positives"] = false_estimates.size();
  json["missed"] = missed_gt.size();
  json["precision"] = precision;
  json["recall"] = recall;
  if (visible_gt) {
    json["visible"] = {
        {"gt_objects", *visible_gt}, {"matched", *matched_visible_gt}, {"recall", *recall_visible}};
    Json bins = Json::array();
    for (const FramesBin& bin : by_min_frames) {
      bins.push_back({{"min_frames", bin.min_frames},
                      {"gt_objects", bin.gt_objects},
                      {"matched", bin.matched},
                      {"recall", bin.recall ? Json(*bin.recall) : Json(nullptr)}});
    }
    json["visible"]["by_min_frames"] = std::move(bins);
  } else {
    json["visible"] = nullptr;
  }
  json["centre_error_m"] = centre_error_m.ToJson();
  json["iou"] = iou.ToJson();
  Json per_class = Json::array();
  for (const ClassEvaluation& c : classes) {
    Json entry = {{"class", c.name},
                  {"gt_objects", c.gt_objects},
                  {"estimated_objects", c.estimated_objects},
                  {"matched_gt", c.matched_gt},
                  {"matched_estimates", c.matched_estimates},
                  {"duplicates", c.duplicates},
                  {"precision", c.precision},
                  {"recall", c.recall},
                  {"centre_error_m", c.centre_error_m.ToJson()},
                  {"iou", c.iou.ToJson()}};
    if (c.visible_gt) {
      entry["visible_gt"] = *c.visible_gt;
      entry["matched_visible_gt"] = *c.matched_visible_gt;
    }
    per_class.push_back(std::move(entry));
  }
  json["classes"] = std::move(per_class);
  json["association"] = association ? association->ToJson() : Json(nullptr);
  json["uncertainty"] = uncertainty ? uncertainty->ToJson() : Json(nullptr);
  json["embeddings"] = embeddings ? embeddings->ToJson() : Json(nullptr);
  Json match_list = Json::array();
  for (const ObjectMatch& m : matches) {
    match_list.push_back({{"gt_id", gt[m.gt_index].instance_id},
                          {"class", gt[m.gt_index].class_name},
                          {"object_id", estimates[m.est_index].id},
                          {"label", estimates[m.est_index].label},
                          {"centre_error_m", m.centre_error_m},
                          {"iou", m.iou}});
    const std::optional<Eigen::Matrix3d>& covariance = estimates[m.est_index].centre_covariance;
    match_list.back()["centre_sigma_m"] =
        covariance ? Json(objects::LargestSigma(*covariance)) : Json(nullptr);
  }
  json["matches"] = std::move(match_list);
  const auto ids = [&](const std::vector<size_t>& indices) {
    Json list = Json::array();
    for (const size_t j : indices) list.push_back(estimates[j].id);
    return list;
  };
  json["duplicate_objects"] = ids(duplicate_estimates);
  json["false_positive_objects"] = ids(false_estimates);
  Json missed = Json::array();
  for (const size_t i : missed_gt) missed.push_back(gt[i].instance_id);
  json["missed_gt_ids"] = std::move(missed);
  if (visible_gt) {
    Json causes = {{"unmapped", 0}, {"merged", 0}, {"misplaced", 0}, {"mislabelled", 0}};
    Json list = Json::array();
    for (const MissedObject& m : missed_visible) {
      causes[MissCauseName(m.cause)] = causes[MissCauseName(m.cause)].get<int>() + 1;
      Json entry = {{"gt_id", gt[m.gt_index].instance_id},
                    {"class", gt[m.gt_index].class_name},
                    {"frames", m.frames},
                    {"detections", m.detections},
                    {"cause", MissCauseName(m.cause)},
                    {"closest_approach_m",
                     m.closest_approach_m ? Json(*m.closest_approach_m) : Json(nullptr)}};
      if (m.est_index) {
        entry["object_id"] = estimates[*m.est_index].id;
        entry["label"] = estimates[*m.est_index].label;
        entry["held_detections"] = m.held;
        entry["distance_m"] = m.distance_m;
      } else {
        entry["object_id"] = nullptr;
        entry["label"] = nullptr;
        entry["held_detections"] = 0;
        entry["distance_m"] = nullptr;
      }
      list.push_back(std::move(entry));
    }
    json["visible"]["missed_causes"] = std::move(causes);
    json["visible"]["missed"] = std::move(list);
    Json false_causes = {
        {"piece", 0}, {"misplaced", 0}, {"mislabelled", 0}, {"false detections", 0}};
    Json false_list = Json::array();
    for (const FalseEstimate& f : false_positives) {
      const char* name = FalseCauseName(f.cause);
      false_causes[name] = false_causes[name].get<int>() + 1;
      const EstimatedObject& estimate = estimates[f.est_index];
      Json entry = {{"object_id", estimate.id},
                    {"label", estimate.label},
                    {"observations", estimate.observations.size()},
                    {"false_detections", f.false_detections},
                    {"cause", name}};
      if (f.gt_index) {
        entry["gt_id"] = gt[*f.gt_index].instance_id;
        entry["class"] = gt[*f.gt_index].class_name;
        entry["held_detections"] = f.held;
        entry["distance_m"] = f.distance_m;
      } else {
        entry["gt_id"] = nullptr;
        entry["class"] = nullptr;
        entry["held_detections"] = 0;
        entry["distance_m"] = nullptr;
      }
      false_list.push_back(std::move(entry));
    }
    json["false_positive_causes"] = std::move(false_causes);
    json["false_positive_details"] = std::move(false_list);
  } else {
    json["false_positive_causes"] = nullptr;
    json["false_positive_details"] = nullptr;
  }
  if (by_range.empty()) {
    json["by_range"] = nullptr;
  } else {
    const auto ratio = [](size_t a, size_t b) {
      return b > 0 ? Json(static_cast<double>(a) / static_cast<double>(b)) : Json(nullptr);
    };
    Json bins = Json::array();
    for (const RangeBin& bin : by_range) {
      Json entry = {{"from_m", bin.from_m},
                    {"to_m", bin.to_m ? Json(*bin.to_m) : Json(nullptr)},
                    {"gt_objects", bin.gt_objects},
                    {"matched", bin.matched},
                    {"recall", ratio(bin.matched, bin.gt_objects)}};
      if (bin.visible_gt) {
        entry["visible_gt"] = *bin.visible_gt;
        entry["matched_visible_gt"] = *bin.matched_visible_gt;
        entry["recall_visible"] = ratio(*bin.matched_visible_gt, *bin.visible_gt);
      }
      bins.push_back(std::move(entry));
    }
    json["by_range"] = std::move(bins);
  }
  json["options"]["range_bins_m"] = options.range_bins_m;
  return json;
}

// --- Inputs ----------------------------------------------------------------

std::vector<GroundTruthObject> ParseObjectsGroundTruth(const std::string& json_text,
                                                       const std::string& source) {
  Json document;
  try {
    document = Json::parse(json_text);
  } catch (const Json::parse_error& error) {
    ThrowInputError(source, std::string("malformed JSON: ") + error.what());
  }
  const GtReader reader(source);
  if (!document.is_object()) reader.Fail("", "expected a JSON object with \"objects\"");
  const Json& list = reader.Require(document, "objects", "");
  if (!list.is_array()) reader.Fail("objects", "expected an array");
  std::vector<GroundTruthObject> objects;
  std::set<int64_t> ids;
  size_t embedding_dimension = 0;  // of the first object with an embedding
  std::string first_embedding;
  for (size_t k = 0; k < list.size(); ++k) {
    const std::string path = "objects[" + std::to_string(k) + "]";
    const Json& entry = list[k];
    if (!entry.is_object()) reader.Fail(path, "expected an object");
    GroundTruthObject object;
    object.instance_id = reader.Int(reader.Require(entry, "id", path), path + ".id");
    if (!ids.insert(object.instance_id).second) {
      reader.Fail(path + ".id", "repeated id " + std::to_string(object.instance_id));
    }
    const Json& name = reader.Require(entry, "class", path);
    if (!name.is_string() || Trim(name.get<std::string>()).empty()) {
      reader.Fail(path + ".class", "expected a non-empty string");
    }
    object.class_name = name.get<std::string>();
    object.ellipsoid.center =
        reader.Numbers(reader.Require(entry, "center", path), 3, path + ".center");
    object.ellipsoid.semi_axes =
        reader.Numbers(reader.Require(entry, "semi_axes", path), 3, path + ".semi_axes");
    // (No road-side object is 100 km across; larger values would overflow
    // the volumes of the IoU sampling.)
    constexpr double kMaxSemiAxisM = 1e5;
    if ((object.ellipsoid.semi_axes.array() <= 0.0).any() ||
        (object.ellipsoid.semi_axes.array() > kMaxSemiAxisM).any()) {
      reader.Fail(path + ".semi_axes", "every semi-axis must be > 0 and at most 1e5 m");
    }
    const auto rotation = entry.find("rotation");
    if (rotation != entry.end() && !rotation->is_null()) {
      const Eigen::VectorXd q = reader.Numbers(*rotation, 4, path + ".rotation");
      const Eigen::Quaterniond quaternion(q(3), q(0), q(1), q(2));
      if (std::abs(quaternion.norm() - 1.0) > 1e-3) {
        reader.Fail(path + ".rotation", "[qx, qy, qz, qw] must have unit norm, got norm " +
                                            FormatNumber(quaternion.norm()));
      }
      object.ellipsoid.rotation = quaternion.normalized();
    }
    const auto embedding = entry.find("embedding");
    if (embedding != entry.end() && !embedding->is_null()) {
      const std::string embedding_path = path + ".embedding";
      if (!embedding->is_array() || embedding->empty() || embedding->size() > 65536) {
        reader.Fail(embedding_path, "expected an array of 1 to 65536 numbers");
      }
      const Eigen::VectorXd values = reader.Numbers(*embedding, embedding->size(), embedding_path);
      if (embedding_dimension == 0) {
        embedding_dimension = static_cast<size_t>(values.size());
        first_embedding = embedding_path;
      } else if (embedding_dimension != static_cast<size_t>(values.size())) {
        reader.Fail(embedding_path, std::to_string(values.size()) + " values where " +
                                        first_embedding + " has " +
                                        std::to_string(embedding_dimension));
      }
      object.embedding.reserve(static_cast<size_t>(values.size()));
      for (Eigen::Index i = 0; i < values.size(); ++i) {
        object.embedding.push_back(static_cast<float>(values(i)));
      }
    }
    objects.push_back(std::move(object));
  }
  return objects;
}

std::vector<GroundTruthObject> ReadObjectsGroundTruth(const std::filesystem::path& path) {
  std::error_code error;
  if (!std::filesystem::is_regular_file(path, error)) {
    ThrowInputError(path.string(), "no such file");
  }
  std::ifstream file(path, std::ios::binary);
  if (!file) ThrowInputError(path.string(), "cannot be read");
  const std::string text((std::istreambuf_iterator<char>(file)), std::istreambuf_iterator<char>());
  return ParseObjectsGroundTruth(text, path.string());
}

std::optional<NodeId> FindSession(const SceneGraph& graph, const std::string& session,
                                  const std::string& what) {
  if (session.empty()) return std::nullopt;
  for (const NodeId id : graph.NodesOfType(NodeType::kSession)) {
    if (graph.GetNode(id).As<SessionAttributes>().name == session ||
        std::to_string(id) == session) {
      return id;
    }
  }
  ThrowInputError(what,
                  "no session '" + session + "' in the map (sessions: " + SessionList(graph) + ")");
}

namespace {

// metadata.centre_covariance: 3 rows of 3 finite numbers, symmetric (to
// 1e-9 relative) and positive definite.
Eigen::Matrix3d ParseCovariance(const Json& value, const std::string& source,
                                const std::string& where) {
  const std::string path = where + ": metadata.centre_covariance";
  const auto fail = [&](const std::string& what) { ThrowInputError(source, path + ": " + what); };
  if (!value.is_array() || value.size() != 3) fail("expected 3 rows of 3 numbers");
  Eigen::Matrix3d m;
  for (int r = 0; r < 3; ++r) {
    const Json& row = value[static_cast<size_t>(r)];
    if (!row.is_array() || row.size() != 3) fail("expected 3 rows of 3 numbers");
    for (int c = 0; c < 3; ++c) {
      const Json& x = row[static_cast<size_t>(c)];
      if (!x.is_number() || !std::isfinite(x.get<double>())) {
        fail("[" + std::to_string(r) + "][" + std::to_string(c) + "]: expected a finite number");
      }
      m(r, c) = x.get<double>();
    }
  }
  if (!((m - m.transpose()).cwiseAbs().maxCoeff() <= 1e-9 * m.cwiseAbs().maxCoeff())) {
    fail("not symmetric");
  }
  m = 0.5 * (m + m.transpose());
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(m);
  if (eigen.info() != Eigen::Success || !(eigen.eigenvalues().minCoeff() > 0.0)) {
    fail("not positive definite");
  }
  return m;
}

}  // namespace

std::vector<EstimatedObject> EstimatedObjectsFromGraph(const SceneGraph& graph,
                                                       std::optional<NodeId> session,
                                                       const std::string& source) {
  std::vector<EstimatedObject> objects;
  for (const NodeId id : graph.NodesOfType(NodeType::kObject)) {
    const Node& node = graph.GetNode(id);
    const ObjectAttributes& attributes = node.As<ObjectAttributes>();
    if (session && attributes.session != *session) continue;
    const std::string where = "object node " + std::to_string(id);
    EstimatedObject object;
    object.id = static_cast<int64_t>(id);
    object.label = attributes.label;
    object.ellipsoid.center = attributes.center;
    object.ellipsoid.rotation = attributes.rotation;
    object.ellipsoid.semi_axes = attributes.semi_axes;
    if (!object.ellipsoid.Valid()) {
      ThrowInputError(source, where +
                                  ": not a valid ellipsoid (non-finite values or a "
                                  "semi-axis <= 0)");
    }
    object.ellipsoid.rotation.normalize();
    object.embedding = node.embedding;
    if (node.metadata.is_object()) {
      const auto list = node.metadata.find("observations");
      if (list != node.metadata.end() && !list->is_null()) {
        if (!list->is_array())
          ThrowInputError(source, where +
                                      ": metadata.observations: "
                                      "expected an array");
        for (size_t k = 0; k < list->size(); ++k) {
          const Json& entry = (*list)[k];
          const std::string path = where + ": metadata.observations[" + std::to_string(k) + "]";
          const auto integer = [&](const char* key) -> int64_t {
            const auto it = entry.is_object() ? entry.find(key) : entry.end();
            if (!entry.is_object() || it == entry.end() || !it->is_number_integer()) {
              ThrowInputError(source, path + "." + key + ": expected an integer");
            }
            return it->get<int64_t>();
          };
          DetectionKey key;
          key.timestamp_ns = integer("timestamp_ns");
          key.camera = static_cast<int>(integer("camera"));
          key.detection = static_cast<int>(integer("detection"));
          object.observations.push_back(key);
        }
      }
      const auto covariance = node.metadata.find("centre_covariance");
      if (covariance != node.metadata.end() && !covariance->is_null()) {
        object.centre_covariance = ParseCovariance(*covariance, source, where);
      }
    }
    objects.push_back(std::move(object));
  }
  return objects;
}

Trajectory KeyframeTrajectoryOf(const SceneGraph& graph, std::optional<NodeId> session) {
  Trajectory trajectory;
  trajectory.source = "map keyframes";
  for (const NodeId id : graph.NodesOfType(NodeType::kKeyframe)) {
    const KeyframeAttributes& keyframe = graph.GetNode(id).As<KeyframeAttributes>();
    if (session && keyframe.session != *session) continue;
    trajectory.poses.push_back({keyframe.timestamp_ns, keyframe.map_from_body});
  }
  std::sort(
      trajectory.poses.begin(), trajectory.poses.end(),
      [](const StampedPose& a, const StampedPose& b) { return a.timestamp_ns < b.timestamp_ns; });
  return trajectory;
}

std::set<int64_t> ObservedTimestamps(const std::vector<EstimatedObject>& estimates) {
  std::set<int64_t> timestamps;
  for (const EstimatedObject& object : estimates) {
    for (const DetectionKey& key : object.observations) timestamps.insert(key.timestamp_ns);
  }
  return timestamps;
}

std::vector<DetectionTruth> ReadDetectionTruth(const std::filesystem::path& sequence_dir,
                                               const std::set<int64_t>& timestamps,
                                               DetectionTruthSummary* summary) {
  SequenceOptions sequence_options;
  sequence_options.read_perception = false;  // read below, only the frames asked for
  const std::unique_ptr<SequenceReader> reader = OpenSequence(sequence_dir, sequence_options);
  if (reader->perception_dir().empty()) {
    ThrowInputError(sequence_dir.string(), "has no perception/ folder");
  }
  DetectionTruthSummary counts;
  counts.frames_requested = timestamps.size();
  std::map<int64_t, int64_t> frame_at;
  for (size_t i = 0; i < reader->size(); ++i) {
    frame_at.emplace(reader->timestamp_ns(i), reader->frame_number(i));
  }
  std::vector<DetectionTruth> detections;
  for (const int64_t timestamp : timestamps) {
    const auto frame = frame_at.find(timestamp);
    if (frame == frame_at.end()) {
      ++counts.frames_not_listed;
      continue;
    }
    const std::optional<std::filesystem::path> path =
        FindPerceptionFile(reader->perception_dir(), frame->second);
    if (!path) {
      ++counts.frames_without_file;
      continue;
    }
    FramePerception perception = ReadPerceptionJson(*path);
    ResolvePerceptionCameras(&perception, reader->rig(), path->string());
    ++counts.frames_read;
    for (const CameraPerception& camera : perception.cameras) {
      for (size_t k = 0; k < camera.detections.size(); ++k) {
        const Detection& detection = camera.detections[k];
        DetectionTruth truth;
        truth.key = {timestamp, camera.camera_index, static_cast<int>(k)};
        truth.label = detection.label;
        if (detection.gt) truth.instance_id = detection.gt->instance_id;
        detections.push_back(std::move(truth));
      }
    }
  }
  if (summary != nullptr) *summary = counts;
  return detections;
}

ObjectMapAlignment AlignMapToGroundTruth(const Trajectory& map_keyframes, const Trajectory& gt,
                                         AlignmentMode mode, double max_dt_s) {
  ObjectMapAlignment alignment;
  alignment.mode = mode;
  if (mode == AlignmentMode::kNone) return alignment;
  if (map_keyframes.empty()) ThrowInputError("alignment", "the map has no keyframes to align");
  if (gt.empty()) ThrowInputError(gt.source, "has no poses");
  const Association association = AssociateTrajectories(gt, map_keyframes, max_dt_s);
  alignment.pairs = association.pairs.size();
  const size_t needed = mode == AlignmentMode::kSim3 ? 3 : 1;
  if (alignment.pairs < needed) {
    ThrowInputError(gt.source, std::to_string(alignment.pairs) +
                                   " keyframe(s) of the map are within " + FormatNumber(max_dt_s) +
                                   " s of a ground-truth pose; the alignment needs " +
                                   std::to_string(needed));
  }
  std::vector<Eigen::Vector3d> source;
  std::vector<Eigen::Vector3d> target;
  for (const AssociatedPair& pair : association.pairs) {
    const Rigid3d& map_pose = map_keyframes.poses[pair.est_index].world_from_body;
    const Rigid3d& gt_pose = gt.poses[pair.gt_index].world_from_body;
    source.push_back(map_pose.translation);
    target.push_back(gt_pose.translation);
    if (mode == AlignmentMode::kSe3) {
      for (int axis = 0; axis < 3; ++axis) {
        source.push_back(map_pose * Eigen::Vector3d::Unit(axis));
        target.push_back(gt_pose * Eigen::Vector3d::Unit(axis));
      }
    }
  }
  alignment.gt_from_map = UmeyamaAlignment(source, target, mode == AlignmentMode::kSim3);
  double sum_squares = 0.0;
  for (const AssociatedPair& pair : association.pairs) {
    const Eigen::Vector3d aligned =
        alignment.gt_from_map * map_keyframes.poses[pair.est_index].world_from_body.translation;
    sum_squares += (aligned - gt.poses[pair.gt_index].world_from_body.translation).squaredNorm();
  }
  alignment.position_rmse_m = std::sqrt(sum_squares / static_cast<double>(alignment.pairs));
  return alignment;
}

void TransformEstimates(const Sim3d& gt_from_map, std::vector<EstimatedObject>* estimates) {
  for (EstimatedObject& object : *estimates) {
    object.ellipsoid.center = gt_from_map * object.ellipsoid.center;
    object.ellipsoid.rotation = (gt_from_map.rotation * object.ellipsoid.rotation).normalized();
    object.ellipsoid.semi_axes *= gt_from_map.scale;
    if (object.centre_covariance) {
      const Eigen::Matrix3d r = gt_from_map.rotation.toRotationMatrix();
      object.centre_covariance =
          gt_from_map.scale * gt_from_map.scale * r * *object.centre_covariance * r.transpose();
    }
  }
}

}  // namespace mcoo
