#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "graph/geometry/rigid3.h"
#include "slam/objects/ellipsoid.h"
#include "slam/objects/ellipsoid_estimation.h"
#include "slam/objects/object_embedding.h"
#include "slam/objects/object_observation.h"
#include "slam/rig/rig.h"
#include "slam/sequence/perception.h"

namespace mcoo::objects {

// Object landmarks over a SLAM run: per keyframe, detections become
// observations, are associated to objects in three stages (tracker ids and
// view groups through the temporal memory -> geometric check with the
// Wasserstein score -> Hungarian re-assignment or a new object), and the
// objects' ellipsoids are initialized and refined. docs/objects.md explains
// the model and the options.

// How a detection was scored against an object's predicted ellipse.
enum class AssociationScore {
  kWeighted,     // IoU * exp(-sqrt(W2) / C): the default
  kIoU,          // IoU alone (for comparison)
  kWasserstein,  // exp(-sqrt(W2) / C) alone (for comparison)
};

struct AssociationOptions {
  AssociationScore score = AssociationScore::kWeighted;
  double wasserstein_scale = 0.05;  // C of the score, plane units (tangent of angle)
  // ... at least this times the observed ellipse's size sqrt(a b) (0 = a
  // constant C): near objects' outlines are off by more plane units.
  double relative_wasserstein_scale = 0.3;
  // A tracker link (memory) can be kept when the group's mean score reaches this.
  double accept_score = 0.01;
  // In the geometric check a kept link is worth its score plus this, so a
  // group leaves the object its tracker link leads to only when the
  // assignment gains more than this by it; >= 2: only when the link fails
  // (accept_score).
  double link_bonus = 0.3;
  // Two groups whose links lead to each other's best objects (a swap of
  // their track ids) exchange them when each scores at least this on the
  // other's object; any other move needs assign_score.
  double relink_score = 0.1;
  // The Hungarian re-assignment takes pairs scoring at least this. High
  // since the full-run measurements (0.15 before): a fresh track id near
  // two same-class objects (re-entry, a loop back) was often handed to the
  // wrong one and the temporal memory carried the whole track there; below
  // this it starts an object, which merging by explanation (merge_score)
  // joins at the end to the object explaining it best, over all its views.
  double assign_score = 0.7;
  // Score factor for a candidate whose majority label differs from the
  // detection's; 0 = same-label candidates only.
  double cross_label_factor = 0.0;
  // Detections scoring lower are ignored.
  double min_detection_score = 0.0;
  // Objects farther than this from the body are not candidates.
  double max_candidate_distance_m = 80.0;
  // A memory link older than this many seconds is not followed (SAM2 ids
  // are not reused, but a tracker restarted on a new sequence may be).
  double memory_horizon_s = 1e9;

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

struct ObjectSizePrior {
  double semi_axis_m = 1.0;  // geometric mean of the three semi-axes
  double log_sigma = 0.3;    // spread of its logarithm
  // log(vertical semi-axis / geometric mean of the horizontal two): the
  // class's aspect, the shape prior's target (EllipsoidRefineOptions::
  // shape_prior_log_aspect) when use_aspect_priors is set.
  double log_aspect = 0.0;
  double log_horizontal_aspect = 0.0;  // log(longer / shorter horizontal semi-axis), >= 0
};

// Typical sizes of road-side object classes: full dimensions (length x
// width x height) of common real-world instances, halved, geometric mean:
// car 4.5 x 1.8 x 1.5 m, truck 8 x 2.5 x 3.2, bus 12 x 2.5 x 3.2, van
// 5 x 2 x 2.2, motorcycle 2.1 x 0.8 x 1.2, bicycle 1.8 x 0.6 x 1.1, person
// 0.5 x 0.4 x 1.75, tree 4 x 4 x 6, street lamp 0.3 x 0.3 x 6, traffic
// sign 0.7 x 0.1 x 2.5 (with its pole), traffic light 0.4 x 0.4 x 3.5,
// fire hydrant 0.4 x 0.4 x 0.8, bench 1.6 x 0.6 x 0.8, trash bin
// 0.6 x 0.6 x 1.0, mailbox 0.5 x 0.5 x 1.2, potted plant 0.6 x 0.6 x 1.0,
// bollard 0.2 x 0.2 x 1.0, traffic cone 0.35 x 0.35 x 0.7; wider spreads
// for the classes whose size varies most (trees, lamps, trucks).
std::map<std::string, ObjectSizePrior> DefaultObjectSizePriors();

struct ObjectMapperOptions {
  ObservationOptions observation;
  // How detections' embeddings become one per object (ObjectEmbedding).
  EmbeddingFusionOptions embedding;
  EllipsoidInitOptions init;
  EllipsoidRefineOptions refine;
  AssociationOptions association;
  int min_init_observations = 3;  // non-truncated observations before an ellipsoid is estimated
  int min_init_keyframes = 2;     // ... from at least this many keyframes (or cameras)
  // Refine an initialized object when it gets new observations, until it has
  // this many; afterwards when it has `refine_interval` more, or 25% more,
  // than at the last refinement (whichever is larger): O(log n) refinements.
  int refine_always_below = 6;
  int refine_interval = 5;
  // Incremental refinements use at most this many observations, evenly
  // spread over the object's history (Optimize() twice as many).
  int max_refine_observations = 24;
  // Iterations of an incremental refinement (it starts from the last estimate).
  int incremental_iterations = 5;
  // Pruning: objects with fewer observations than `min_observations` once
  // unseen for `prune_after_keyframes` keyframes. A degenerate ellipsoid is
  // reset (re-initialized later from all observations) during the run and
  // removed by the final prune.
  int min_observations = 4;
  // Reset a degenerate ellipsoid during the run (re-initialized later from
  // all observations, usually better conditioned than the first few); the
  // final prune removes objects still degenerate.
  bool reset_degenerate = true;
  int prune_after_keyframes = 8;
  double max_axis_ratio = 100.0;  // longest / shortest semi-axis (signs, poles are thin)
  double max_semi_axis_m = 15.0;
  // Fit error after refinement relative to the outlines' sizes (see
  // RelativeWassersteinErrors); above it the ellipsoid explains its
  // observations poorly. During the run the root mean square is judged
  // (a degenerate object is reset and later re-initialized from all its
  // observations); the estimate from all observations that Optimize()
  // leaves, by Optimize() and the final prune, is judged by the median,
  // so that a few outlines it cannot explain do not remove an object that
  // fits the rest (at 1280x960, sightings of a lamp's head a few pixels
  // across, off by 15-50 times their own size, removed near lamps and
  // signs).
  double max_relative_rms = 5.0;
  double max_relative_median = 5.0;
  // The final prune drops objects whose observation rays (from each
  // observing camera to the estimated centre) span less than this angle:
  // their depth rests on little parallax, and the outlines' biases (far
  // outlines lose their thin parts or their occluded lower part, so they
  // shrink faster than 1/depth) place them metres off along the rays. 0 =
  // off: on the full run 10 degrees trades 0.025 of the visible recall for
  // 0.033 of precision (docs/objects.md).
  double min_parallax_span_deg = 0.0;
  // Prune(final) also removes objects whose centre lies farther than this
  // from every keyframe (0 = off): the association looks no farther
  // (association.max_candidate_distance_m, also 80 m), and such an
  // estimate is a far object's few sightings whose depth ran off (on eleven
  // default-option runs of seven sequences, 7 false objects and no matched
  // one lay beyond 80 m; the farthest matched at 67 m).
  double max_range_m = 80.0;
  // Map points count for an object (centre term, point initialization)
  // when seen from at least `point_min_views` of its observations and
  // inside the outline in this share of them.
  int point_min_views = 3;
  double point_min_inside_share = 0.8;
  // Labels of box-like objects (vehicles, benches, bins, mailboxes): their
  // masks are a box's silhouette, whose extent exceeds that of the inscribed
  // ellipsoid (the ground-truth convention) by 20-40% in oblique views, and
  // more so near (the looming then places them too near). For them the
  // predicted observation blends the extent of the projected bounding box
  // of the ellipsoid with that of its outline (box_silhouette_weight), and
  // the refinement fits the ellipsoid to outlines corrected by that
  // blend's ratio to the outline extent at the current estimate
  // (`box_passes` fixed-point passes; 0 = off).
  // Typical size per label (ObjectSizePrior: the geometric mean of the
  // semi-axes in metres, and its log-normal spread), used by the refinement
  // as a prior on the object's scale (EllipsoidRefineOptions::size_prior_m)
  // when use_size_priors is set. The defaults are common real-world
  // dimensions of road-side objects; labels not listed get no prior. Off by
  // default: on the full synthetic run it raised the median IoU by 0.02 and
  // the precision by 0.01 but cost 0.005 of association F1 (merging moves
  // with the final shapes), and it drags an object of unusual size for its
  // label (docs/objects.md).
  bool use_size_priors = false;
  // The shape prior pulls each labelled object towards its class's aspect
  // (ObjectSizePrior::log_aspect) along the nearest keyframe's up instead
  // of towards a sphere: a lamp's pole or a sign's plate keeps a thin depth
  // extent that no view from the road observes (docs/objects.md). Only once
  // the body's height above the ground is known (body_height_m, or
  // SetBodyHeight after the pipeline found the ground along body_up), which
  // confirms that body_up is up.
  bool use_aspect_priors = true;
  std::map<std::string, ObjectSizePrior> size_priors = DefaultObjectSizePriors();
  std::set<std::string> box_labels = {"car",   "truck",   "bus",      "van",
                                      "bench", "mailbox", "trash bin"};
  int box_passes = 2;
  // Real objects are rounded boxes: the modelled extent is the ellipsoid's
  // outline extent^(1-w) times the box's^w (and the centre in between).
  double box_silhouette_weight = 0.5;
  // Ground support (EllipsoidRefineOptions::ground, and the ground
  // initializer InitializeEllipsoidOnGround) for objects whose label is in
  // `ground_labels`, once the body's height above the ground is known:
  // `body_height_m` when > 0, else the value given to SetBodyHeight() (the
  // pipeline estimates it from the map points under the keyframes,
  // EstimateBodyHeight). The ground under an object is the plane through the
  // body-frame point -h * body_up of the keyframe nearest the object, normal
  // to that keyframe's body_up (it follows the road's slope), moved to the
  // local ground around the object (SetGroundPoints). Street lamps
  // and poles stand on it too (their thin poles break up in the masks, but
  // the boxes span them: ObservationOptions::min_box_coverage). Traffic
  // signs and lights are left out: a detector's box often holds the plate
  // or the light head alone, metres above the ground.
  bool ground_support = true;
  double body_height_m = 0.0;
  // Up in the body frame; unset: z. The pipeline fills it from the rig
  // (Rig::body_up, rig.yaml's `body_up`) when the run config does not set it.
  std::optional<Eigen::Vector3d> body_up;
  // body_up normalized, z when unset.
  Eigen::Vector3d BodyUp() const {
    return body_up ? Eigen::Vector3d(body_up->normalized()) : Eigen::Vector3d::UnitZ();
  }
  std::set<std::string> ground_labels = {"car",          "truck",   "bus",         "van",
                                         "motorcycle",   "bicycle", "person",      "tree",
                                         "fire hydrant", "bench",   "trash bin",   "mailbox",
                                         "potted plant", "bollard", "traffic cone", "street lamp",
                                         "pole"};
  // ... and only for objects seen from closer than this (0 = any distance):
  // seen only from far, the contact is a few pixels below the horizon, and
  // a bottom hidden by what stands in front (parked cars before trees)
  // moved objects metres off.
  double ground_max_distance_m = 15.0;
  // The local ground (SetGroundPoints): the median height above the
  // keyframe's ground plane of the points within `local_ground_margin_m` of
  // the object's footprint (outside its ellipsoid) whose height lies in
  // [-local_ground_max_step_m, +local_ground_max_step_m]; at least
  // `local_ground_min_points` of them, else the plane as it is.
  double local_ground_margin_m = 1.5;
  double local_ground_max_step_m = 0.4;
  int local_ground_min_points = 8;
  // Fixed-point passes widening the cut sides of occluded outlines
  // (ObjectObservation::cut_sides) to the current estimate's prediction
  // before each refinement (0 = off).
  int occlusion_passes = 2;
  // Threads for the objects' estimations after each keyframe's association
  // and in Optimize() (each object's alone: the results do not depend on
  // the count); 0 = every hardware thread.
  int threads = 0;
  // Merge same-label objects whose ellipsoids overlap this much (3D IoU).
  double merge_iou = 0.25;
  // ... or whose centres are closer than this times the larger of the two
  // smallest semi-axes (0 = IoU only).
  double merge_centre_factor = 3.0;
  // ... or when one object's ellipsoid explains the other's observations:
  // their mean weighted score against it (whatever association.score
  // says) reaches this (0 = off). Far
  // objects seen along nearly one direction are placed metres off along the
  // rays; a piece split off such an object (a rejected tracker link, a new
  // track id) then sits far from the whole and overlaps nothing, but the
  // whole, seen from more directions, still projects onto the piece's
  // outlines.
  double merge_score = 0.05;
  // Observations of the explained object the merge score is taken over
  // (evenly spread over its history).
  int merge_score_observations = 12;
  // The explained rule does not merge an explainer with at most a third of
  // the observations of the object it explains when that object scores
  // below this on the explainer's outlines in turn (it explains none of
  // them): the explainer is then another object along the same rays, often
  // a far one whose depth ran off (0 = no such check).
  double merge_min_reverse_score = 0.001;
  // ... or when an object of at most this many observations (and a third
  // of the other's at most), never seen in one image with the other, is a
  // piece of it: at least 80% of its outlines' centre rays pass the other's
  // centre within its largest semi-axis plus max(1 m, 5% of the depth), and
  // the outlines, at that depth, are at most `merge_ray_max_size_ratio`
  // times the other's size (cube root of the semi-axes' product; smaller is
  // fine: a piece may see a part). These are the sightings of a part of an
  // object (a tree's trunk between parked cars, a car seen far off at the
  // start of a loop) that form an object of their own, placed metres off,
  // which the outline-based explain test misses, or the sightings of a
  // truck passed at 3 m at the end of a loop, truncated in most images,
  // that the association split off (0 = off). 15 since the aspect priors
  // (that truck's piece has 12); 40 since the 1000-frame drive showed
  // revisited trees split into pieces of 25-37 observations (two of its
  // five false objects; the seven test sequences do not change).
  int merge_ray_max_observations = 40;
  double merge_ray_max_size_ratio = 2.0;
  // Optimize() sets aside the outlines that the final estimate explains far
  // worse than the object's others, and estimates the object again without
  // them (ObjectObservation::outlier): relative Wasserstein error (of a
  // box-like object's outline as the box-silhouette passes turn it) above
  // `outlier_factor` times the object's median and above
  // `outlier_min_error`, for objects with at least
  // `outlier_min_observations` usable outlines, at most a quarter of them
  // (more: the estimate, not the outlines, is at fault; 0 = off). These
  // are mostly far objects' sightings through a gap: a sliver of a bus
  // passing behind a tree, 6 of its 48 pixels wide, whose centre lies 20
  // pixels from the bus's. They stay in the object (association, label,
  // evidence); each Optimize() judges them afresh.
  double outlier_factor = 3.0;
  double outlier_min_error = 0.5;
  int outlier_min_observations = 8;
  // Fragments: an object pruned as under-observed during the run (a far
  // object's sightings, each under a new track id, each alone too few) is
  // kept aside, and Optimize() gathers same-label fragments, never seen in
  // one image, whose outlines' centre rays meet: at one point in front of
  // every camera (within max_range_m), each ray passing it within
  // `gather_max_offset` times its outline's angular size (the geometric
  // mean of the semi-axes), the outlines' sizes at that depth within
  // `gather_max_size_ratio` of each other, and the rays spanning at least
  // `gather_min_parallax_deg`. Each gathered set of at least two fragments
  // and `gather_min_observations` outlines (and min_observations) becomes
  // an object, unless its rays point at an object the map holds (a piece
  // of it, left to the merging); the final prune judges it as any other.
  // Objects still under-observed at the end count as fragments.
  bool gather_fragments = true;
  int gather_min_observations = 5;
  double gather_max_offset = 0.5;
  double gather_max_size_ratio = 2.5;
  double gather_min_parallax_deg = 5.0;

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

// An object landmark and everything known about it.
struct ObjectLandmark {
  ObjectId id = kNoObject;
  Ellipsoid ellipsoid;
  bool initialized = false;
  std::string label;         // score-weighted majority vote
  double label_score = 0.0;  // winning share of the votes, in [0, 1]
  std::map<std::string, double> label_votes;
  std::vector<ObjectObservation> observations;  // every associated detection
  int64_t first_seen_ns = 0;
  int64_t last_seen_ns = 0;
  int64_t first_keyframe = -1;
  int64_t last_keyframe = -1;
  std::map<int64_t, Eigen::Vector3d> points;  // associated map points by id (latest position)
  double rms_wasserstein = 0.0;               // after the last refinement, plane units
  double relative_rms = 0.0;                  // the same relative to the outlines' sizes
  double relative_median = 0.0;               // their median (RelativeWassersteinErrors)
  int observations_at_refine = 0;
  // The covariance (world, m^2) of the centre at the estimate Optimize()
  // left (CentreCovariance over the observations as the final refinement
  // corrected them: box silhouettes, widened cut sides); unset before, once
  // observations, poses or points change after it, or when the views leave
  // the centre unconstrained.
  std::optional<Eigen::Matrix3d> centre_covariance;

