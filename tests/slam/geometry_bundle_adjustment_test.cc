// Local bundle adjustment over rig keyframes and points on bearing residuals.
#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "graph/util/error.h"
#include "slam/geometry/bearing_scene.h"
#include "slam/geometry/bundle_adjustment.h"
#include "test_util.h"

namespace mcoo {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDegrees = kPi / 180.0;

struct Scene {
  BundleAdjustmentData truth;
  BundleAdjustmentData perturbed;
  std::vector<bool> is_outlier;  // per observation
};

// Eight keyframes of a 4-camera surround rig driving forward and turning,
// points all around; the first two keyframes fixed (gauge), the others and
// all points perturbed.
Scene MakeScene(uint64_t seed, double noise_rad, double outlier_ratio) {
  std::mt19937_64 rng(seed);
  Scene scene;
  BundleAdjustmentData& truth = scene.truth;
  truth.body_from_cam = SurroundRigBodyFromCam(4, 0.6, 0.0);
  for (int i = 0; i < 8; ++i) {
    truth.world_from_body.emplace_back(
        Eigen::Quaterniond(Eigen::AngleAxisd(3.0 * i * kDegrees, Eigen::Vector3d::UnitZ())),
        Eigen::Vector3d(1.0 * i, 0.3 * std::sin(0.7 * i), 0.02 * i));
    truth.fixed_keyframes.push_back(i < 2);
  }
  truth.points_in_world = RandomPointsInShell(Eigen::Vector3d(3.5, 0.0, 0.0), 4.0, 15.0, 250, &rng);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  for (size_t point = 0; point < truth.points_in_world.size(); ++point) {
    for (size_t keyframe = 0; keyframe < truth.world_from_body.size(); ++keyframe) {
      for (const CameraView& view :
           ViewsOfPoint(truth.body_from_cam, truth.world_from_body[keyframe],
                        truth.points_in_world[point], 100.0)) {
        const bool outlier = uniform(rng) < outlier_ratio;
        truth.observations.push_back(
            BundleObservation{static_cast<int>(keyframe), view.camera, static_cast<int>(point),
                              outlier ? RandomUnitVector(&rng)
                                      : PerturbBearing(view.bearing_in_cam, noise_rad, &rng)});
        scene.is_outlier.push_back(outlier);
      }
    }
  }
  scene.perturbed = truth;
  for (size_t keyframe = 2; keyframe < truth.world_from_body.size(); ++keyframe) {
    scene.perturbed.world_from_body[keyframe] =
        truth.world_from_body[keyframe] * RandomRigid(1.0 * kDegrees, 0.1, &rng);
  }
  for (Eigen::Vector3d& point : scene.perturbed.points_in_world) {
    point += 0.2 * RandomUnitVector(&rng);
  }
  return scene;
}

double MaxPoseTranslationError(const BundleAdjustmentData& estimate,
                               const BundleAdjustmentData& truth) {
  double largest = 0.0;
  for (size_t i = 0; i < truth.world_from_body.size(); ++i) {
    largest = std::max(
        largest,
        (estimate.world_from_body[i].translation - truth.world_from_body[i].translation).norm());
  }
  return largest;
}

double MaxPoseRotationErrorDeg(const BundleAdjustmentData& estimate,
                               const BundleAdjustmentData& truth) {
  double largest = 0.0;
  for (size_t i = 0; i < truth.world_from_body.size(); ++i) {
    largest = std::max(largest, RotationAngle(estimate.world_from_body[i].rotation *
                                              truth.world_from_body[i].rotation.conjugate()));
  }
  return largest / kDegrees;
}

double RmsPointError(const BundleAdjustmentData& estimate, const BundleAdjustmentData& truth) {
  double squared_sum = 0.0;
  for (size_t i = 0; i < truth.points_in_world.size(); ++i) {
    squared_sum += (estimate.points_in_world[i] - truth.points_in_world[i]).squaredNorm();
  }
  return std::sqrt(squared_sum / truth.points_in_world.size());
}

TEST(GeometryBundleAdjustment, RecoversPerturbedPosesAndPoints) {
  Scene scene = MakeScene(1, 0.0, 0.0);
  ASSERT_GT(scene.truth.observations.size(), 1500u);
  const double initial_pose_error = MaxPoseTranslationError(scene.perturbed, scene.truth);
  const double initial_point_error = RmsPointError(scene.perturbed, scene.truth);
  ASSERT_GT(initial_pose_error, 0.05);
  BundleAdjustmentOptions options;
  options.max_iterations = 100;
  const BundleAdjustmentSummary summary = BundleAdjust(options, &scene.perturbed);
  EXPECT_EQ(summary.num_keyframes, 8);
  EXPECT_EQ(summary.num_fixed_keyframes, 2);
  EXPECT_EQ(summary.num_points, 250);
  EXPECT_EQ(summary.num_observations, static_cast<int>(scene.truth.observations.size()));
  EXPECT_GT(summary.initial_cost, 0.0);
  EXPECT_LT(summary.final_cost, 1e-8 * summary.initial_cost);
  EXPECT_GT(summary.initial_rms_error_deg, 0.5);
  EXPECT_LT(summary.final_rms_error_deg, 1e-4);
  EXPECT_GT(summary.iterations, 0);
  EXPECT_TRUE(summary.outlier_observations.empty());
  EXPECT_LT(MaxPoseTranslationError(scene.perturbed, scene.truth), 1e-5);
  EXPECT_LT(MaxPoseRotationErrorDeg(scene.perturbed, scene.truth), 1e-4);
  EXPECT_LT(RmsPointError(scene.perturbed, scene.truth), 1e-4 * initial_point_error);
  EXPECT_FALSE(summary.BriefReport().empty());
}

TEST(GeometryBundleAdjustment, FixedKeyframesStayExactlyFixed) {
  Scene scene = MakeScene(2, 0.0, 0.0);
  // Perturb a fixed keyframe too: it must keep that (wrong) value.
  scene.perturbed.world_from_body[1] =
      scene.perturbed.world_from_body[1] *
      Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.01, 0.0, 0.0));
  const std::vector<Rigid3d> before = scene.perturbed.world_from_body;
  BundleAdjust(BundleAdjustmentOptions(), &scene.perturbed);
  for (int i : {0, 1}) {
    EXPECT_EQ(scene.perturbed.world_from_body[i].rotation.coeffs(), before[i].rotation.coeffs());
    EXPECT_EQ(scene.perturbed.world_from_body[i].translation, before[i].translation);
  }
  EXPECT_NE(scene.perturbed.world_from_body[5].translation, before[5].translation);
}

