#include "slam/eval/trajectory_eval.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <queue>
#include <sstream>
#include <stdexcept>
#include <tuple>

#include <Eigen/SVD>

#include "graph/util/error.h"
#include "graph/util/string_util.h"

namespace mcoo {
namespace {

constexpr double kRadiansToDegrees = 180.0 / 3.14159265358979323846;

// Relative size of the covariance's second singular value below which the
// source points count as collinear (the rotation about their line is free).
constexpr double kCollinearThreshold = 1e-10;

std::string FormatNumber(double value) {
  std::ostringstream text;
  text << value;
  return text.str();
}

TrajectorySummary Summarize(const Trajectory& trajectory) {
  TrajectorySummary summary;
  summary.source = trajectory.source;
  summary.format = trajectory.format;
  summary.poses = trajectory.size();
  summary.has_timestamps = trajectory.has_timestamps;
  return summary;
}

// Pairs (i, j) of indices into the association for relative errors.
using IndexPairs = std::vector<std::pair<size_t, size_t>>;

RpeResult ComputeRpe(const std::vector<Rigid3d>& gt, const std::vector<Rigid3d>& est,
                     const IndexPairs& pairs, double nominal_length_m) {
  std::vector<double> translation;
  std::vector<double> rotation;
  translation.reserve(pairs.size());
  rotation.reserve(pairs.size());
  for (const auto& [i, j] : pairs) {
    const Rigid3d gt_delta = gt[i].Inverse() * gt[j];
    const Rigid3d est_delta = est[i].Inverse() * est[j];
    const Rigid3d error = gt_delta.Inverse() * est_delta;
    translation.push_back(error.translation.norm());
    rotation.push_back(RotationAngle(error.rotation) * kRadiansToDegrees);
  }
  RpeResult result;
  if (nominal_length_m > 0.0 && !pairs.empty()) {
    double translation_ratio = 0.0;
    double rotation_ratio = 0.0;
    for (size_t k = 0; k < pairs.size(); ++k) {
      translation_ratio += translation[k] / nominal_length_m;
      rotation_ratio += rotation[k] / nominal_length_m;
    }
    result.translation_drift_percent = 100.0 * translation_ratio / pairs.size();
    result.rotation_drift_deg_per_m = rotation_ratio / pairs.size();
  }
  result.translation_m = ComputeErrorStats(std::move(translation));
  result.rotation_deg = ComputeErrorStats(std::move(rotation));
  return result;
}

nlohmann::json SummaryJson(const TrajectorySummary& summary) {
  return {{"source", summary.source},
          {"format", TrajectoryFormatName(summary.format)},
          {"poses", summary.poses},
          {"has_timestamps", summary.has_timestamps}};
}

nlohmann::json Vector3Json(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

}  // namespace

std::string AlignmentModeName(AlignmentMode mode) {
  switch (mode) {
    case AlignmentMode::kNone:
      return "none";
    case AlignmentMode::kSe3:
      return "se3";
    case AlignmentMode::kSim3:
      return "sim3";
  }
  return "unknown";
}

AlignmentMode ParseAlignmentMode(std::string_view name, const std::string& what) {
  const std::string lower = ToLower(Trim(name));
  for (AlignmentMode mode : {AlignmentMode::kNone, AlignmentMode::kSe3, AlignmentMode::kSim3}) {
    if (lower == AlignmentModeName(mode)) return mode;
  }
  ThrowInputError(what,
                  "unknown alignment '" + std::string(name) + "' (expected se3, sim3 or none)");
}

Association AssociateTrajectories(const Trajectory& gt, const Trajectory& est, double max_dt_s) {
  if (!(std::isfinite(max_dt_s) && max_dt_s > 0.0)) {
    ThrowInputError("max_dt",
                    "must be a finite number of seconds > 0, got " + FormatNumber(max_dt_s));
  }
  Association association;
  if (!gt.has_timestamps || !est.has_timestamps) {
    association.by_index = true;
    const size_t count = std::min(gt.size(), est.size());
    for (size_t i = 0; i < count; ++i) association.pairs.push_back({i, i, 0});
    return association;
  }
  // Clamped so that differences of valid timestamps cannot overflow.
  const TimestampNs max_dt_ns = static_cast<TimestampNs>(
      std::min(std::llround(max_dt_s * 1e9), std::numeric_limits<long long>::max() / 4));

  // Greedy matching by smallest |dt|. The closest remaining (gt, est) pair is
  // always adjacent in the merged time order of the remaining poses (any pose
  // between them would be closer to one of them), so it suffices to keep the
  // adjacent mixed pairs in a heap and relink neighbours after each match.
  struct Node {
    TimestampNs time;
    bool is_gt;
    size_t index;
  };
  std::vector<Node> nodes;
  nodes.reserve(gt.size() + est.size());
  for (size_t i = 0; i < gt.size(); ++i) nodes.push_back({gt.poses[i].timestamp_ns, true, i});
  for (size_t j = 0; j < est.size(); ++j) nodes.push_back({est.poses[j].timestamp_ns, false, j});
  std::stable_sort(nodes.begin(), nodes.end(),
                   [](const Node& a, const Node& b) { return a.time < b.time; });
  const size_t none = std::numeric_limits<size_t>::max();
  std::vector<size_t> previous(nodes.size());
  std::vector<size_t> next(nodes.size());
  std::vector<bool> alive(nodes.size(), true);
  for (size_t k = 0; k < nodes.size(); ++k) {
    previous[k] = k == 0 ? none : k - 1;
    next[k] = k + 1 == nodes.size() ? none : k + 1;
  }
  // (|dt|, gt index, est index, left node, right node): ties broken like
  // associate.py, which sorts (diff, gt time, est time).
  using Candidate = std::tuple<TimestampNs, size_t, size_t, size_t, size_t>;
  std::priority_queue<Candidate, std::vector<Candidate>, std::greater<Candidate>> heap;
  auto push = [&](size_t left, size_t right) {
    if (left == none || right == none || nodes[left].is_gt == nodes[right].is_gt) return;
    const TimestampNs gap = nodes[right].time - nodes[left].time;
    if (gap > max_dt_ns) return;
    const Node& g = nodes[left].is_gt ? nodes[left] : nodes[right];
    const Node& e = nodes[left].is_gt ? nodes[right] : nodes[left];
    heap.emplace(gap, g.index, e.index, left, right);
  };
  for (size_t k = 0; k + 1 < nodes.size(); ++k) push(k, k + 1);
  while (!heap.empty()) {
    const auto [gap, gt_index, est_index, left, right] = heap.top();
    heap.pop();
    if (!alive[left] || !alive[right]) continue;
    alive[left] = false;
    alive[right] = false;
    association.pairs.push_back(
        {gt_index, est_index, est.poses[est_index].timestamp_ns - gt.poses[gt_index].timestamp_ns});
    const size_t outer_left = previous[left];
    const size_t outer_right = next[right];
    if (outer_left != none) next[outer_left] = outer_right;
    if (outer_right != none) previous[outer_right] = outer_left;
    push(outer_left, outer_right);
  }
  std::sort(
      association.pairs.begin(), association.pairs.end(),
      [](const AssociatedPair& a, const AssociatedPair& b) { return a.gt_index < b.gt_index; });
  for (const AssociatedPair& pair : association.pairs) {
    association.max_abs_dt_s =
        std::max(association.max_abs_dt_s, std::abs(NsToSeconds(pair.dt_ns)));
  }
  return association;
}

Sim3d UmeyamaAlignment(const std::vector<Eigen::Vector3d>& source,
                       const std::vector<Eigen::Vector3d>& target, bool with_scale) {
  if (source.size() != target.size()) {
    throw std::invalid_argument("UmeyamaAlignment: source and target sizes differ");
  }
  const size_t n = source.size();
  if (n < 3) {
    ThrowInputError("alignment", "needs at least 3 associated poses, got " + std::to_string(n));
  }
  Eigen::Vector3d source_mean = Eigen::Vector3d::Zero();
  Eigen::Vector3d target_mean = Eigen::Vector3d::Zero();
  for (size_t k = 0; k < n; ++k) {
    source_mean += source[k];
    target_mean += target[k];
  }
  source_mean /= static_cast<double>(n);
  target_mean /= static_cast<double>(n);
  double source_variance = 0.0;
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  for (size_t k = 0; k < n; ++k) {
    const Eigen::Vector3d x = source[k] - source_mean;
    source_variance += x.squaredNorm();
    covariance += (target[k] - target_mean) * x.transpose();
  }
  source_variance /= static_cast<double>(n);
  covariance /= static_cast<double>(n);

  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(covariance,
                                              Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d singular = svd.singularValues();
  // Relative to the magnitude of the coordinates, so rounding noise of
  // coincident points far from the origin still counts as coincident.
  const double magnitude = 1.0 + source_mean.squaredNorm();
  if (source_variance <= 1e-24 * magnitude || singular(0) <= 1e-14 * source_variance) {
    ThrowInputError("alignment",
                    "is degenerate: the " + std::to_string(n) +
                        " associated positions (nearly) coincide, so no rotation can be fitted; "
                        "use --align none");
  }
  if (singular(1) <= kCollinearThreshold * singular(0)) {
    ThrowInputError("alignment",
                    "is degenerate: the " + std::to_string(n) +
                        " associated positions are (nearly) collinear, so the rotation about "
                        "their line is undetermined; use --align none or more varied motion");
  }
  Eigen::Matrix3d sign = Eigen::Matrix3d::Identity();
  if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0.0) sign(2, 2) = -1.0;
  const Eigen::Matrix3d rotation = svd.matrixU() * sign * svd.matrixV().transpose();

  Sim3d result;
  result.rotation = Eigen::Quaterniond(rotation).normalized();
  result.scale = with_scale ? (singular.asDiagonal() * sign).trace() / source_variance : 1.0;
  result.translation = target_mean - result.scale * (rotation * source_mean);
  return result;
}

nlohmann::json ErrorStats::ToJson(const std::string& count_key) const {
  return {{"rmse", rmse}, {"mean", mean}, {"median", median}, {"std", std_dev},
          {"min", min},   {"max", max},   {count_key, count}};
}

ErrorStats ComputeErrorStats(std::vector<double> values) {
  ErrorStats stats;
  stats.count = values.size();
  if (values.empty()) return stats;
  const double n = static_cast<double>(values.size());
  double sum = 0.0;
  double sum_squares = 0.0;
  for (double v : values) {
    sum += v;
    sum_squares += v * v;
  }
  stats.mean = sum / n;
  stats.rmse = std::sqrt(sum_squares / n);
  double deviation = 0.0;
  for (double v : values) deviation += (v - stats.mean) * (v - stats.mean);
  stats.std_dev = std::sqrt(deviation / n);
  std::sort(values.begin(), values.end());
  stats.min = values.front();
  stats.max = values.back();
  const size_t middle = values.size() / 2;
  stats.median =
      values.size() % 2 == 1 ? values[middle] : 0.5 * (values[middle - 1] + values[middle]);
  return stats;
}

void TrajectoryEvalOptions::Check() const {
  if (!(std::isfinite(max_dt_s) && max_dt_s > 0.0)) {
    ThrowInputError("max_dt_s",
                    "must be a finite number of seconds > 0, got " + FormatNumber(max_dt_s));
  }
  if (align_first_n != 0 && align_first_n < 3) {
    ThrowInputError("align_first_n",
                    "must be 0 (all poses) or at least 3, got " + std::to_string(align_first_n));
  }
  if (rpe_delta_frames < 1) {
    ThrowInputError("rpe_delta_frames",
                    "must be at least 1, got " + std::to_string(rpe_delta_frames));
  }
  if (!(std::isfinite(rpe_distance_m) && rpe_distance_m >= 0.0)) {
    ThrowInputError("rpe_distance_m", "must be a finite number of metres >= 0 (0: off), got " +
                                          FormatNumber(rpe_distance_m));
  }
}

std::optional<double> TrajectoryEvaluation::AtePercentOfPath() const {
  if (!(path_length_m > 0.0)) return std::nullopt;
  return 100.0 * ate.rmse / path_length_m;
}

TrajectoryEvaluation EvaluateTrajectory(const Trajectory& gt, const Trajectory& est,
                                        const TrajectoryEvalOptions& options) {
  options.Check();
  for (const Trajectory* trajectory : {&gt, &est}) {
    if (trajectory->empty()) ThrowInputError(trajectory->source, "has no poses");
  }
  TrajectoryEvaluation result;
  result.options = options;
  result.gt = Summarize(gt);
  result.est = Summarize(est);
  result.association = AssociateTrajectories(gt, est, options.max_dt_s);
  const std::vector<AssociatedPair>& pairs = result.association.pairs;
  const size_t n = pairs.size();

  if (n == 0) {
    std::ostringstream why;
    if (result.association.by_index) {
      why << "no poses to compare";
    } else {
      why << "no poses associated within max_dt " << options.max_dt_s << " s: " << gt.source
          << " spans [" << FormatNsAsSeconds(gt.poses.front().timestamp_ns) << ", "
          << FormatNsAsSeconds(gt.poses.back().timestamp_ns) << "] s, " << est.source << " spans ["
          << FormatNsAsSeconds(est.poses.front().timestamp_ns) << ", "
          << FormatNsAsSeconds(est.poses.back().timestamp_ns) << "] s (different clocks or units?)";
    }
    ThrowInputError("evaluation", why.str());
  }
  const size_t min_pairs = options.alignment == AlignmentMode::kNone ? 1 : 3;
  if (n < min_pairs) {
    ThrowInputError("evaluation", "only " + std::to_string(n) + " pose pair" + (n == 1 ? "" : "s") +
                                      " associated; " + AlignmentModeName(options.alignment) +
                                      " alignment needs at least 3 (raise --max-dt?)");
  }
  const size_t delta = static_cast<size_t>(options.rpe_delta_frames);
  if (n <= delta) {
    ThrowInputError("evaluation", "RPE with a delta of " + std::to_string(delta) +
                                      " frames needs more than " + std::to_string(delta) +
                                      " associated poses, got " + std::to_string(n));
  }

  std::vector<Rigid3d> gt_poses;
  std::vector<Rigid3d> est_poses;
  gt_poses.reserve(n);
  est_poses.reserve(n);
  for (const AssociatedPair& pair : pairs) {
    gt_poses.push_back(gt.poses[pair.gt_index].world_from_body);
    est_poses.push_back(est.poses[pair.est_index].world_from_body);
  }

  // Alignment.
  result.alignment = Sim3d();
  result.alignment_pairs = 0;
  if (options.alignment != AlignmentMode::kNone) {
    const size_t used =
        options.align_first_n == 0 ? n : std::min(n, static_cast<size_t>(options.align_first_n));
    std::vector<Eigen::Vector3d> source;
    std::vector<Eigen::Vector3d> target;
    for (size_t k = 0; k < used; ++k) {
      source.push_back(est_poses[k].translation);
      target.push_back(gt_poses[k].translation);
    }
    result.alignment = UmeyamaAlignment(source, target, options.alignment == AlignmentMode::kSim3);
    result.alignment_pairs = used;
  }
  for (Rigid3d& pose : est_poses) pose = result.alignment * pose;

  // ATE.
  result.ate_errors_m.reserve(n);
  for (size_t k = 0; k < n; ++k) {
    result.ate_errors_m.push_back((gt_poses[k].translation - est_poses[k].translation).norm());
  }
  result.ate = ComputeErrorStats(result.ate_errors_m);

  // Ground-truth path length along the associated poses.
  std::vector<double> distance(n, 0.0);
  for (size_t k = 1; k < n; ++k) {
    distance[k] = distance[k - 1] + (gt_poses[k].translation - gt_poses[k - 1].translation).norm();
  }
  result.path_length_m = distance.back();

  // RPE per frame.
  IndexPairs frame_pairs;
  for (size_t k = 0; k + delta < n; ++k) frame_pairs.emplace_back(k, k + delta);
  result.rpe_frames = ComputeRpe(gt_poses, est_poses, frame_pairs, 0.0);

  // RPE per distance.
  if (options.rpe_distance_m > 0.0) {
    IndexPairs distance_pairs;
    for (size_t i = 0; i < n; ++i) {
      const auto end = std::lower_bound(distance.begin() + static_cast<std::ptrdiff_t>(i),
                                        distance.end(), distance[i] + options.rpe_distance_m);
      if (end == distance.end()) break;
      distance_pairs.emplace_back(i, static_cast<size_t>(end - distance.begin()));
    }
    if (distance_pairs.empty()) {
      ThrowInputError("evaluation", "RPE over " + FormatNumber(options.rpe_distance_m) +
                                        " m needs a longer ground-truth path; the associated "
                                        "poses cover only " +
                                        FormatNumber(result.path_length_m) + " m");
    }
    result.rpe_distance = ComputeRpe(gt_poses, est_poses, distance_pairs, options.rpe_distance_m);
  }
  return result;
}

nlohmann::json TrajectoryEvaluation::ToJson() const {
  Eigen::Quaterniond q = alignment.rotation.normalized();
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();
  const Eigen::Matrix3d matrix = q.toRotationMatrix();
  nlohmann::json rotation_matrix = nlohmann::json::array();
  for (int r = 0; r < 3; ++r) rotation_matrix.push_back({matrix(r, 0), matrix(r, 1), matrix(r, 2)});

  nlohmann::json rpe;
  rpe["frames"] = {{"delta", options.rpe_delta_frames},
                   {"translation_m", rpe_frames.translation_m.ToJson()},
                   {"rotation_deg", rpe_frames.rotation_deg.ToJson()}};
  if (rpe_distance) {
    rpe["distance"] = {{"delta_m", options.rpe_distance_m},
                       {"translation_m", rpe_distance->translation_m.ToJson()},
                       {"rotation_deg", rpe_distance->rotation_deg.ToJson()},
                       {"translation_drift_percent", rpe_distance->translation_drift_percent},
                       {"rotation_drift_deg_per_m", rpe_distance->rotation_drift_deg_per_m}};
  } else {
    rpe["distance"] = nullptr;
  }

  const std::optional<double> ate_percent = AtePercentOfPath();
  return {
      {"gt", SummaryJson(gt)},
      {"est", SummaryJson(est)},
      {"association",
       {{"method", association.by_index ? "index" : "timestamp"},
        {"max_dt_s", options.max_dt_s},
        {"pairs", association.pairs.size()},
        {"max_abs_dt_s", association.max_abs_dt_s}}},
      {"alignment",
       {{"mode", AlignmentModeName(options.alignment)},
        {"rotation", {q.x(), q.y(), q.z(), q.w()}},
        {"rotation_matrix", rotation_matrix},
        {"translation", Vector3Json(alignment.translation)},
        {"scale", alignment.scale},
        {"pairs", alignment_pairs}}},
      {"ate", ate.ToJson("pairs")},
      {"rpe", rpe},
      {"path_length_m", path_length_m},
      {"ate_percent_of_path", ate_percent ? nlohmann::json(*ate_percent) : nlohmann::json(nullptr)},
  };
}

}  // namespace mcoo
