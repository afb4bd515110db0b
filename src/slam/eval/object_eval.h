#pragma once

// Evaluation of an object map against ground-truth objects (`mcoo eval
// objects`): one-to-one matching by class and centre distance, object
// precision and recall, centre error, 3-D IoU of matched ellipsoids,
// duplicates, a per-class breakdown and, when the perception carries
// ground-truth instance ids, pairwise association precision/recall/F1 over
// detections. docs/objects.md ("Evaluation") documents the metrics and JSON.

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "graph/geometry/rigid3.h"
#include "graph/scene/scene_graph.h"
#include "graph/trajectory/trajectory_io.h"
#include "slam/eval/trajectory_eval.h"
#include "slam/objects/ellipsoid.h"

namespace mcoo {

// One detection of a frame's perception: the frame's timestamp, the rig
// camera index and the index in that camera's detection list.
struct DetectionKey {
  int64_t timestamp_ns = 0;
  int camera = 0;
  int detection = 0;

  bool operator<(const DetectionKey& other) const {
    return std::tie(timestamp_ns, camera, detection) <
           std::tie(other.timestamp_ns, other.camera, other.detection);
  }
  bool operator==(const DetectionKey& other) const {
    return timestamp_ns == other.timestamp_ns && camera == other.camera &&
           detection == other.detection;
  }
};

// An object of the evaluated map.
struct EstimatedObject {
  int64_t id = 0;     // the map's node id (any unique id in tests)
  std::string label;  // class label
  objects::Ellipsoid ellipsoid;
  // The detections the object was made from (may be empty, e.g. a
  // ground-truth map); only the association metrics use them.
  std::vector<DetectionKey> observations;
  // The covariance (m^2, the estimate's frame) of the centre, when the map
  // has one (metadata.centre_covariance); only the uncertainty figures use it.
  std::optional<Eigen::Matrix3d> centre_covariance;
  // The node's embedding (empty when none); only the embedding figures use it.
  std::vector<float> embedding;
};

// A ground-truth object (objects_gt.json).
struct GroundTruthObject {
  int64_t instance_id = 0;  // the id detections carry in gt.instance_id
  std::string class_name;
  objects::Ellipsoid ellipsoid;
  // Its true embedding, when the ground truth gives one (optional
  // "embedding"; mcoo synth --detection-embeddings writes the instance
  // embedding its detections' vectors are drawn around).
  std::vector<float> embedding;
};

// One detection of the perception with its ground truth, when it has some.
struct DetectionTruth {
  DetectionKey key;
  std::string label;                   // the detector's label
  std::optional<int64_t> instance_id;  // gt.instance_id; none for false positives
};

struct ObjectEvalOptions {
  // Largest centre distance (metres) at which an estimate may match a
  // ground-truth object; also the radius of the duplicate test. > 0.
  double max_centre_distance_m = 2.0;
  // Match only an estimate whose label equals the ground-truth class
  // (case-insensitive, surrounding blanks ignored).
  bool match_classes = true;
  // Chords per ellipsoid for the 3-D IoU; in [16, 10^7].
  int iou_samples = 4096;
  // A ground-truth object counts as visible when detections show it in at
  // least this many observed frames; >= 1.
  int min_visible_frames = 1;
  // Upper edges (metres, increasing, > 0) of the distance bins of the recall
  // by range: an object's distance is its centre's closest approach to the
  // drive (the keyframe positions). Bins are [from, to): the default makes
  // 0-10, 10-20, 20-30, 30-50 and 50+ m, an object at exactly 10 m in 10-20.
  // Empty: one bin.
  std::vector<double> range_bins_m = {10.0, 20.0, 30.0, 50.0};

  // Throws InputError naming the violated field.
  void Check() const;
};

// What is wrong with `edges` as ObjectEvalOptions::range_bins_m (at most
// 1000, finite, > 0, increasing), or "" when nothing is.
std::string RangeBinsProblem(const std::vector<double>& edges);

// A matched (ground truth, estimate) pair.
struct ObjectMatch {
  size_t gt_index = 0;   // into the ground-truth list
  size_t est_index = 0;  // into the estimate list
  double centre_error_m = 0.0;
  double iou = 0.0;
};

// Summary statistics of a list of values in [0, 1] (IoU).
struct RatioStats {
  double median = 0.0;  // mean of the middle two for an even count
  double mean = 0.0;
  double min = 0.0;
  double max = 0.0;
  size_t count = 0;