TEST(GeometryBundleAdjustment, NoisyObservationsAndOutliers) {
  const double noise = 0.5 / 400.0;  // half a fisheye pixel
  Scene scene = MakeScene(3, noise, 0.02);
  BundleAdjustmentOptions options;
  options.bearing_sigma_deg = noise / kDegrees;
  options.outlier_chi2 = 13.82;  // 99.9% for 2 degrees of freedom
  options.loss_scale_deg = 2.0 * noise / kDegrees;
  const BundleAdjustmentSummary summary = BundleAdjust(options, &scene.perturbed);
  // The outliers keep paying the linear part of the Huber loss.
  EXPECT_LT(summary.final_cost, 0.5 * summary.initial_cost);
  EXPECT_LT(MaxPoseTranslationError(scene.perturbed, scene.truth), 0.01);
  EXPECT_LT(MaxPoseRotationErrorDeg(scene.perturbed, scene.truth), 0.05);
  EXPECT_LT(RmsPointError(scene.perturbed, scene.truth), 0.05);
  // Every injected outlier is reported; hardly any inlier is.
  std::vector<bool> reported(scene.is_outlier.size(), false);
  for (int index : summary.outlier_observations) reported[index] = true;
  int outliers = 0;
  int missed = 0;
  int false_alarms = 0;
  for (size_t i = 0; i < reported.size(); ++i) {
    if (scene.is_outlier[i]) {
      ++outliers;
      missed += reported[i] ? 0 : 1;
    } else {
      false_alarms += reported[i] ? 1 : 0;
    }
  }
  ASSERT_GT(outliers, 10);
  EXPECT_EQ(missed, 0);
  EXPECT_LE(false_alarms, static_cast<int>(0.01 * reported.size()));
}

// Runs of one input give the same bits, also after different allocation
// histories (as threads and earlier work leave a process's heap): Ceres
// orders the parameter blocks of an elimination group by address, so the
// solution must not depend on where the heap puts the solver's pose blocks.
TEST(GeometryBundleAdjustment, IsRepeatableWhateverTheHeapLayout) {
  const Scene scene = MakeScene(4, 1.0 / 400.0, 0.01);
  BundleAdjustmentData reference = scene.perturbed;
  const BundleAdjustmentSummary reference_summary =
      BundleAdjust(BundleAdjustmentOptions(), &reference);
  for (uint64_t trial = 0; trial < 40; ++trial) {
    const std::vector<std::vector<char>> holes = testing::HeapHoles(trial);
    BundleAdjustmentData data = scene.perturbed;
    const BundleAdjustmentSummary summary = BundleAdjust(BundleAdjustmentOptions(), &data);
    ASSERT_EQ(summary.final_cost, reference_summary.final_cost) << "trial " << trial;
    ASSERT_EQ(summary.iterations, reference_summary.iterations) << "trial " << trial;
    ASSERT_EQ(summary.outlier_observations, reference_summary.outlier_observations)
        << "trial " << trial;
    for (size_t i = 0; i < data.world_from_body.size(); ++i) {
      ASSERT_EQ(data.world_from_body[i].translation, reference.world_from_body[i].translation)
          << "trial " << trial << ", keyframe " << i;
      ASSERT_EQ(data.world_from_body[i].rotation.coeffs(),
                reference.world_from_body[i].rotation.coeffs())
          << "trial " << trial << ", keyframe " << i;
    }
    ASSERT_EQ(data.points_in_world, reference.points_in_world) << "trial " << trial;
  }
}

TEST(GeometryBundleAdjustment, RejectsBadIndicesNamingTheField) {
  Scene scene = MakeScene(5, 0.0, 0.0);
  scene.perturbed.observations[4].point = 100000;
  try {
    BundleAdjust(BundleAdjustmentOptions(), &scene.perturbed);
    ADD_FAILURE() << "expected InputError";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("observations[4].point"), std::string::npos);
  }
  scene = MakeScene(5, 0.0, 0.0);
  scene.perturbed.fixed_keyframes.pop_back();
  EXPECT_THROW(BundleAdjust(BundleAdjustmentOptions(), &scene.perturbed), InputError);
  BundleAdjustmentOptions options;
  options.num_threads = 0;
  EXPECT_THROW(options.Check(), InputError);
}

TEST(GeometryBundleAdjustment, EmptyProblemIsANoOp) {
  BundleAdjustmentData data;
  data.world_from_body = {Rigid3d::Identity()};
  const BundleAdjustmentSummary summary = BundleAdjust(BundleAdjustmentOptions(), &data);
  EXPECT_EQ(summary.num_observations, 0);
  EXPECT_TRUE(summary.converged);
}

}  // namespace
}  // namespace mcoo
