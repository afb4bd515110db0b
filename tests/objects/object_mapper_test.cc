#include "slam/objects/object_mapper.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Eigenvalues>

#include "graph/scene/scene_graph.h"
#include "graph/util/error.h"
#include "objects/object_eval.h"
#include "objects/object_stream.h"
#include "objects/object_test_util.h"
#include "slam/objects/object_graph.h"
#include "slam/rig/rig_presets.h"

namespace mcoo::objects {
namespace {

using testing::Evaluate;
using testing::Evaluation;
using testing::MakeStream;
using testing::Median;
using testing::PixelOutline;
using testing::Print;
using testing::RunMapper;
using testing::Stream;
using testing::StreamKeyframe;
using testing::StreamOptions;

// The stream's outlines are exact ellipsoid outlines: the ellipse fit is
// the exact observation model for them (the default extent model is made
// for rendered masks of upright objects).
ObjectMapperOptions ExactOutlineOptions() {
  ObjectMapperOptions options;
  options.observation.ellipse_model = EllipseModel::kOutlineFit;
  options.observation.outline_offset_px = 0.0;  // exact outlines, not traced masks
  // Exact outlines observe the shape: the weak anisotropy prior of the
  // exact model, not the strong one made for masks seen from one side.
  options.refine.shape_prior_weight = 0.02;
  return options;
}

class ObjectMapperStreamTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    StreamOptions options;
    stream_ = new Stream(MakeStream(options));
    std::printf(
        "stream: %zu keyframes, %d detections, %d track switches, %d identity swaps, %d "
        "label confusions\n",
        stream_->keyframes.size(), stream_->detections, stream_->track_switches,
        stream_->identity_swaps, stream_->label_confusions);
  }
  static void TearDownTestSuite() {
    delete stream_;
    stream_ = nullptr;
  }
  static Stream* stream_;
};
Stream* ObjectMapperStreamTest::stream_ = nullptr;

TEST_F(ObjectMapperStreamTest, RecoversObjectsAndIdentities) {
  ASSERT_GT(stream_->track_switches + stream_->identity_swaps, 5);
  ASSERT_GT(stream_->label_confusions, 5);
  const ObjectMapper mapper = RunMapper(*stream_, ExactOutlineOptions());
  const Evaluation ev = Evaluate(*stream_, mapper);
  Print("weighted", ev);
  EXPECT_GE(ev.pair_f1, 0.95);
  EXPECT_GE(ev.object_recall, 0.9);
  EXPECT_GE(ev.object_precision, 0.9);
  EXPECT_LT(ev.median_centre_error_rel, 0.05);
  EXPECT_LT(ev.median_axis_error_rel, 0.15);
  // Thin objects (signs, poles) keep some excess thickness from the shape
  // prior, and incremental refinements are capped (iterations, observations).
  EXPECT_GE(ev.within_tolerance, 0.55 * ev.matched);
  // Labels: the majority vote undoes the confusions.
  int right = 0, total = 0;
  for (const auto& [id, object] : mapper.objects()) {
    std::map<int64_t, int> counts;
    for (const ObjectObservation& o : object.observations) {
      const Detection& d = stream_->keyframes[static_cast<size_t>(o.keyframe_id / 2)]
                               .cameras[static_cast<size_t>(o.camera)]
                               .detections[static_cast<size_t>(o.detection)];
      if (d.gt && d.gt->instance_id) ++counts[*d.gt->instance_id];
    }
    if (counts.empty()) continue;
    const auto best = std::max_element(counts.begin(), counts.end(),
                                       [](auto& a, auto& b) { return a.second < b.second; });
    ++total;
    right += object.label == stream_->objects[static_cast<size_t>(best->first - 1)].class_name;
    EXPECT_GE(object.label_score, 0.5);
    EXPECT_LE(object.first_seen_ns, object.last_seen_ns);
  }
  EXPECT_GE(right, 0.97 * total);
}

TEST_F(ObjectMapperStreamTest, WeightedScoreAgainstPlainScores) {
  std::map<AssociationScore, Evaluation> results;
  for (const AssociationScore score :
       {AssociationScore::kWeighted, AssociationScore::kIoU, AssociationScore::kWasserstein}) {
    ObjectMapperOptions options = ExactOutlineOptions();
    options.association.score = score;
    results[score] = Evaluate(*stream_, RunMapper(*stream_, options));
    Print(AssociationScoreName(score).c_str(), results[score]);
  }
  // The weighted score must not lose to either plain score. They tie here
  // (0.992 / 0.992 / 0.992, docs/objects.md), hence the tolerance.
  EXPECT_GE(results[AssociationScore::kWeighted].pair_f1 + 3e-3,
            results[AssociationScore::kIoU].pair_f1);
  EXPECT_GE(results[AssociationScore::kWeighted].pair_f1 + 3e-3,
            results[AssociationScore::kWasserstein].pair_f1);
}

TEST_F(ObjectMapperStreamTest, TrackerLinksAloneAreWorse) {
  // Without the geometric stage (every link accepted, nothing re-assigned),
  // identity swaps merge objects: precision drops.
  ObjectMapperOptions options = ExactOutlineOptions();
  options.association.accept_score = 0.0;
  options.association.assign_score = 1.0;
  options.association.relink_score = 1.0;
  const Evaluation naive = Evaluate(*stream_, RunMapper(*stream_, options));
  Print("links only", naive);
  const Evaluation full = Evaluate(*stream_, RunMapper(*stream_, ExactOutlineOptions()));
  EXPECT_GT(full.pair_f1, naive.pair_f1);
}

// A tracker that swaps the ids of two overlapping objects of one class: the
// links then lead to an object the outline still overlaps, so they do not
// fail outright, but the other object explains it clearly better and the
// group moves there. Keeping every link that does not fail (the check
// before link_bonus) leaves the swapped tracks on the wrong objects.
TEST(ObjectMapperSwapTest, SwappedTracksOfOverlappingObjectsMoveBack) {
  StreamOptions stream_options;
  stream_options.identity_swap_rate = 0.0;
  stream_options.overlap_swap_rate = 0.3;
  const Stream stream = MakeStream(stream_options);
  std::printf("stream: %d swaps of overlapping tracks\n", stream.overlap_swaps);
  ASSERT_GT(stream.overlap_swaps, 20);

  const Evaluation checked = Evaluate(stream, RunMapper(stream, ExactOutlineOptions()));
  Print("links checked", checked);
  ObjectMapperOptions kept_options = ExactOutlineOptions();
  kept_options.association.link_bonus = 10.0;
  kept_options.association.relink_score = kept_options.association.assign_score;
  const Evaluation kept = Evaluate(stream, RunMapper(stream, kept_options));
  Print("links kept", kept);
  EXPECT_GT(checked.pair_precision, kept.pair_precision + 0.01);
  EXPECT_GT(checked.pair_f1, kept.pair_f1 + 0.01);
  EXPECT_GE(checked.pair_f1, 0.93);

  // Here, where links go wrong between overlapping objects, the weighted
  // score wins (0.985 against 0.980 and 0.983, docs/objects.md).
  for (const AssociationScore score : {AssociationScore::kIoU, AssociationScore::kWasserstein}) {
    ObjectMapperOptions options = ExactOutlineOptions();
    options.association.score = score;
    const Evaluation plain = Evaluate(stream, RunMapper(stream, options));
    Print(AssociationScoreName(score).c_str(), plain);
    EXPECT_GT(checked.pair_f1, plain.pair_f1 + 1e-3) << AssociationScoreName(score);
  }
}