  nlohmann::json ToJson() const;  // {"median", "mean", "min", "max", "count"}
};
RatioStats ComputeRatioStats(std::vector<double> values);

// The figures of one class (the ground-truth class; estimates count under
// their label).
struct ClassEvaluation {
  std::string name;
  size_t gt_objects = 0;
  size_t estimated_objects = 0;
  size_t matched_gt = 0;         // ground-truth objects of this class that matched
  size_t matched_estimates = 0;  // estimates with this label that matched
  size_t duplicates = 0;         // estimates with this label that are duplicates
  std::optional<size_t> visible_gt;
  std::optional<size_t> matched_visible_gt;
  double precision = 0.0;  // matched_estimates / estimated_objects (0 when none)
  double recall = 0.0;     // matched_gt / gt_objects (0 when none)
  ErrorStats centre_error_m;
  RatioStats iou;
};

// Pairwise association metrics over the true detections (those with a
// ground-truth instance id) of the frames the map observed: a pair of
// detections is "same object" when one estimate holds both, "same instance"
// when they share the ground-truth id.
struct AssociationEvaluation {
  size_t frames = 0;                   // observed frames (timestamps in the observation lists)
  size_t detections = 0;               // detections of those frames
  size_t true_detections = 0;          // ... with a ground-truth instance id
  size_t assigned_detections = 0;      // true detections some estimate holds (others: singletons)
  size_t observations = 0;             // observation entries of the estimates
  size_t unresolved_observations = 0;  // entries naming no detection of the perception
  double pairs_same_object = 0.0;
  double pairs_same_instance = 0.0;
  double pairs_both = 0.0;
  double precision = 0.0;  // pairs_both / pairs_same_object (0 when none)
  double recall = 0.0;     // pairs_both / pairs_same_instance (0 when none)
  double f1 = 0.0;

  nlohmann::json ToJson() const;
};

// Why a visible ground-truth object has no match, judged by the estimate
// holding most of its detections (the nearest of those on ties):
enum class MissCause {
  kUnmapped,     // none holds any: it never became an object, or that was pruned
  kMerged,       // another object's: matched to one, or holding as many of one's detections
  kMisplaced,    // its own, but outside the gate
  kMislabelled,  // its own and inside the gate, but under another label
};
// "unmapped", "merged", "misplaced", "mislabelled".
const char* MissCauseName(MissCause cause);

// A visible ground-truth object without a match, and why.
struct MissedObject {
  size_t gt_index = 0;
  size_t frames = 0;      // observed frames that detect it
  size_t detections = 0;  // its true detections in those frames
  MissCause cause = MissCause::kUnmapped;
  std::optional<size_t> est_index;  // the estimate holding most of its detections
  size_t held = 0;                  // ... how many of them
  double distance_m = 0.0;          // ... its centre's distance from the object's
  // Its closest approach to the drive (as the by-range bins count it); none
  // without drive positions.
  std::optional<double> closest_approach_m;
};

// What a false positive (an unmatched estimate outside the gate of every
// matched object) holds, judged by the ground-truth object whose true
// detections it holds most (the nearest of those on ties):
enum class FalseCause {
  kPiece,            // that object is matched to another estimate: a piece split off it
  kMisplaced,        // that object has no match: its estimate, outside the gate (a miss too)
  kMislabelled,      // that object is of another class, within the gate
  kFalseDetections,  // it holds no true detection
};
// "piece", "misplaced", "mislabelled", "false detections".
const char* FalseCauseName(FalseCause cause);

// A false positive, and why (with detections).
struct FalseEstimate {
  size_t est_index = 0;
  FalseCause cause = FalseCause::kFalseDetections;
  std::optional<size_t> gt_index;  // the object whose true detections it holds most
  size_t held = 0;                 // ... how many of them
  double distance_m = 0.0;         // ... its centre's distance from the estimate's
  size_t false_detections = 0;     // its observations that are false detections
};

// The recall of one distance bin (ObjectEvalOptions::range_bins_m).
struct RangeBin {
  double from_m = 0.0;
  std::optional<double> to_m;  // none for the last, open bin
  size_t gt_objects = 0;
  size_t matched = 0;
  std::optional<size_t> visible_gt;  // with detections
  std::optional<size_t> matched_visible_gt;
};

// The recall over the ground-truth objects that detections show in at least
// `min_frames` observed frames (ObjectEvaluation::by_min_frames): how much
// of the visible recall is lost to objects sighted once or twice, too few
// for an ellipsoid.
struct FramesBin {
  int min_frames = 1;
  size_t gt_objects = 0;
  size_t matched = 0;
  std::optional<double> recall;  // none when no object is seen that often
};

// The thresholds of ObjectEvaluation::by_min_frames.
inline constexpr int kMinFramesSteps[] = {1, 2, 3, 5, 10};

// How the estimates' centre covariances relate to their centre errors.
struct UncertaintyEvaluation {
  // Spearman rank correlation between the centre sigma (the square root of
  // the covariance's largest eigenvalue) and the centre error, over the
  // matched estimates and the misplaced ones (the estimate holding most of
  // a missed object's detections, outside the gate: its error is its
  // distance from that object); none with fewer than 3 (0 when either
  // list is constant).
  std::optional<double> rank_correlation;
  size_t ranked_objects = 0;
  // The matched estimates' normalized errors sqrt(e^T S^-1 e): their median
  // (1.54 for errors drawn from the covariance, a 3-D Gaussian) and the
  // share at most 3 (0.97 then). Only matches count: the gate leaves out
  // the largest errors, which flatters both figures.
  size_t matched_objects = 0;
  double normalized_error_median = 0.0;
  double within_3_sigma = 0.0;