  int64_t observation_count() const { return static_cast<int64_t>(observations.size()); }
  std::optional<Eigen::Vector3d> PointCentroid() const;
};

// The map points inside one detection (optional input).
struct DetectionPoints {
  std::vector<int64_t> ids;
  std::vector<Eigen::Vector3d> positions;  // world, same order
};
// [camera index][detection index], parallel to the perception.
using PointsInDetections = std::vector<std::vector<DetectionPoints>>;

// What happened to one detection of a keyframe.
enum class AssociationStage {
  kIgnored,    // low score or no ellipse could be fitted
  kMemory,     // followed its tracker link / view group (temporal memory)
  kGeometric,  // re-assigned by the Hungarian stage on the score
  kNewObject,  // started an object
};

struct DetectionAssociation {
  int camera = -1;
  int detection = -1;
  ObjectId object = kNoObject;
  AssociationStage stage = AssociationStage::kIgnored;
  double score = 0.0;          // against the object's predicted ellipse (0 when none)
  bool rejected_link = false;  // the tracker link (to an object with an ellipsoid) was not followed
};

struct KeyframeObjectsReport {
  std::vector<DetectionAssociation> detections;
  int new_objects = 0;
  int rejected_links = 0;
  int reassigned = 0;
};

// An outline's centre ray in the world and its angular size.
struct SightRay {
  Eigen::Vector3d origin;
  Eigen::Vector3d direction;  // unit
  double size = 0.0;          // radians: the geometric mean of the outline's semi-axes
};
struct RayMeeting {
  Eigen::Vector3d point;
  double offset = 0.0;  // mean of the rays' angular offsets from it, in outline sizes
};
// Where `rays` meet by the tests of ObjectMapperOptions::gather_fragments
// (gather_max_offset, gather_max_size_ratio, gather_min_parallax_deg, in
// front of each ray, within max_range_m of each camera): the least-squares point of the
// rays' offsets, each weighted by its outline's size at the depth of a
// first unweighted solve. nullopt when they do not meet (fewer than two).
std::optional<RayMeeting> MeetSightRays(const std::vector<SightRay>& rays,
                                        const ObjectMapperOptions& options);

// What one ObjectMapper::Optimize() did.
struct OptimizeReport {
  int fragments = 0;           // pieces the gathering considered (kept aside and under-observed)
  int gathered_objects = 0;    // objects it made of them
  int gathered_fragments = 0;  // ... from this many pieces
  int degenerate_removed = 0;  // estimates degenerate from all their observations, removed
  int merges = 0;              // duplicate pairs merged
};

class ObjectMapper {
 public:
  explicit ObjectMapper(const ObjectMapperOptions& options = {});

