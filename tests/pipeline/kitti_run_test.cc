// Monocular SLAM on real data: KITTI odometry sequence 07 (first 160 frames,
// ~90 m), scored against its ground truth with a similarity alignment.
#include <gtest/gtest.h>

#include "slam/pipeline/run_evaluation.h"
#include "slam/pipeline/slam_system.h"
#include "test_util.h"

namespace mcoo {
namespace {

TEST(KittiRun, MonocularSequence07WithinOneMetre) {
  MCOO_REQUIRE_SHARED_DATA("kitti07_mono");
  std::unique_ptr<SequenceReader> reader =
      OpenSequence(::mcoo::testing::SharedDataDir() / "kitti07_mono");
  ASSERT_EQ(reader->rig().size(), 1u);
  SlamOptions options;
  options.mapping.async = false;
  SlamSystem slam(reader->rig(), options);
  size_t frames = 0;
  bool initialized = false;
  while (std::optional<MultiFrame> frame = reader->Next()) {
    const FrameResult result = slam.Track(*frame);
    ++frames;
    initialized |= result.initialized;
    // Once the map exists, no frame is lost.
    if (initialized) {
      EXPECT_EQ(result.state, TrackingState::kTracking) << "frame " << frame->frame;
    }
  }
  slam.Finish();
  EXPECT_EQ(frames, 160u);
  const Trajectory trajectory = slam.FrameTrajectory();
  // Two-view initialization needs some parallax; only a few frames at the
  // start may be without a pose.
  EXPECT_GE(trajectory.size(), frames - 10);
  const std::optional<Trajectory> ground_truth = ReadSequenceGroundTruth(*reader);
  ASSERT_TRUE(ground_truth.has_value());
  const RunAccuracy accuracy = EvaluateRun(*ground_truth, trajectory, /*metric=*/false);
  EXPECT_GT(accuracy.path_length_m, 80.0);
  EXPECT_LE(accuracy.ate_rmse_m, 1.0) << "ATE " << accuracy.ate_rmse_m << " m";
}

}  // namespace
}  // namespace mcoo