// Two parked cars, one behind the other and overlapping in the image, seen
// while the rig moves sideways past them; from keyframe 8 the tracker has
// swapped their track ids.
// A detection whose contour is the ellipsoid's exact outline in the camera
// at world_from_cam (64 points) and whose box bounds it.
Detection OutlineDetection(const Ellipsoid& ellipsoid, const CameraModel& camera,
                           const Rigid3d& world_from_cam, const std::string& label) {
  const auto outline = PixelOutline(ellipsoid, camera, world_from_cam, 64);
  EXPECT_TRUE(outline.has_value());
  Detection d;
  d.label = label;
  d.score = 0.9;
  d.bbox = {1e9, 1e9, -1e9, -1e9};
  for (const Eigen::Vector2d& p : outline.value_or(std::vector<Eigen::Vector2d>{})) {
    d.contour.push_back(p);
    d.bbox = {std::min(d.bbox[0], p.x()), std::min(d.bbox[1], p.y()), std::max(d.bbox[2], p.x()),
              std::max(d.bbox[3], p.y())};
  }
  return d;
}

class SwapScene {
 public:
  SwapScene() {
    RigPresetOptions preset;
    preset.preset = "mono";
    rig_ = MakeRigPreset(preset);
    const Rigid3d world_from_cam = rig_.camera(0).body_from_cam;  // keyframe 0: body at the origin
    for (const Eigen::Vector3d& in_cam :
         {Eigen::Vector3d(-0.7, 0.4, 12.0), Eigen::Vector3d(0.5, 0.4, 14.0)}) {
      Ellipsoid car;
      car.center = world_from_cam * in_cam;
      car.semi_axes = Eigen::Vector3d(2.2, 0.9, 0.75);
      cars_.push_back(car);
    }
  }

  // The body pose of keyframe k: 0.4 m further along the camera's x axis each time.
  Rigid3d Pose(int k) const {
    Rigid3d pose = Rigid3d::Identity();
    pose.translation = rig_.camera(0).body_from_cam.rotation * Eigen::Vector3d(0.4 * k, 0.0, 0.0);
    return pose;
  }

  // Detections of the cars in `which` (0, 1) with their track ids; swapped
  // from keyframe 8 on.
  std::vector<CameraPerception> Detections(int k, const std::vector<int>& which) const {
    std::vector<CameraPerception> cameras(1);
    cameras[0].camera_index = 0;
    const Rigid3d world_from_cam = Pose(k) * rig_.camera(0).body_from_cam;
    for (const int car : which) {
      Detection d = OutlineDetection(cars_[static_cast<size_t>(car)], *rig_.camera(0).model,
                                     world_from_cam, "car");
      const bool swapped = k >= 8;
      d.track_id = 1 + (swapped ? 1 - car : car);
      d.view_group = car;
      cameras[0].detections.push_back(std::move(d));
    }
    return cameras;
  }

  const Rig& rig() const { return rig_; }

  // Keyframes 0-7 (before the swap) into `mapper`; the cars' objects.
  std::vector<ObjectId> AddBeforeSwap(ObjectMapper* mapper) const {
    std::vector<ObjectId> object_of(2, kNoObject);
    for (int k = 0; k < 8; ++k) {
      const KeyframeObjectsReport report =
          mapper->AddKeyframe(k, k * 100'000'000LL, Pose(k), rig_, Detections(k, {0, 1}));
      EXPECT_EQ(report.detections.size(), 2u);
      for (size_t car = 0; car < 2 && car < report.detections.size(); ++car) {
        object_of[car] = report.detections[car].object;
      }
    }
    return object_of;
  }

 private:
  Rig rig_;
  std::vector<Ellipsoid> cars_;
};

TEST(ObjectMapperSwapTest, TwoSwappedTracksExchangeTheirObjects) {
  const SwapScene scene;
  for (const double assign_score : {0.7, 0.99}) {  // 0.99: only the exchange moves them
    ObjectMapperOptions options = ExactOutlineOptions();
    options.association.assign_score = assign_score;
    ObjectMapper mapper(options);
    const std::vector<ObjectId> object_of = scene.AddBeforeSwap(&mapper);
    ASSERT_NE(object_of[0], object_of[1]);
    ASSERT_TRUE(mapper.FindObject(object_of[0])->initialized);
    ASSERT_TRUE(mapper.FindObject(object_of[1])->initialized);

    const KeyframeObjectsReport swap = mapper.AddKeyframe(8, 800'000'000LL, scene.Pose(8),
                                                          scene.rig(), scene.Detections(8, {0, 1}));
    EXPECT_EQ(swap.rejected_links, 2) << assign_score;
    EXPECT_EQ(swap.reassigned, 2) << assign_score;
    for (int car = 0; car < 2; ++car) {
      EXPECT_EQ(swap.detections[car].object, object_of[car]) << assign_score << " car " << car;
      EXPECT_EQ(swap.detections[car].stage, AssociationStage::kGeometric);
      EXPECT_TRUE(swap.detections[car].rejected_link);
    }
    // The memory now follows the swapped ids: no further checks needed.
    const KeyframeObjectsReport after = mapper.AddKeyframe(
        9, 900'000'000LL, scene.Pose(9), scene.rig(), scene.Detections(9, {0, 1}));
    EXPECT_EQ(after.rejected_links, 0);
    for (int car = 0; car < 2; ++car) {
      EXPECT_EQ(after.detections[car].object, object_of[car]);
      EXPECT_EQ(after.detections[car].stage, AssociationStage::kMemory);
    }
  }
}

TEST(ObjectMapperSwapTest, ALoneSwappedTrackNeedsAssignScore) {
  // Only the front car is seen when the ids are swapped: its link leads to
  // the other car and fails there, and no group's link leads to the front
  // car's object, so there is nothing to exchange: the group needs
  // assign_score to move back (0.7: it does; 0.99: it starts an object).
  const SwapScene scene;
  for (const double assign_score : {0.7, 0.99}) {
    ObjectMapperOptions options = ExactOutlineOptions();
    options.association.assign_score = assign_score;
    ObjectMapper mapper(options);
    const std::vector<ObjectId> object_of = scene.AddBeforeSwap(&mapper);
    const KeyframeObjectsReport alone =
        mapper.AddKeyframe(8, 800'000'000LL, scene.Pose(8), scene.rig(), scene.Detections(8, {0}));
    ASSERT_EQ(alone.detections.size(), 1u);
    EXPECT_EQ(alone.rejected_links, 1);
    EXPECT_TRUE(alone.detections[0].rejected_link);
    if (assign_score < 0.9) {
      EXPECT_EQ(alone.detections[0].object, object_of[0]);
      EXPECT_EQ(alone.detections[0].stage, AssociationStage::kGeometric);
    } else {
      EXPECT_NE(alone.detections[0].object, object_of[0]);
      EXPECT_NE(alone.detections[0].object, object_of[1]);
      EXPECT_EQ(alone.detections[0].stage, AssociationStage::kNewObject);
    }
  }

  // A detection elsewhere that carries the front car's old id (its link
  // leads to the front car's object, and fails) is no exchange partner: it
  // does not take the back car's object, so the front car may not take
  // its own back below assign_score either.
  ObjectMapperOptions options = ExactOutlineOptions();
  options.association.assign_score = 0.99;
  ObjectMapper mapper(options);
  const std::vector<ObjectId> object_of = scene.AddBeforeSwap(&mapper);
  std::vector<CameraPerception> cameras = scene.Detections(8, {0});
  Detection elsewhere;
  elsewhere.label = "car";
  elsewhere.score = 0.9;
  for (int v = 0; v < 24; ++v) {
    const double t = 2.0 * 3.14159265358979323846 * v / 24;
    elsewhere.contour.emplace_back(60.0 + 12.0 * std::cos(t), 60.0 + 8.0 * std::sin(t));
  }
  elsewhere.bbox = {48.0, 52.0, 72.0, 68.0};
  elsewhere.track_id = 1;  // the front car's id before the swap
  elsewhere.view_group = 7;
  cameras[0].detections.push_back(elsewhere);
  const KeyframeObjectsReport report =
      mapper.AddKeyframe(8, 800'000'000LL, scene.Pose(8), scene.rig(), cameras);
  ASSERT_EQ(report.detections.size(), 2u);
  EXPECT_NE(report.detections[0].object, object_of[0]);
  EXPECT_NE(report.detections[0].object, object_of[1]);
  EXPECT_EQ(report.detections[0].stage, AssociationStage::kNewObject);
  EXPECT_NE(report.detections[1].object, object_of[0]);
}