  nlohmann::json ToJson() const;
};

// How the matched estimates' embeddings compare with their ground-truth
// objects' true ones (pairs where both have one of one dimension).
struct EmbeddingEvaluation {
  size_t matched_objects = 0;
  RatioStats cosine;  // the estimate's embedding against its object's
  // Share of those whose embedding's nearest true embedding (cosine, over
  // every ground-truth object with one) is its own object's: the map's
  // vector identifies the instance ...
  double nearest_is_own = 0.0;
  // ... and share whose nearest true embedding is of its object's class.
  double nearest_has_class = 0.0;
  size_t gt_with_embedding = 0;  // the candidates of that search

  nlohmann::json ToJson() const;
};

// Everything EvaluateObjects computes.
struct ObjectEvaluation {
  ObjectEvalOptions options;
  size_t gt_objects = 0;
  size_t estimated_objects = 0;
  std::vector<ObjectMatch> matches;         // by ground-truth index
  std::vector<size_t> duplicate_estimates;  // unmatched, within the gate of a matched object
  std::vector<size_t> false_estimates;      // unmatched and not duplicates
  std::vector<size_t> missed_gt;            // ground-truth objects without a match
  double precision = 0.0;                   // matches / estimated_objects (0 when none)
  double recall = 0.0;                      // matches / gt_objects (0 when none)
  ErrorStats centre_error_m;
  RatioStats iou;
  // With detections: ground-truth objects with at least one detection in
  // the observed frames ("visible": what the map could have found) and the
  // recall over them.
  std::optional<size_t> visible_gt;
  std::optional<size_t> matched_visible_gt;
  std::optional<double> recall_visible;
  // With detections: the recall over the objects detected in at least each
  // of kMinFramesSteps observed frames (whatever min_visible_frames says).
  std::vector<FramesBin> by_min_frames;
  // With detections: the visible ground-truth objects without a match, by
  // ground-truth index.
  std::vector<MissedObject> missed_visible;
  // With detections: every false positive (false_estimates, in order) and
  // why.
  std::vector<FalseEstimate> false_positives;
  std::vector<ClassEvaluation> classes;  // by name
  std::optional<AssociationEvaluation> association;
  // With drive positions: the recall by the objects' closest approach.
  std::vector<RangeBin> by_range;
  // When some matched estimate has a centre covariance.
  std::optional<UncertaintyEvaluation> uncertainty;
  // When some matched pair both carry embeddings of one dimension.
  std::optional<EmbeddingEvaluation> embeddings;

