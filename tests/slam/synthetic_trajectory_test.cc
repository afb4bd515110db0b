#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "graph/util/error.h"
#include "slam/synthetic/drive.h"
#include "slam/synthetic/road_network.h"

namespace mcoo::synthetic {
namespace {

constexpr double kPi = 3.14159265358979323846;

std::vector<Rigid3d> Poses(const Drive& drive) {
  std::vector<Rigid3d> poses;
  for (const DriveFrame& frame : drive.frames()) poses.push_back(frame.world_from_body);
  return poses;
}

double Yaw(const Rigid3d& pose) {
  const Eigen::Vector3d forward = pose.rotation * Eigen::Vector3d::UnitX();
  return std::atan2(forward.y(), forward.x());
}

double AngleDifference(double a, double b) {
  double d = std::fmod(a - b, 2.0 * kPi);
  if (d > kPi) d -= 2.0 * kPi;
  if (d < -kPi) d += 2.0 * kPi;
  return std::abs(d);
}

TEST(SyntheticTrajectoryTest, DefaultDriveHasALoopAndAnOppositeDirectionRevisit) {
  const RoadNetwork roads(RoadNetworkOptions{}, 1);
  const Drive drive(roads, DriveOptions{});
  ASSERT_EQ(drive.frames().size(), 300u);
  const std::vector<Rigid3d> poses = Poses(drive);
  const TrajectoryStats stats = AnalyzeTrajectory(poses);
  EXPECT_GE(stats.loop_count, 1);
  EXPECT_GE(stats.opposite_direction_revisits, 1);
  EXPECT_GT(stats.path_length_m, 150.0);

  // Checked directly: a pose within a few metres of one driven >= 50 m
  // earlier, and one within 4 m heading the other way.
  bool loop = false;
  bool opposite = false;
  for (size_t k = 0; k < poses.size(); ++k) {
    for (size_t j = 0; j < k; ++j) {
      if (drive.frames()[k].distance_m - drive.frames()[j].distance_m < 50.0) continue;
      const double gap = (poses[k].translation - poses[j].translation).norm();
      if (gap < 4.0) loop = true;
      if (gap < 4.0 && AngleDifference(Yaw(poses[k]), Yaw(poses[j])) > 0.9 * kPi) opposite = true;
    }
  }
  EXPECT_TRUE(loop);
  EXPECT_TRUE(opposite);
}

TEST(SyntheticTrajectoryTest, RoofRigBodyFrameAndTiming) {
  const RoadNetwork roads(RoadNetworkOptions{}, 1);
  DriveOptions options;
  options.frames = 200;
  const Drive drive(roads, options);
  const std::vector<DriveFrame>& frames = drive.frames();
  double max_turn_rate = 0.0;
  for (size_t k = 0; k < frames.size(); ++k) {
    EXPECT_EQ(frames[k].timestamp_ns, static_cast<int64_t>(k) * 100'000'000);
    const Rigid3d& pose = frames[k].world_from_body;
    EXPECT_NEAR(pose.translation.z(), 1.6, 0.02);
    // Small pitch and roll: the body z axis stays near the world z axis.
    const Eigen::Vector3d up = pose.rotation * Eigen::Vector3d::UnitZ();
    EXPECT_GT(up.z(), std::cos(3.0 * kPi / 180.0));
    EXPECT_GE(frames[k].speed_mps, 4.99);
    EXPECT_LE(frames[k].speed_mps, 8.0 + 1e-9);
    if (k == 0) continue;
    // x forward: the body moves along its x axis.
    const Eigen::Vector3d motion = pose.translation - frames[k - 1].world_from_body.translation;
    const Eigen::Vector3d forward = pose.rotation * Eigen::Vector3d::UnitX();
    EXPECT_GT(forward.dot(motion.normalized()), 0.97) << "frame " << k;
    EXPECT_NEAR(motion.norm(), frames[k].distance_m - frames[k - 1].distance_m, 0.05);
    max_turn_rate = std::max(max_turn_rate,
                             AngleDifference(Yaw(pose), Yaw(frames[k - 1].world_from_body)) * 10.0);
  }
  // Turns happen (the route turns four times in the first loop) but smoothly.
  EXPECT_GT(max_turn_rate, 0.3);
  EXPECT_LT(max_turn_rate, 1.5);
  // The continuous pose agrees with the frames.
  const Rigid3d at = drive.PoseAt(5.0);
  EXPECT_NEAR((at.translation - frames[50].world_from_body.translation).norm(), 0.0, 1e-9);
}

TEST(SyntheticTrajectoryTest, SmoothCurvatureWithoutJumps) {
  const RoadNetwork roads(RoadNetworkOptions{}, 1);
  DriveOptions options;
  options.frames = 300;
  options.rate_hz = 50.0;  // fine sampling to see the yaw rate's continuity
  options.vibration_deg = 0.0;
  const Drive drive(roads, options);
  std::vector<double> yaw_rate;
  for (size_t k = 1; k < drive.frames().size(); ++k) {
    yaw_rate.push_back(
        (Yaw(drive.frames()[k].world_from_body) - Yaw(drive.frames()[k - 1].world_from_body)));
  }
  for (double& rate : yaw_rate) {
    if (rate > kPi) rate -= 2 * kPi;
    if (rate < -kPi) rate += 2 * kPi;
    rate *= options.rate_hz;
  }
  for (size_t k = 1; k < yaw_rate.size(); ++k) {
    EXPECT_LT(std::abs(yaw_rate[k] - yaw_rate[k - 1]), 0.05) << "yaw rate jumps at sample " << k;
  }
}

TEST(SyntheticTrajectoryTest, LongDrivesStayInTheLanesAndLoopOften) {
  const RoadNetwork roads(RoadNetworkOptions{}, 3);
  DriveOptions options;
  options.frames = 3000;
  options.seed = 3;
  options.speed_mps = 10.0;
  const Drive drive(roads, options);
  for (const DriveFrame& frame : drive.frames()) {
    double distance = 0.0;
    roads.NearestSegment(frame.world_from_body.translation.head<2>(), &distance);
    // On the road, clear of the parking strips.
    EXPECT_LT(distance, roads.options().lane_width_m) << frame.timestamp_ns;
  }
  const TrajectoryStats stats = AnalyzeTrajectory(Poses(drive));
  EXPECT_GE(stats.loop_count, 5);
  EXPECT_GE(stats.same_direction_revisits, 1);
}

TEST(SyntheticTrajectoryTest, DeterministicFromSeed) {
  const RoadNetwork roads(RoadNetworkOptions{}, 1);
  DriveOptions options;
  options.frames = 800;
  const Drive a(roads, options);
  const Drive b(roads, options);
  for (size_t k = 0; k < a.frames().size(); ++k) {
    ASSERT_EQ(a.frames()[k].world_from_body.translation, b.frames()[k].world_from_body.translation);
  }
  options.seed = 2;
  const Drive c(roads, options);
  EXPECT_NE(a.route(), c.route());
}

TEST(SyntheticTrajectoryTest, OptionsAreChecked) {
  const RoadNetwork roads(RoadNetworkOptions{}, 1);
  DriveOptions options;
  options.frames = 0;
  try {
    Drive drive(roads, options);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("frames"), std::string::npos);
  }
  options = DriveOptions{};
  options.speed_mps = 100;
  EXPECT_THROW(Drive(roads, options), InputError);
}

}  // namespace
}  // namespace mcoo::synthetic