TEST(ObjectMapperTest, ARevisitedPieceMergesWithTheObjectExplainingItBest) {
  // Two trash bins 0.7 m apart, closer than merge_centre_factor times
  // their smallest semi-axis, seen side by side on two visits with fresh
  // track ids each time; assign_score 1 keeps the second visit's tracks
  // off the first visit's objects, so four pieces reach the merging, and
  // each of the second visit's pieces nests in both bins of the first. The
  // second visit lists the right bin first, so its piece has the lower id
  // of the two: taking pairs in id order would join it with the left bin.
  RigPresetOptions preset;
  preset.preset = "mono";
  const Rig rig = MakeRigPreset(preset);
  const Rigid3d& body_from_cam = rig.camera(0).body_from_cam;
  std::vector<Ellipsoid> bins;
  for (const double x : {-0.35, 0.35}) {
    Ellipsoid bin;
    bin.center = body_from_cam * Eigen::Vector3d(x, 0.4, 8.0);
    bin.semi_axes = Eigen::Vector3d(0.3, 0.3, 0.5);
    bins.push_back(bin);
  }
  ObjectMapperOptions options = ExactOutlineOptions();
  options.association.assign_score = 1.0;
  ObjectMapper mapper(options);
  std::map<std::pair<int, int64_t>, int> bin_of_track;  // (camera, track id) -> bin
  for (int k = 0; k < 12; ++k) {
    const bool second_visit = k >= 6;
    // The first visit passes from x = 0 to 2 m, the second (20 s later)
    // from -2.5 to -0.5 m.
    Rigid3d pose = Rigid3d::Identity();
    const double x = second_visit ? -2.5 + 0.4 * (k - 6) : 0.4 * k;
    pose.translation = body_from_cam.rotation * Eigen::Vector3d(x, 0.0, 0.0);
    std::vector<CameraPerception> cameras(1);
    cameras[0].camera_index = 0;
    const std::vector<int> order = second_visit ? std::vector<int>{1, 0} : std::vector<int>{0, 1};
    for (const int bin : order) {
      Detection d = OutlineDetection(bins[static_cast<size_t>(bin)], *rig.camera(0).model,
                                     pose * body_from_cam, "trash bin");
      d.track_id = (second_visit ? 3 : 1) + bin;
      bin_of_track[{0, *d.track_id}] = bin;
      cameras[0].detections.push_back(std::move(d));
    }
    const int64_t time_ns = k * 100'000'000LL + (second_visit ? 20'000'000'000LL : 0);
    mapper.AddKeyframe(k, time_ns, pose, rig, cameras);
  }
  ASSERT_EQ(mapper.objects().size(), 4u);
  mapper.Optimize();
  ASSERT_EQ(mapper.objects().size(), 2u);
  std::set<int> seen;
  for (const auto& [id, object] : mapper.objects()) {
    std::set<int> held;
    for (const ObjectObservation& o : object.observations) {
      ASSERT_TRUE(o.track_id.has_value());
      held.insert(bin_of_track.at({o.camera, *o.track_id}));
    }
    ASSERT_EQ(held.size(), 1u) << "object " << id << " holds both bins";
    seen.insert(*held.begin());
    EXPECT_EQ(object.observation_count(), 12);
    EXPECT_LT((object.ellipsoid.center - bins[static_cast<size_t>(*held.begin())].center).norm(),
              0.1);
  }
  EXPECT_EQ(seen.size(), 2u);
}

TEST(ObjectMapperTest, AFewOutlinesOfAFarObjectDoNotTakeTheNearOneTheyExplain) {
  // A tree 15 m ahead, seen in 12 keyframes while the camera moves 2.2 m to
  // the side, and a tree three times its size 60 m ahead behind it (hidden
  // by it then), seen in 4 keyframes from 6 m further on, where the near
  // tree is out of sight. The far tree's ellipsoid, predicted onto the
  // near tree's first views, covers much of its outlines (it explains
  // them); the near tree's, on the far tree's views, lies 16 degrees away
  // (it explains none of them). Merging would give the near tree's outlines
  // to the far tree's estimate; merge_min_reverse_score keeps them apart.
  RigPresetOptions preset;
  preset.preset = "mono";
  const Rig rig = MakeRigPreset(preset);
  const Rigid3d& body_from_cam = rig.camera(0).body_from_cam;
  Ellipsoid near_tree;
  near_tree.center = body_from_cam * Eigen::Vector3d(0.0, 0.0, 15.0);
  near_tree.semi_axes = Eigen::Vector3d(1.5, 1.5, 1.5);
  Ellipsoid far_tree;
  far_tree.center = body_from_cam * Eigen::Vector3d(0.0, 0.0, 60.0);
  far_tree.semi_axes = Eigen::Vector3d(5.0, 5.0, 5.0);
  const auto map_with = [&](double min_reverse_score, double max_semi_axis_m) {
    ObjectMapperOptions options = ExactOutlineOptions();
    options.merge_min_reverse_score = min_reverse_score;
    options.max_semi_axis_m = max_semi_axis_m;
    ObjectMapper mapper(options);
    for (int k = 0; k < 16; ++k) {
      const bool far = k >= 12;
      Rigid3d pose = Rigid3d::Identity();
      const double x = far ? 6.0 + 0.2 * (k - 12) : 0.2 * k;
      pose.translation = body_from_cam.rotation * Eigen::Vector3d(x, 0.0, 0.0);
      std::vector<CameraPerception> cameras(1);
      cameras[0].camera_index = 0;
      Detection d = OutlineDetection(far ? far_tree : near_tree, *rig.camera(0).model,
                                     pose * body_from_cam, "tree");
      d.track_id = far ? 2 : 1;
      cameras[0].detections.push_back(std::move(d));
      mapper.AddKeyframe(k, k * 100'000'000LL, pose, rig, cameras);
    }
    EXPECT_EQ(mapper.objects().size(), 2u);
    mapper.Optimize();
    return mapper;
  };
  const ObjectMapper kept_apart = map_with(0.001, ObjectMapperOptions().max_semi_axis_m);
  ASSERT_EQ(kept_apart.objects().size(), 2u);
  for (const auto& [id, object] : kept_apart.objects()) {
    const bool near = object.observation_count() == 12;
    EXPECT_EQ(object.observation_count(), near ? 12 : 4);
    if (near) {
      EXPECT_LT((object.ellipsoid.center - near_tree.center).norm(), 0.2);
    }
  }
  // Without the check the far tree takes the near one's outlines.
  const ObjectMapper merged = map_with(0.0, ObjectMapperOptions().max_semi_axis_m);
  ASSERT_EQ(merged.objects().size(), 1u);
  EXPECT_EQ(merged.objects().begin()->second.observation_count(), 16);
  // A degenerate estimate takes part in no merging: with max_semi_axis_m
  // below the far tree's 5 m, its estimate is degenerate once all its
  // outlines are in, and Optimize() removes it before the merging, so the
  // near tree keeps its own outlines and its place even without the check.
  const ObjectMapper degenerate_far = map_with(0.0, 4.0);
  ASSERT_EQ(degenerate_far.objects().size(), 1u);
  const ObjectLandmark& near = degenerate_far.objects().begin()->second;
  EXPECT_EQ(near.observation_count(), 12);
  EXPECT_LT((near.ellipsoid.center - near_tree.center).norm(), 0.2);
}

TEST(ObjectMapperTest, FragmentsUnderNewTrackIdsAreGathered) {
  // Trees 30 m ahead seen while the camera moves 0.25 m to the side per
  // keyframe, under a new track id every second sighting: pieces of 2
  // outlines each, none with an ellipsoid (3 outlines start one), so the
  // association never joins them and the prune drops each. Gathered by
  // their meeting rays, each tree is one object again.
  RigPresetOptions preset;
  preset.preset = "mono";
  const Rig rig = MakeRigPreset(preset);
  const Rigid3d& body_from_cam = rig.camera(0).body_from_cam;
  OptimizeReport last_report;  // of the last map_with's final Optimize()
  // `tree_at(k)`: the tree seen in keyframe k (one per keyframe);
  // `optimize_at`: also Optimize() after that keyframe (-1: at the end only).
  const auto map_with = [&](const ObjectMapperOptions& options, const auto& tree_at,
                            int optimize_at = -1) {
    ObjectMapper mapper(options);
    for (int k = 0; k < 32; ++k) {
      if (k == optimize_at + 1) mapper.Optimize();
      Rigid3d pose = Rigid3d::Identity();
      pose.translation = body_from_cam.rotation * Eigen::Vector3d(0.25 * k, 0.0, 0.0);
      std::vector<CameraPerception> cameras(1);
      cameras[0].camera_index = 0;
      Detection d =
          OutlineDetection(tree_at(k), *rig.camera(0).model, pose * body_from_cam, "tree");
      // A new id every other sighting of each tree (the tree of keyframe k
      // is seen in every other keyframe).
      d.track_id = 2 * (k / 4) + k % 2;
      cameras[0].detections.push_back(std::move(d));
      mapper.AddKeyframe(k, k * 100'000'000LL, pose, rig, cameras);
    }
    for (const auto& [id, object] : mapper.objects()) {
      EXPECT_FALSE(object.initialized);
      EXPECT_LE(object.observation_count(), 2);
    }
    last_report = mapper.Optimize();
    mapper.Prune(/*final=*/true);
    return mapper;
  };
  // Two trees 8 m apart, each seen in every other keyframe (7.5 m of
  // travel, 14 degrees of parallax).
  std::vector<Ellipsoid> trees(2);
  trees[0].center = body_from_cam * Eigen::Vector3d(-4.0, 0.0, 30.0);
  trees[1].center = body_from_cam * Eigen::Vector3d(4.0, 0.0, 30.0);
  for (Ellipsoid& tree : trees) tree.semi_axes = Eigen::Vector3d(1.5, 1.5, 1.5);
  const auto alternating = [&](int k) { return trees[static_cast<size_t>(k % 2)]; };
  ObjectMapperOptions options = ExactOutlineOptions();
  const ObjectMapper gathered = map_with(options, alternating);
  ASSERT_EQ(gathered.objects().size(), 2u);
  // 16 pieces (8 per tree; those of the last 8 keyframes still live), all
  // gathered, into the two objects.
  EXPECT_EQ(last_report.fragments, 16);
  EXPECT_EQ(last_report.gathered_fragments, 16);
  EXPECT_EQ(last_report.gathered_objects, 2);
  EXPECT_EQ(last_report.degenerate_removed, 0);
  std::set<size_t> found;
  for (const auto& [id, object] : gathered.objects()) {
    EXPECT_EQ(object.observation_count(), 16);
    const size_t t = (object.ellipsoid.center - trees[0].center).norm() <
                             (object.ellipsoid.center - trees[1].center).norm()
                         ? 0
                         : 1;
    found.insert(t);
    EXPECT_LT((object.ellipsoid.center - trees[t].center).norm(), 1.0);
    // Every outline is the tree's own (the keyframe's parity tells whose).
    for (const ObjectObservation& o : object.observations) {
      EXPECT_EQ(static_cast<size_t>(o.keyframe_id % 2), t);
    }
  }
  EXPECT_EQ(found.size(), 2u);
  // Off, or with rays that must span more than they do, nothing is left.
  options.gather_fragments = false;
  EXPECT_TRUE(map_with(options, alternating).objects().empty());
  EXPECT_EQ(last_report.fragments, 0);
  EXPECT_EQ(last_report.gathered_objects, 0);
  options.gather_fragments = true;
  options.gather_min_parallax_deg = 20.0;
  EXPECT_TRUE(map_with(options, alternating).objects().empty());
  options.gather_min_parallax_deg = ObjectMapperOptions().gather_min_parallax_deg;
  options.gather_min_observations = 17;
  EXPECT_TRUE(map_with(options, alternating).objects().empty());
  // Optimize() mid-run (after keyframe 15, when the first fragments have
  // been pruned and the rays so far span 7 degrees, short of the 10
  // asked): the fragments that do not meet yet are kept for the end,
  // where the rays span 14 degrees and all 16 outlines of each tree meet.
  options = ExactOutlineOptions();
  options.gather_min_parallax_deg = 10.0;
  const ObjectMapper twice = map_with(options, alternating, 15);
  ASSERT_EQ(twice.objects().size(), 2u);
  for (const auto& [id, object] : twice.objects()) EXPECT_EQ(object.observation_count(), 16);
}

TEST(ObjectMapperTest, SightRaysMeetWhereTheyPoint) {
  // Rays from cameras 10 m apart on a line towards a point 30 m off it,
  // each with an outline of 1 m at the point's depth (angular size 1 m /
  // distance).
  const Eigen::Vector3d target(2.0, 30.0, 1.0);
  const auto ray_from = [&](const Eigen::Vector3d& origin, double size_m,
                            const Eigen::Vector3d& aim) {
    SightRay r;
    r.origin = origin;
    r.direction = (aim - origin).normalized();
    r.size = size_m / (aim - origin).norm();
    return r;
  };
  std::vector<SightRay> rays;
  for (int i = 0; i < 5; ++i) {
    rays.push_back(ray_from(Eigen::Vector3d(2.5 * i - 5.0, 0.0, 0.0), 1.0, target));
  }
  ObjectMapperOptions options;
  const std::optional<RayMeeting> exact = MeetSightRays(rays, options);
  ASSERT_TRUE(exact.has_value());
  EXPECT_LT((exact->point - target).norm(), 1e-9);
  EXPECT_LT(exact->offset, 1e-9);
  // One ray aimed 0.3 m beside it: within half an outline, and the mean
  // offset grows.
  rays[2] = ray_from(rays[2].origin, 1.0, target + Eigen::Vector3d(0.3, 0.0, 0.0));
  const std::optional<RayMeeting> near = MeetSightRays(rays, options);
  ASSERT_TRUE(near.has_value());
  EXPECT_LT((near->point - target).norm(), 0.1);
  EXPECT_GT(near->offset, 0.03);
  EXPECT_LT(near->offset, 0.1);
  // ... 1 m beside it: more than half an outline off.
  rays[2] = ray_from(rays[2].origin, 1.0, target + Eigen::Vector3d(1.0, 0.0, 0.0));
  EXPECT_FALSE(MeetSightRays(rays, options).has_value());
  options.gather_max_offset = 2.0;
  EXPECT_TRUE(MeetSightRays(rays, options).has_value());
  options = ObjectMapperOptions();
  rays[2] = ray_from(rays[2].origin, 1.0, target);
  // An outline three times the others' size at that depth: another object.
  rays[4] = ray_from(rays[4].origin, 3.0, target);
  EXPECT_FALSE(MeetSightRays(rays, options).has_value());
  options.gather_max_size_ratio = 3.5;
  EXPECT_TRUE(MeetSightRays(rays, options).has_value());
  rays[4] = ray_from(rays[4].origin, 1.0, target);
  // The rays span 18.8 degrees; asked for more, they are too parallel.
  options.gather_min_parallax_deg = 19.5;
  EXPECT_FALSE(MeetSightRays(rays, options).has_value());
  options.gather_min_parallax_deg = 18.5;
  EXPECT_TRUE(MeetSightRays(rays, options).has_value());
  // Beyond max_range_m of a camera, or behind them: no meeting.
  options = ObjectMapperOptions();
  options.max_range_m = 30.0;
  EXPECT_FALSE(MeetSightRays(rays, options).has_value());
  std::vector<SightRay> behind = rays;
  for (SightRay& r : behind) r.direction = -r.direction;
  EXPECT_FALSE(MeetSightRays(behind, ObjectMapperOptions()).has_value());
  // One ray or none: nothing to meet.
  EXPECT_FALSE(MeetSightRays({rays[0]}, ObjectMapperOptions()).has_value());
  EXPECT_FALSE(MeetSightRays({}, ObjectMapperOptions()).has_value());
}

TEST(ObjectMapperTest, TheFinalPruneRemovesObjectsBeyondTheRange) {
  // Two trees 50 and 100 m ahead, each seen in 8 keyframes while the camera
  // moves 7 m to the side: exact outlines place both. The final prune keeps
  // the one within max_range_m (80 m) of a keyframe.
  RigPresetOptions preset;
  preset.preset = "mono";
  const Rig rig = MakeRigPreset(preset);
  const Rigid3d& body_from_cam = rig.camera(0).body_from_cam;
  std::vector<Ellipsoid> trees(2);
  trees[0].center = body_from_cam * Eigen::Vector3d(-4.0, 0.0, 50.0);
  trees[1].center = body_from_cam * Eigen::Vector3d(4.0, 0.0, 100.0);
  for (Ellipsoid& tree : trees) tree.semi_axes = Eigen::Vector3d(3.0, 3.0, 3.0);
  const auto map_with = [&](double max_range_m) {
    ObjectMapperOptions options = ExactOutlineOptions();
    options.max_range_m = max_range_m;
    ObjectMapper mapper(options);
    for (int k = 0; k < 8; ++k) {
      Rigid3d pose = Rigid3d::Identity();
      pose.translation = body_from_cam.rotation * Eigen::Vector3d(1.0 * k, 0.0, 0.0);
      std::vector<CameraPerception> cameras(1);
      cameras[0].camera_index = 0;
      for (int t = 0; t < 2; ++t) {
        Detection d = OutlineDetection(trees[static_cast<size_t>(t)], *rig.camera(0).model,
                                       pose * body_from_cam, "tree");
        d.track_id = t;
        cameras[0].detections.push_back(std::move(d));
      }
      mapper.AddKeyframe(k, k * 100'000'000LL, pose, rig, cameras);
    }
    mapper.Optimize();
    mapper.Prune(/*final=*/true);
    std::vector<double> distances;  // from the world origin, nearest first
    for (const auto& [id, object] : mapper.objects()) {
      distances.push_back(object.ellipsoid.center.norm());
    }
    std::sort(distances.begin(), distances.end());
    return distances;
  };
  const std::vector<double> kept = map_with(0.0);
  ASSERT_EQ(kept.size(), 2u);
  EXPECT_NEAR(kept[0], trees[0].center.norm(), 2.0);
  EXPECT_NEAR(kept[1], trees[1].center.norm(), 4.0);
  const std::vector<double> pruned = map_with(80.0);
  ASSERT_EQ(pruned.size(), 1u);
  EXPECT_NEAR(pruned[0], trees[0].center.norm(), 2.0);
}

TEST(ObjectMapperTest, AFewUnexplainedOutlinesDoNotRemoveAWellFittedObject) {
  // A pole 10 m ahead, seen whole from 12 keyframes and then, under the
  // same track id, only its top (the rest hidden, no side marked cut) from
  // 5 more. Those thin outlines' errors relative to their size dominate the
  // root mean square; the end-of-run prune judges the median, which the
  // whole views keep small.
  RigPresetOptions preset;
  preset.preset = "mono";
  const Rig rig = MakeRigPreset(preset);
  const Rigid3d body_from_cam = rig.camera(0).body_from_cam;
  Ellipsoid pole;  // long along the camera's y axis (down in the image)
  pole.center = body_from_cam * Eigen::Vector3d(0.0, 0.0, 10.0);
  pole.rotation = body_from_cam.rotation;
  pole.semi_axes = Eigen::Vector3d(0.12, 2.0, 0.12);
  Ellipsoid top = pole;
  top.center = body_from_cam * Eigen::Vector3d(0.0, -1.75, 10.0);
  top.semi_axes = Eigen::Vector3d(0.12, 0.25, 0.12);
  const auto pose = [&](int k) {
    Rigid3d p = Rigid3d::Identity();
    p.translation = body_from_cam.rotation * Eigen::Vector3d(0.4 * (k - 8), 0.0, 0.0);
    return p;
  };
  const auto detections = [&](int k, const Ellipsoid& seen) {
    std::vector<CameraPerception> cameras(1);
    cameras[0].camera_index = 0;
    Detection d =
        OutlineDetection(seen, *rig.camera(0).model, pose(k) * body_from_cam, "street lamp");
    d.track_id = 1;
    cameras[0].detections.push_back(std::move(d));
    return cameras;
  };
  const auto run = [&](const ObjectMapperOptions& options) {
    ObjectMapper mapper(options);
    for (int k = 0; k < 17; ++k) {
      const KeyframeObjectsReport report = mapper.AddKeyframe(k, k * 100'000'000LL, pose(k), rig,
                                                              detections(k, k < 12 ? pole : top));
      EXPECT_EQ(report.detections.size(), 1u);
    }
    mapper.Optimize();
    mapper.Prune(/*final=*/true);
    return mapper;
  };
  ObjectMapperOptions options = ExactOutlineOptions();
  options.association.accept_score = 1e-6;  // keep the tracker's link to the tops
  const ObjectMapper mapper = run(options);
  ASSERT_EQ(mapper.objects().size(), 1u);
  const ObjectLandmark& object = mapper.objects().begin()->second;
  EXPECT_EQ(object.observation_count(), 17);
  EXPECT_GT(object.relative_rms, options.max_relative_rms);  // the old test removed it
  EXPECT_LT(object.relative_median, 0.5);
  EXPECT_LT((object.ellipsoid.center - pole.center).norm(), 0.5);
  // The median is what the end of the run judges: below it the object goes.
  options.max_relative_median = 0.5 * object.relative_median;
  EXPECT_TRUE(run(options).objects().empty());
}

TEST_F(ObjectMapperStreamTest, PoseUpdatesMoveObjectsAndGraphExport) {
  ObjectMapper mapper = RunMapper(*stream_, ExactOutlineOptions());
  ASSERT_FALSE(mapper.objects().empty());
  // Shift every keyframe by 2 m east: after re-optimization the objects move too.
  std::map<ObjectId, Eigen::Vector3d> before;
  for (const auto& [id, object] : mapper.objects()) before[id] = object.ellipsoid.center;
  std::map<int64_t, Rigid3d> shifted;
  for (const auto& kf : stream_->keyframes) {
    Rigid3d pose = kf.world_from_body;
    pose.translation.x() += 2.0;
    shifted[kf.id] = pose;
  }
  mapper.UpdateKeyframePoses(shifted);
  // Moved poses leave the centre covariances stale until the next Optimize().
  for (const auto& [id, object] : mapper.objects()) EXPECT_FALSE(object.centre_covariance) << id;
  mapper.Optimize();
  std::vector<double> moved;
  for (const auto& [id, object] : mapper.objects()) {
    if (before.count(id) != 0) moved.push_back(object.ellipsoid.center.x() - before[id].x());
  }
  ASSERT_FALSE(moved.empty());
  EXPECT_NEAR(Median(moved), 2.0, 0.05);

  // Scene graph: one object node per landmark, observation edges from keyframes.
  SceneGraph graph;
  IdGenerator ids(42);
  std::map<int64_t, NodeId> keyframe_nodes;
  for (const auto& kf : stream_->keyframes) {
    KeyframeAttributes attributes;
    attributes.map_from_body = kf.world_from_body;
    attributes.timestamp_ns = kf.timestamp_ns;
    const NodeId node = graph.NewNodeId(ids);
    graph.AddNode(Node(node, attributes));
    keyframe_nodes[kf.id] = node;
  }
  ObjectNodeIds object_nodes;
  const size_t written =
      WriteObjectsToSceneGraph(mapper, keyframe_nodes, kInvalidNodeId, ids, &object_nodes, &graph);
  EXPECT_EQ(written, graph.CountOfType(NodeType::kObject));
  EXPECT_GT(written, 10u);
  size_t edges = 0;
  for (const auto& [object_id, node_id] : object_nodes) {
    const Node& node = graph.GetNode(node_id);
    const ObjectAttributes& attributes = node.As<ObjectAttributes>();
    const ObjectLandmark* landmark = mapper.FindObject(object_id);
    ASSERT_NE(landmark, nullptr);
    EXPECT_EQ(attributes.label, landmark->label);
    EXPECT_EQ(attributes.observation_count, landmark->observation_count());
    const nlohmann::json& written_observations = node.metadata["observations"];
    ASSERT_EQ(written_observations.size(), landmark->observations.size());
    for (size_t k = 0; k < written_observations.size(); ++k) {
      EXPECT_EQ(written_observations[k]["outlier"].get<bool>(), landmark->observations[k].outlier);
      EXPECT_EQ(written_observations[k]["truncated"].get<bool>(),
                landmark->observations[k].truncated);
    }
    // Optimize() left every written object its centre covariance, and the
    // node carries it with its largest sigma.
    ASSERT_TRUE(landmark->centre_covariance) << object_id;
    const nlohmann::json& covariance = node.metadata["centre_covariance"];
    ASSERT_EQ(covariance.size(), 3u);
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) {
        EXPECT_EQ(covariance[r][c].get<double>(), (*landmark->centre_covariance)(r, c));
      }
    }
    const double largest =
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(*landmark->centre_covariance)
            .eigenvalues()
            .maxCoeff();
    EXPECT_GT(largest, 0.0);
    EXPECT_NEAR(node.metadata["centre_sigma_m"].get<double>(), std::sqrt(largest), 1e-12);
    int64_t weight = 0;
    for (const Edge* edge : graph.EdgesOf(node_id, EdgeType::kObservation)) {
      EXPECT_EQ(edge->target, node_id);
      weight += static_cast<int64_t>(edge->weight);
      ++edges;
    }
    EXPECT_EQ(weight, landmark->observation_count());
  }
  EXPECT_GT(edges, written);
  // Writing again keeps node ids; pruned objects leave.
  const std::map<ObjectId, NodeId> first = object_nodes;
  WriteObjectsToSceneGraph(mapper, keyframe_nodes, kInvalidNodeId, ids, &object_nodes, &graph);
  EXPECT_EQ(first, object_nodes);
  ObjectGraphOptions strict;
  strict.min_observations = 1000000;
  EXPECT_EQ(WriteObjectsToSceneGraph(mapper, keyframe_nodes, kInvalidNodeId, ids, &object_nodes,
                                     &graph, strict),
            0u);
  EXPECT_EQ(graph.CountOfType(NodeType::kObject), 0u);
}