  // The JSON documented in docs/objects.md (without the input names, which
  // the caller adds). Ids come from the two lists.
  nlohmann::json ToJson(const std::vector<GroundTruthObject>& gt,
                        const std::vector<EstimatedObject>& estimates) const;
};

// Matches and measures `estimates` against `gt`. `detections` (optional)
// is the perception of the frames the estimates observed (extra frames are
// ignored): it enables the visibility and association figures.
// `drive_positions` (optional, in the ground-truth frame: the keyframes'
// body positions; non-finite ones are skipped) enables the recall by range
// when one of them is finite. Throws
// InputError on bad options.
ObjectEvaluation EvaluateObjects(const std::vector<GroundTruthObject>& gt,
                                 const std::vector<EstimatedObject>& estimates,
                                 const ObjectEvalOptions& options = {},
                                 const std::vector<DetectionTruth>* detections = nullptr,
                                 const std::vector<Eigen::Vector3d>* drive_positions = nullptr);

// --- Inputs ----------------------------------------------------------------

// Parses objects_gt.json ({"objects": [{"id", "class", "center", "semi_axes",
// "rotation": [qx, qy, qz, qw]}, ...]}); errors name `source` and the JSON
// path ("objects_gt.json: objects[3].semi_axes: ...").
std::vector<GroundTruthObject> ParseObjectsGroundTruth(const std::string& json_text,
                                                       const std::string& source);
std::vector<GroundTruthObject> ReadObjectsGroundTruth(const std::filesystem::path& path);

// The session node chosen by name or id ("" = all sessions: nullopt).
// Throws InputError naming `what` and listing the sessions when none matches.
std::optional<NodeId> FindSession(const SceneGraph& graph, const std::string& session,
                                  const std::string& what);

// The object nodes of `graph` (of `session` when given) as estimates, with
// their metadata "observations" ({timestamp_ns, camera, detection}) and
// "centre_covariance" (3 rows of 3, symmetric positive definite) when
// present. Throws InputError naming `source` and the node on malformed
// attributes or metadata.
std::vector<EstimatedObject> EstimatedObjectsFromGraph(const SceneGraph& graph,
                                                       std::optional<NodeId> session,
                                                       const std::string& source);

// The keyframe nodes (of `session` when given) as a trajectory in time order
// (map_from_body).
Trajectory KeyframeTrajectoryOf(const SceneGraph& graph, std::optional<NodeId> session);

// The timestamps of every observation of `estimates`.
std::set<int64_t> ObservedTimestamps(const std::vector<EstimatedObject>& estimates);

// What ReadDetectionTruth read.
struct DetectionTruthSummary {
  size_t frames_requested = 0;
  size_t frames_read = 0;          // with a perception file
  size_t frames_not_listed = 0;    // timestamps the sequence does not list
  size_t frames_without_file = 0;  // listed, but no perception file
};

// The detections (with ground truth) of the sequence frames at `timestamps`,
// read from its perception folder and resolved against its rig. Throws
// InputError naming the folder or file when the sequence cannot be opened,
// has no perception folder or a file is malformed.
std::vector<DetectionTruth> ReadDetectionTruth(const std::filesystem::path& sequence_dir,
                                               const std::set<int64_t>& timestamps,
                                               DetectionTruthSummary* summary = nullptr);

// How the map was put into the ground-truth frame.
struct ObjectMapAlignment {
  AlignmentMode mode = AlignmentMode::kNone;
  Sim3d gt_from_map;
  size_t pairs = 0;              // associated keyframe poses
  double position_rmse_m = 0.0;  // keyframe position error after alignment
};

// Aligns the map's keyframes to the ground-truth trajectory (association by
// timestamp within max_dt_s). kSe3 fits positions plus points 1 m along each
// pose's axes, so orientation counts and a straight drive is not degenerate;
// kSim3 fits positions only (monocular scale). kNone returns the identity.
// Throws InputError when fewer than 1 (se3) or 3 (sim3) poses associate or
// the fit is degenerate.
ObjectMapAlignment AlignMapToGroundTruth(const Trajectory& map_keyframes, const Trajectory& gt,
                                         AlignmentMode mode, double max_dt_s = 0.02);

// Applies gt_from_map to the estimates' ellipsoids (and centre covariances).
void TransformEstimates(const Sim3d& gt_from_map, std::vector<EstimatedObject>* estimates);

}  // namespace mcoo
