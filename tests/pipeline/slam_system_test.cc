// End-to-end tests of the SLAM pipeline on short synthetic sequences, scored
// against the world's ground truth.
#include "slam/pipeline/slam_system.h"

#include <gtest/gtest.h>

#include <functional>
#include <fstream>

#include <nlohmann/json.hpp>

#include "graph/util/error.h"
#include "pipeline/pipeline_test_util.h"
#include "slam/pipeline/run_evaluation.h"
#include "test_util.h"

namespace mcoo {
namespace {

constexpr int kFrames = 40;

struct RunOutcome {
  Trajectory trajectory;
  RunAccuracy accuracy;
  size_t frames = 0;
  size_t tracked = 0;
  size_t keyframes = 0;
  size_t points = 0;
  std::vector<std::string> invariant_violations;
};

// Runs SLAM over the sequence; `edit` may change (or drop, by returning
// false) each multi-frame before tracking.
RunOutcome RunSlam(const std::filesystem::path& sequence, bool async,
               const std::function<bool(MultiFrame*)>& edit = {}) {
  std::unique_ptr<SequenceReader> reader = OpenSequence(sequence);
  SlamOptions options;
  options.mapping.async = async;
  SlamSystem slam(reader->rig(), options);
  RunOutcome outcome;
  while (std::optional<MultiFrame> frame = reader->Next()) {
    if (edit && !edit(&*frame)) continue;
    const FrameResult result = slam.Track(*frame);
    ++outcome.frames;
    outcome.tracked += result.state == TrackingState::kTracking ? 1 : 0;
  }
  slam.Finish();
  outcome.trajectory = slam.FrameTrajectory();
  outcome.keyframes = slam.map().keyframes().size();
  outcome.points = slam.map().points().size();
  outcome.invariant_violations = slam.map().CheckInvariants();
  const std::optional<Trajectory> ground_truth = ReadSequenceGroundTruth(*reader);
  EXPECT_TRUE(ground_truth.has_value());
  outcome.accuracy = EvaluateRun(*ground_truth, outcome.trajectory, reader->rig().size() > 1);
  return outcome;
}

void ExpectAccurate(const RunOutcome& outcome, double max_percent, double max_scale_error) {
  EXPECT_EQ(outcome.tracked, outcome.frames);
  EXPECT_EQ(outcome.trajectory.size(), outcome.frames);
  EXPECT_GT(outcome.accuracy.path_length_m, 15.0);
  EXPECT_LE(outcome.accuracy.ate_percent_of_path, max_percent)
      << "ATE " << outcome.accuracy.ate_rmse_m << " m over " << outcome.accuracy.path_length_m
      << " m";
  EXPECT_LE(outcome.accuracy.scale_error, max_scale_error);
  EXPECT_TRUE(outcome.invariant_violations.empty()) << outcome.invariant_violations.front();
}

TEST(SlamSystem, Surround4SyncMeetsTheAccuracyTarget) {
  const RunOutcome outcome = RunSlam(testing::Surround4Sequence(kFrames), false);
  ExpectAccurate(outcome, 0.5, 0.01);
  EXPECT_GE(outcome.keyframes, 5u);
  EXPECT_GE(outcome.points, 1000u);
}

// `mcoo run --sync` promises repeatable results: the same sequence gives the
// same trajectory bit for bit, whatever the heap looked like before.
TEST(SlamSystem, SyncMappingIsRepeatableBitForBit) {
  const RunOutcome first = RunSlam(testing::Surround4Sequence(kFrames), false);
  for (uint64_t trial = 0; trial < 2; ++trial) {
    const std::vector<std::vector<char>> holes = testing::HeapHoles(trial);
    const RunOutcome again = RunSlam(testing::Surround4Sequence(kFrames), false);
    ASSERT_EQ(again.trajectory.size(), first.trajectory.size());
    for (size_t i = 0; i < first.trajectory.size(); ++i) {
      const Rigid3d& a = first.trajectory.poses[i].world_from_body;
      const Rigid3d& b = again.trajectory.poses[i].world_from_body;
      ASSERT_EQ(a.translation, b.translation) << "trial " << trial << ", frame " << i;
      ASSERT_EQ(a.rotation.coeffs(), b.rotation.coeffs()) << "trial " << trial << ", frame " << i;
    }
    EXPECT_EQ(again.points, first.points);
  }
}

TEST(SlamSystem, Surround4AsyncMapping) {
  const RunOutcome outcome = RunSlam(testing::Surround4Sequence(kFrames), true);
  ExpectAccurate(outcome, 0.5, 0.01);
}

TEST(SlamSystem, StereoPinholePair) {
  const RunOutcome outcome = RunSlam(testing::PresetSequence("stereo", kFrames), false);
  ExpectAccurate(outcome, 0.5, 0.01);
}

TEST(SlamSystem, KeepsTrackingWhenACameraGoesBlackOrMissing) {
  const RunOutcome outcome =
      RunSlam(testing::Surround4Sequence(kFrames), false, [](MultiFrame* frame) {
        if (frame->index >= 10 && frame->index < 20) frame->images[0].setTo(0);  // black front
        if (frame->index >= 22 && frame->index < 28) frame->images[3] = cv::Mat();  // right gone
        return true;
      });
  ExpectAccurate(outcome, 0.5, 0.01);
}

TEST(SlamSystem, BridgesDroppedFrames) {
  const RunOutcome outcome =
      RunSlam(testing::Surround4Sequence(kFrames), false, [](MultiFrame* frame) {
        return frame->index != 12 && frame->index != 13 && frame->index != 25;
      });
  EXPECT_EQ(outcome.frames, static_cast<size_t>(kFrames - 3));
  ExpectAccurate(outcome, 0.5, 0.01);
}

// Fast rotation and motion: keyframes come every frame, faster than the
// mapping thread triangulates, so tracking must wait for it (bounded
// backlog) instead of losing the newest points.
TEST(SlamSystem, TracksThroughFastTurnsWithAsyncMapping) {
  // Deterministic accuracy in sync mode; async (timing-dependent under
  // load) must track every frame through the turn without breaking the map.
  ExpectAccurate(RunSlam(testing::FastMotionSequence(24), false), 0.5, 0.01);
  const RunOutcome async = RunSlam(testing::FastMotionSequence(24), true);
  EXPECT_EQ(async.tracked, async.frames);
  EXPECT_EQ(async.trajectory.size(), async.frames);
  EXPECT_LE(async.accuracy.ate_percent_of_path, 1.0);
  EXPECT_TRUE(async.invariant_violations.empty()) << async.invariant_violations.front();
}

TEST(SlamSystem, ReportsLossWithoutCrashingAndRelocalizes) {
  std::unique_ptr<SequenceReader> reader = OpenSequence(testing::Surround4Sequence(kFrames));
  SlamOptions options;
  options.mapping.async = false;
  SlamSystem slam(reader->rig(), options);
  size_t lost = 0;
  bool relocalized = false;
  while (std::optional<MultiFrame> frame = reader->Next()) {
    // Frames 15-17 are blank in every camera (a tunnel, a lens cap).
    if (frame->index >= 15 && frame->index < 18) {
      for (cv::Mat& image : frame->images) image.setTo(0);
    }
    const FrameResult result = slam.Track(*frame);
    if (frame->index >= 15 && frame->index < 18) {
      EXPECT_EQ(result.state, TrackingState::kLost);
      EXPECT_FALSE(result.world_from_body.has_value());
      ++lost;
    }
    relocalized |= result.relocalized;
    if (frame->index >= 22) {
      EXPECT_EQ(result.state, TrackingState::kTracking) << "frame " << frame->index;
    }
  }
  slam.Finish();
  EXPECT_EQ(lost, 3u);
  EXPECT_TRUE(relocalized);
  const std::vector<LostInterval> intervals = slam.LostIntervals();
  ASSERT_EQ(intervals.size(), 1u);
  EXPECT_EQ(intervals[0].first_frame, 15);
  EXPECT_EQ(intervals[0].last_frame, 17);
  EXPECT_TRUE(intervals[0].recovered);
}

// Object landmarks from the keyframes' detections land near the ground-truth
// objects of their class (the world's objects_gt.json, moved into the SLAM
// frame, which is the body frame of the first multi-frame).
TEST(SlamSystem, MapsObjectsFromDetections) {
  const std::filesystem::path sequence = testing::Surround4PerceptionSequence(kFrames);
  std::unique_ptr<SequenceReader> reader = OpenSequence(sequence);
  SlamOptions options;
  options.mapping.async = false;
  SlamSystem slam(reader->rig(), options);
  Rigid3d gt_world_from_slam;
  bool first = true;
  while (std::optional<MultiFrame> frame = reader->Next()) {
    slam.Track(*frame);
    if (first) {
      gt_world_from_slam = ReadSequenceGroundTruth(*reader)->poses.front().world_from_body;
      first = false;
    }
  }
  slam.Finish();
  EXPECT_GE(slam.keyframes_with_perception(), slam.map().keyframes().size() - 1);
  const objects::ObjectMapper mapper = slam.MapObjects();
  ASSERT_GE(mapper.objects().size(), 10u);
  // The synthetic rig.yaml says which way is up, and the objects take it.
  ASSERT_TRUE(reader->rig().body_up().has_value());
  EXPECT_EQ(mapper.options().body_up, reader->rig().body_up());

  std::ifstream in(sequence / "objects_gt.json");
  const nlohmann::json gt = nlohmann::json::parse(in)["objects"];
  size_t near = 0;
  std::vector<double> errors;
  for (const auto& [id, object] : mapper.objects()) {
    const Eigen::Vector3d centre = gt_world_from_slam * object.ellipsoid.center;
    double best = 1e9;
    for (const nlohmann::json& truth : gt) {
      if (truth["class"].get<std::string>() != object.label) continue;
      const Eigen::Vector3d c(truth["center"][0].get<double>(), truth["center"][1].get<double>(),
                              truth["center"][2].get<double>());
      best = std::min(best, (c - centre).norm());
    }
    errors.push_back(best);
    near += best < 1.5 ? 1 : 0;
  }
  std::sort(errors.begin(), errors.end());
  const double median = errors[errors.size() / 2];
  std::cout << mapper.objects().size() << " objects, " << near
            << " within 1.5 m of a ground-truth object of their class, median " << median
            << " m\n";
  // A regression guard at the current level (about half the objects within
  // 1.5 m, median ~1.4 m; see docs/objects.md for what limits it), far below
  // what a wrong frame or a broken association would give (tens of metres).
  EXPECT_GE(static_cast<double>(near), 0.4 * static_cast<double>(mapper.objects().size()));
  EXPECT_LT(median, 2.0);
}

TEST(SlamSystem, RefusesAFrameOfTheWrongCameraCount) {
  std::unique_ptr<SequenceReader> reader = OpenSequence(testing::Surround4Sequence(kFrames));
  SlamSystem slam(reader->rig(), SlamOptions());
  MultiFrame frame;
  frame.images.resize(2);
  EXPECT_THROW(slam.Track(frame), InputError);
}

}  // namespace
}  // namespace mcoo