// Detections' embeddings: one per object fused from its own, written with
// the map's model; a detection of another dimension keeps none; a map that
// holds another model's vectors keeps them and the objects get none.
TEST_F(ObjectMapperStreamTest, FusesDetectionEmbeddingsIntoTheObjects) {
  constexpr int kDimension = 16;
  // Each instance's own direction, with view noise; false positives random.
  std::mt19937 random(11);
  std::normal_distribution<float> normal(0.0f, 0.05f);
  std::map<int64_t, std::vector<float>> truth;
  Stream stream = *stream_;
  size_t odd = 0;
  for (StreamKeyframe& kf : stream.keyframes) {
    for (CameraPerception& camera : kf.cameras) {
      for (Detection& d : camera.detections) {
        const int64_t id = d.gt && d.gt->instance_id ? *d.gt->instance_id : -1;
        std::vector<float>& base = truth[id];
        if (base.empty()) {
          std::normal_distribution<float> unit(0.0f, 1.0f);
          for (int i = 0; i < kDimension; ++i) base.push_back(unit(random));
        }
        d.embedding = base;
        for (float& v : d.embedding) v += normal(random);
        // Every 50th detection comes from a producer of another dimension.
        if (++odd % 50 == 0) d.embedding.resize(kDimension - 3);
      }
    }
  }
  ObjectMapper mapper;
  for (const StreamKeyframe& kf : stream.keyframes) {
    mapper.AddKeyframe(kf.id, kf.timestamp_ns, kf.world_from_body, stream.rig, kf.cameras);
  }
  mapper.Optimize();
  mapper.Prune(true);
  EXPECT_EQ(mapper.embedding_dimension(), kDimension);
  EXPECT_GT(mapper.embedding_mismatches(), 0);
  size_t checked = 0;
  for (const auto& [id, object] : mapper.objects()) {
    for (const ObjectObservation& o : object.observations) {
      if (o.embedding) {
        EXPECT_EQ(o.embedding->size(), static_cast<size_t>(kDimension));
        double norm2 = 0.0;
        for (const float v : *o.embedding) norm2 += static_cast<double>(v) * v;
        EXPECT_NEAR(norm2, 1.0, 1e-5);
      }
    }
    const FusedEmbedding fused = mapper.ObjectEmbedding(object);
    ASSERT_EQ(fused.embedding.size(), static_cast<size_t>(kDimension));
    // The fused vector is one instance's, not a false positive's nor a blend.
    ++checked;
    double best = -2.0;
    int64_t nearest = -2;
    for (const auto& [instance, base] : truth) {
      const double c = EmbeddingCosine(fused.embedding, base);
      if (c > best) {
        best = c;
        nearest = instance;
      }
    }
    EXPECT_GT(best, 0.98) << "object " << id;
    EXPECT_GE(nearest, 1) << "object " << id << ": nearest to false positives";
  }
  EXPECT_GT(checked, 10u);

  SceneGraph graph;
  IdGenerator ids(7);
  ObjectNodeIds nodes;
  ObjectGraphOptions options;
  options.embedding_model = "test-encoder";
  ObjectWriteStats stats;
  WriteObjectsToSceneGraph(mapper, {}, kInvalidNodeId, ids, &nodes, &graph, options, &stats);
  EXPECT_GT(stats.objects, 10u);
  EXPECT_EQ(stats.embeddings, stats.objects);
  EXPECT_TRUE(stats.embedding_problem.empty());
  ASSERT_TRUE(graph.embedding_model());
  EXPECT_EQ(*graph.embedding_model(), (EmbeddingModel{"test-encoder", kDimension}));
  for (const auto& [object_id, node_id] : nodes) {
    const Node& node = graph.GetNode(node_id);
    EXPECT_EQ(node.embedding.size(), static_cast<size_t>(kDimension));
    const FusedEmbedding fused = mapper.ObjectEmbedding(*mapper.FindObject(object_id));
    EXPECT_EQ(node.metadata["embedding_observations"], fused.used);
    EXPECT_EQ(node.metadata["embedding_outliers"], fused.outliers);
    EXPECT_NEAR(node.metadata["embedding_consistency"].get<double>(), fused.mean_cosine, 1e-12);
  }
  // Without a model name: no embeddings.
  SceneGraph plain;
  ObjectNodeIds plain_nodes;
  WriteObjectsToSceneGraph(mapper, {}, kInvalidNodeId, ids, &plain_nodes, &plain, {}, &stats);
  EXPECT_EQ(stats.embeddings, 0u);
  EXPECT_FALSE(plain.embedding_model());
  // A map holding another model's vectors keeps them; the objects get none.
  SceneGraph other;
  other.SetEmbeddingModel({"other-encoder", 4});
  Node holder(other.NewNodeId(ids), ObjectAttributes{});
  holder.embedding = {1.0f, 0.0f, 0.0f, 0.0f};
  other.AddNode(holder);
  ObjectNodeIds other_nodes;
  WriteObjectsToSceneGraph(mapper, {}, kInvalidNodeId, ids, &other_nodes, &other, options, &stats);
  EXPECT_GT(stats.objects, 10u);
  EXPECT_EQ(stats.embeddings, 0u);
  EXPECT_NE(stats.embedding_problem.find("other-encoder"), std::string::npos)
      << stats.embedding_problem;
  EXPECT_EQ(*other.embedding_model(), (EmbeddingModel{"other-encoder", 4}));
}