  // Adds one keyframe: `detections_per_camera` holds each camera's
  // perception (camera_index resolved, or the vector index is the camera
  // index); `points` optionally the map points inside each detection.
  // Associates, updates the touched objects' ellipsoids, and returns what
  // happened to every detection. Keyframes arrive in time order.
  KeyframeObjectsReport AddKeyframe(int64_t keyframe_id, int64_t timestamp_ns,
                                    const Rigid3d& world_from_body, const Rig& rig,
                                    const std::vector<CameraPerception>& detections_per_camera,
                                    const PointsInDetections* points = nullptr);

  // New keyframe poses (after bundle adjustment or a loop closure): moves
  // every observation's plane. Unknown keyframes are ignored.
  void UpdateKeyframePoses(const std::map<int64_t, Rigid3d>& world_from_body);
  // The height of the body frame's origin above the ground (metres, > 0),
  // for ground support when options.body_height_m is not set.
  void SetBodyHeight(double body_height_m);
  // Map points (world) for the local ground height: objects beside the road
  // stand on a kerb or a verge, not at the road's height. GroundFor raises or
  // lowers the keyframe's ground plane to the median height of the points
  // around the object's footprint (options.local_ground_*).
  void SetGroundPoints(std::vector<Eigen::Vector3d> points_world);
  // The ground under `object` (nullopt: no ground support for it).
  std::optional<GroundPlane> GroundFor(const ObjectLandmark& object) const;
  // The keyframe pose nearest the object's centre (uninitialized: its first
  // observation's keyframe); nullptr when there is none.
  const Rigid3d* NearestKeyframe(const ObjectLandmark& object) const;
  // The body's height above the ground: options.body_height_m when > 0,
  // else SetBodyHeight's value; 0 while unknown.
  double BodyHeight() const;