TEST_F(ObjectMapperStreamTest, ReportsStagesAndKeepsPoints) {
  // Map points inside each true detection: a few points on the object's
  // surface with ids derived from the instance.
  ObjectMapper mapper;
  int memory = 0, geometric = 0, created = 0, rejected = 0;
  for (const testing::StreamKeyframe& kf : stream_->keyframes) {
    PointsInDetections points(kf.cameras.size());
    for (size_t c = 0; c < kf.cameras.size(); ++c) {
      for (const Detection& d : kf.cameras[c].detections) {
        DetectionPoints inside;
        if (d.gt && d.gt->instance_id) {
          const synthetic::WorldObject& gt = stream_->objects[*d.gt->instance_id - 1];
          for (int k = 0; k < 4; ++k) {
            const double t = 1.7 * k + 0.3 * static_cast<double>(kf.id);
            const Eigen::Vector3d unit(std::cos(t), std::sin(t), 0.3 * std::sin(2 * t));
            inside.ids.push_back(*d.gt->instance_id * 1000 + (kf.id + k) % 40);
            inside.positions.push_back(gt.center +
                                       gt.rotation * unit.normalized().cwiseProduct(gt.semi_axes));
          }
        }
        points[c].push_back(inside);
      }
    }
    const KeyframeObjectsReport report = mapper.AddKeyframe(
        kf.id, kf.timestamp_ns, kf.world_from_body, stream_->rig, kf.cameras, &points);
    for (const DetectionAssociation& d : report.detections) {
      memory += d.stage == AssociationStage::kMemory;
      geometric += d.stage == AssociationStage::kGeometric;
      created += d.stage == AssociationStage::kNewObject;
      rejected += d.rejected_link;
    }
  }
  mapper.Optimize();
  std::printf("stages: memory %d geometric %d new %d, rejected links %d\n", memory, geometric,
              created, rejected);
  EXPECT_GT(memory, 10 * geometric);  // the memory answers most detections
  EXPECT_GT(geometric, 20);           // switches and re-entries are re-identified
  EXPECT_GT(rejected, 5);             // identity swaps are caught
  // Points: every object of a true instance holds that instance's point ids
  // only, and its centroid sits near the object.
  int with_points = 0;
  int consistent = 0;
  for (const auto& [id, object] : mapper.objects()) {
    if (object.points.empty()) continue;
    ++with_points;
    std::map<int64_t, int> owners;
    for (const auto& [point, position] : object.points) ++owners[point / 1000];
    const auto majority = std::max_element(owners.begin(), owners.end(),
                                           [](auto& a, auto& b) { return a.second < b.second; });
    const synthetic::WorldObject& gt = stream_->objects[majority->first - 1];
    // A wrongly associated detection brings its points along: most objects
    // stay clean and their centroid sits on the object.
    if (majority->second >= 0.9 * static_cast<double>(object.points.size()) &&
        (*object.PointCentroid() - gt.center).norm() < gt.semi_axes.maxCoeff()) {
      ++consistent;
    }
  }
  EXPECT_GE(consistent, 0.9 * with_points);
  EXPECT_GT(with_points, 30);
  // Moved points move the centroid.
  const ObjectLandmark& some = mapper.objects().begin()->second;
  if (!some.points.empty()) {
    std::map<int64_t, Eigen::Vector3d> moved;
    for (const auto& [point, position] : some.points)
      moved[point] = position + Eigen::Vector3d(0, 0, 1);
    const Eigen::Vector3d before = *some.PointCentroid();
    mapper.UpdatePointPositions(moved);
    EXPECT_NEAR((*mapper.objects().begin()->second.PointCentroid() - before).z(), 1.0, 1e-9);
  }
}

// A detection whose box another one overlaps from in front (reaching lower
// in an upright camera) has those sides marked cut; the one in front and a
// detection apart have none.
TEST_F(ObjectMapperStreamTest, OccludedSidesAreMarked) {
  const auto rectangle = [](double x0, double y0, double x1, double y1) {
    Detection d;
    d.label = "car";
    d.score = 0.9;
    d.bbox = {x0, y0, x1, y1};
    d.contour = {{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}};
    return d;
  };
  std::vector<CameraPerception> cameras(1);
  cameras[0].camera_index = 0;  // the front camera, upright
  cameras[0].detections = {rectangle(300, 200, 340, 240), rectangle(320, 210, 380, 260),
                           rectangle(100, 200, 140, 240), rectangle(500, 200, 540, 240),
                           rectangle(480, 190, 520, 250)};
  ObjectMapper mapper;
  mapper.AddKeyframe(0, 0, Rigid3d::Identity(), stream_->rig, cameras);
  std::map<int, int> sides;
  for (const auto& [id, object] : mapper.objects()) {
    for (const ObjectObservation& o : object.observations) sides[o.detection] = o.cut_sides;
  }
  ASSERT_EQ(sides.size(), 5u);
  EXPECT_EQ(sides[0], kCutRight | kCutBottom);
  EXPECT_EQ(sides[1], 0);
  EXPECT_EQ(sides[2], 0);
  EXPECT_EQ(sides[3], kCutLeft | kCutTop | kCutBottom);  // the 4th covers its left part, top to bottom
  EXPECT_EQ(sides[4], 0);
  ObjectMapperOptions off;
  off.occlusion_passes = 0;
  ObjectMapper plain(off);
  plain.AddKeyframe(0, 0, Rigid3d::Identity(), stream_->rig, cameras);
  for (const auto& [id, object] : plain.objects()) {
    for (const ObjectObservation& o : object.observations) EXPECT_EQ(o.cut_sides, 0);
  }
  off.occlusion_passes = -1;
  EXPECT_THROW(off.Check(), InputError);
}