  // New map point positions (ids unknown to an object are ignored).
  void UpdatePointPositions(const std::map<int64_t, Eigen::Vector3d>& positions);

  // Gathers the fragments whose rays meet into objects (gather_fragments),
  // re-estimates every object from all its observations (initializing those
  // that can be), removes those whose estimate is then degenerate (before
  // the merging: such an estimate explains any outline along its rays),
  // merges duplicates and prunes; call after poses change and at the end of
  // a run. Returns what it did.
  OptimizeReport Optimize();

  // Removes under-observed objects and resets degenerate ones (see the
  // options; without `final`, gather_fragments keeps the removed ones
  // aside for Optimize()); with `final` degenerate (by the median fit
  // error), never-initialized and under-observed objects go regardless of
  // when they were seen, and so do the fragments. Returns the removed ids.
  std::vector<ObjectId> Prune(bool final = false);

  // Merges same-label objects never seen in one image whose ellipsoids
  // overlap (merge_iou), nest (merge_centre_factor), when a small piece's
  // rays point at the other (merge_ray_max_observations) or when one
  // explains the other's observations (merge_score), the best-explained
  // pair first; returns (kept, merged-away) pairs.
  std::vector<std::pair<ObjectId, ObjectId>> MergeDuplicates();

  const std::map<ObjectId, ObjectLandmark>& objects() const { return objects_; }
  const ObjectLandmark* FindObject(ObjectId id) const;
  const ObjectMapperOptions& options() const { return options_; }
  // Number of keyframes added.
  int64_t keyframe_count() const { return keyframe_count_; }
  // The dimension of the detections' embeddings (the first one seen; 0:
  // none yet). Observations with another dimension keep no embedding and
  // are counted in embedding_mismatches().
  int embedding_dimension() const { return embedding_dimension_; }
  int64_t embedding_mismatches() const { return embedding_mismatches_; }
  // The object's embedding fused over its observations (FuseEmbeddings,
  // weighted by detection score).
  FusedEmbedding ObjectEmbedding(const ObjectLandmark& object) const;

  // The predicted ellipse of an object on an observation's plane, or nullopt.
  std::optional<Ellipse2d> PredictEllipse(const ObjectLandmark& object,
                                          const ObjectObservation& observation) const;
  // The score of an observation against an object (0 when not predictable).
  double Score(const ObjectLandmark& object, const ObjectObservation& observation) const;
  // ... with the given score instead of options().association.score.
  double Score(const ObjectLandmark& object, const ObjectObservation& observation,
               AssociationScore score) const;

 private:
  struct Group {
    std::vector<size_t> members;  // indices into the keyframe's observations
    std::string label;            // of the highest-scoring member
    ObjectId object = kNoObject;
    AssociationStage stage = AssociationStage::kIgnored;
    double score = 0.0;
    bool rejected_link = false;
  };

  double GroupScore(const ObjectLandmark& object,
                    const std::vector<ObjectObservation>& observations, const Group& group) const;
  ObjectId NewObject();
  void AddObservation(ObjectLandmark* object, ObjectObservation observation);
  void UpdateLabel(ObjectLandmark* object) const;
  // Initializes or refines the object's ellipsoid; `force` refines regardless of the interval.
  // `widen_cut_sides`: the box-silhouette passes also widen occluded
  // outlines (Optimize's last refinement).
  void Estimate(ObjectLandmark* object, bool force, bool widen_cut_sides = false);
  // GroundFor with the object's nearest keyframe already found.
  std::optional<GroundPlane> GroundFor(const ObjectLandmark& object, const Rigid3d* nearest) const;
  // Estimate() for each of `objects` (distinct), on `threads` threads.
  void EstimateAll(const std::vector<ObjectLandmark*>& objects, bool force, bool widen_cut_sides);
  bool IsDegenerate(const ObjectLandmark& object, bool by_median) const;
  // Marks the outliers of `object` at its estimate (outlier_factor), whose
  // outlines are all unmarked (Optimize() clears the marks first); true
  // when it marked any.
  bool MarkOutliers(ObjectLandmark* object) const;
  // Prune(final) judging the relative fit error by its median
  // (`by_median`: the estimate from all observations) or its RMS.
  std::vector<ObjectId> Prune(bool final, bool by_median);
  void ComputeCentreCovariance(ObjectLandmark* object) const;
  // The positions of the object's map points that project inside its
  // outlines (of up to 20 of `usable`, evenly spread): the centre term's.
  std::vector<Eigen::Vector3d> ConsistentPositions(
      const ObjectLandmark& object, const std::vector<const ObjectObservation*>& usable) const;
  // `observations` as the box-silhouette and occlusion passes correct them
  // at `ellipsoid` (box-like: turned into the ellipsoid's silhouette;
  // `widen_cut_sides`: cut sides widened to its prediction); box-like
  // observations that cannot be turned are left out.
  std::vector<ObjectObservation> CorrectedObservations(
      const ObjectLandmark& object, const std::vector<const ObjectObservation*>& observations,
      const Ellipsoid& ellipsoid, bool box_like, bool widen_cut_sides) const;
  bool IsBoxLike(const ObjectLandmark& object) const;
  // options_.refine with the size prior of the object's label.
  EllipsoidRefineOptions RefineOptionsFor(const ObjectLandmark& object) const;
  // The box-silhouette passes of the refinement (see box_labels).
  void RefineBoxSilhouette(ObjectLandmark* object,
                           const std::vector<const ObjectObservation*>& observations,
                           const std::optional<Eigen::Vector3d>& centroid, int max_iterations,
                           bool widen_cut_sides);
  // Largest angle (degrees) between the rays from the observing cameras to
  // the object's centre (over a spread subset of its observations).
  double ParallaxSpanDeg(const ObjectLandmark& object) const;
  void RemoveObject(ObjectId id);
  // Optimize()'s first step: the fragments (fragments_ and the objects
  // with fewer than min_observations) whose rays meet become objects
  // (gather_fragments); the stashed ones that do not stay in fragments_.
  // Fills the report's fragment counts.
  void GatherFragments(OptimizeReport* report);
  void MergeInto(ObjectLandmark* kept, ObjectLandmark* merged);
  // Whether `piece`'s outlines look at `object` (merge_ray_max_observations).
  bool RaysPointAt(const ObjectLandmark& piece, const ObjectLandmark& object) const;
  // ... given as their sight rays.
  bool RaysPointAt(const std::vector<SightRay>& rays, const ObjectLandmark& object) const;
  // Mean score of `explained`'s observations (a spread subset) against
  // `explainer`'s ellipsoid; stops early when the first one scores far
  // below `threshold`.
  double ExplainScore(const ObjectLandmark& explainer, const ObjectLandmark& explained,
                      double threshold) const;
  // A pair MergeDuplicates may merge: by which rule, how well either
  // explains the other, and which one is kept.
  struct MergeCandidate {
    enum class Rule { kOverlap, kRays, kExplain };
    Rule rule = Rule::kExplain;
    double merit = 0.0;   // the better of the two explain scores
    bool a_keeps = true;  // the first of the pair is kept
  };
  // Whether same-label `a` and `b` (a's views: `a_views`) are to merge.
  std::optional<MergeCandidate> FindMergeCandidate(
      const ObjectLandmark& a, const ObjectLandmark& b,
      const std::set<std::pair<int64_t, int>>& a_views) const;

  ObjectMapperOptions options_;
  std::map<ObjectId, ObjectLandmark> objects_;
  // Objects pruned as under-observed during the run (gather_fragments),
  // oldest first; at most the newest 40000 (see kMaxFragments).
  std::vector<ObjectLandmark> fragments_;
  // Temporal memory, reverse index: (camera, track id) -> object and when seen.
  std::map<std::pair<int, int64_t>, std::pair<ObjectId, int64_t>> track_memory_;
  std::map<int64_t, Rigid3d> keyframe_poses_;  // world_from_body
  double body_height_m_ = 0.0;                 // from SetBodyHeight
  std::vector<Eigen::Vector3d> ground_points_;
  std::unordered_map<int64_t, std::vector<size_t>> ground_grid_;  // cell -> ground_points_ indices
  ObjectId next_id_ = 1;
  int64_t keyframe_count_ = 0;
  int embedding_dimension_ = 0;
  int64_t embedding_mismatches_ = 0;
};

std::string AssociationScoreName(AssociationScore score);  // "weighted", "iou", "wasserstein"
std::optional<AssociationScore> ParseAssociationScore(const std::string& name);

}  // namespace mcoo::objects