// Objects are estimated in parallel; each estimation is the object's
// own, so the map does not depend on the thread count.
TEST_F(ObjectMapperStreamTest, ThreadCountDoesNotChangeTheMap) {
  ObjectMapperOptions one = ExactOutlineOptions();
  one.threads = 1;
  ObjectMapperOptions three = one;
  three.threads = 3;
  const ObjectMapper a = RunMapper(*stream_, one);
  const ObjectMapper b = RunMapper(*stream_, three);
  ASSERT_EQ(a.objects().size(), b.objects().size());
  ASSERT_GT(a.objects().size(), 5u);
  for (const auto& [id, object] : a.objects()) {
    const ObjectLandmark* other = b.FindObject(id);
    ASSERT_NE(other, nullptr) << id;
    EXPECT_EQ(object.observations.size(), other->observations.size());
    EXPECT_EQ(object.ellipsoid.center, other->ellipsoid.center) << id;
    EXPECT_EQ(object.ellipsoid.semi_axes, other->ellipsoid.semi_axes) << id;
  }
  ObjectMapperOptions bad;
  bad.threads = -1;
  EXPECT_THROW(bad.Check(), InputError);
}

TEST(ObjectMapperTest, OptionsAndBadInput) {
  ObjectMapperOptions options;
  options.association.wasserstein_scale = 0.0;
  EXPECT_THROW(ObjectMapper{options}, InputError);
  options = ObjectMapperOptions{};
  options.min_init_observations = 1;
  EXPECT_THROW(options.Check(), InputError);
  auto message = [](const ObjectMapperOptions& o) {
    try {
      o.Check();
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  options = ObjectMapperOptions{};
  options.association.link_bonus = -0.1;
  EXPECT_NE(message(options).find("association.link_bonus"), std::string::npos);
  options.association.link_bonus = std::nan("");
  EXPECT_NE(message(options).find("association.link_bonus"), std::string::npos);
  options = ObjectMapperOptions{};
  options.association.relink_score = 1.5;
  EXPECT_NE(message(options).find("association.relink_score"), std::string::npos);
  options = ObjectMapperOptions{};
  options.max_relative_median = std::nan("");
  EXPECT_NE(message(options).find("max_relative_median"), std::string::npos);
  options.max_relative_median = 0.0;
  EXPECT_NE(message(options).find("max_relative_median"), std::string::npos);
  options = ObjectMapperOptions{};
  options.point_min_views = 0;
  EXPECT_NE(message(options).find("point_min_views"), std::string::npos);
  options = ObjectMapperOptions{};
  options.point_min_inside_share = 1.5;
  EXPECT_NE(message(options).find("point_min_inside_share"), std::string::npos);
  options = ObjectMapperOptions{};
  options.merge_centre_factor = std::numeric_limits<double>::infinity();
  EXPECT_NE(message(options).find("merge_centre_factor"), std::string::npos);
  // The memory horizon becomes integer nanoseconds: an unbounded one is refused.
  options = ObjectMapperOptions{};
  options.association.memory_horizon_s = std::numeric_limits<double>::infinity();
  EXPECT_NE(message(options).find("association.memory_horizon_s"), std::string::npos);
  options.association.memory_horizon_s = 1e9;
  EXPECT_EQ(message(options), "no error");
  // The default size priors are valid and plausible (a car is larger than
  // a bench, a truck than a car); a bad one names its label.
  options = ObjectMapperOptions{};
  EXPECT_NO_THROW(options.Check());
  EXPECT_NEAR(options.size_priors.at("car").semi_axis_m, std::cbrt(2.25 * 0.9 * 0.75), 1e-9);
  EXPECT_GT(options.size_priors.at("car").semi_axis_m, options.size_priors.at("bench").semi_axis_m);
  EXPECT_GT(options.size_priors.at("truck").semi_axis_m, options.size_priors.at("car").semi_axis_m);
  // Aspects: a car is flat and long, a lamp a pole, a sign a plate, a tree
  // has none (plants grow to no standard shape).
  EXPECT_NEAR(options.size_priors.at("car").log_aspect, std::log(1.5 / std::sqrt(4.5 * 1.8)), 1e-9);
  EXPECT_NEAR(options.size_priors.at("car").log_horizontal_aspect, std::log(2.5), 1e-9);
  EXPECT_GT(options.size_priors.at("street lamp").log_aspect, 2.5);
  EXPECT_NEAR(options.size_priors.at("street lamp").log_horizontal_aspect, 0.0, 1e-12);
  EXPECT_GT(options.size_priors.at("traffic sign").log_horizontal_aspect, 1.9);
  EXPECT_EQ(options.size_priors.at("tree").log_aspect, 0.0);
  EXPECT_EQ(options.size_priors.at("tree").log_horizontal_aspect, 0.0);
  options.size_priors["bench"].log_horizontal_aspect = -1.0;
  try {
    options.Check();
    ADD_FAILURE() << "a negative horizontal aspect was accepted";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("size_priors.bench"), std::string::npos);
    EXPECT_NE(std::string(error.what()).find("aspects"), std::string::npos);
  }
  options = ObjectMapperOptions{};
  options.size_priors["car"].log_sigma = 0.0;
  try {
    options.Check();
    ADD_FAILURE() << "a zero spread was accepted";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("size_priors.car"), std::string::npos);
  }
  ObjectMapper mapper;
  RigPresetOptions preset;
  preset.preset = "mono";
  const Rig rig = MakeRigPreset(preset);
  std::vector<CameraPerception> cameras(1);
  cameras[0].camera_index = 3;  // not in a one-camera rig
  cameras[0].detections.emplace_back();
  EXPECT_THROW(mapper.AddKeyframe(0, 0, Rigid3d::Identity(), rig, cameras), InputError);
  EXPECT_EQ(ParseAssociationScore("iou"), AssociationScore::kIoU);
  EXPECT_FALSE(ParseAssociationScore("nope"));
}

}  // namespace
}  // namespace mcoo::objects
