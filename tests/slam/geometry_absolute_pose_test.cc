// Generalized (multi-camera) and central absolute pose on synthetic bearings.
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "graph/util/error.h"
#include "slam/geometry/absolute_pose.h"
#include "slam/geometry/bearing_residual.h"
#include "slam/geometry/bearing_scene.h"

namespace mcoo {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDegrees = kPi / 180.0;
// One pixel of a 190-degree fisheye 1280 pixels wide (about 400 px/rad).
constexpr double kOnePixelRad = 1.0 / 400.0;

struct Scene {
  std::vector<Rigid3d> body_from_cam;
  Rigid3d world_from_body;
  std::vector<BearingPointCorrespondence> correspondences;
  std::vector<bool> is_outlier;
  int beyond_90_deg = 0;  // inlier bearings more than 90 degrees off their optical axis
};

// A 4-camera surround rig (front, left, back, right) with 100-degree
// half-field fisheyes; points all around the body; `outlier_ratio` of the
// bearings replaced by random directions. Only `camera` is used when >= 0.
Scene MakeScene(uint64_t seed, int points, double noise_rad, double outlier_ratio,
                int camera = -1) {
  std::mt19937_64 rng(seed);
  Scene scene;
  scene.body_from_cam = SurroundRigBodyFromCam(4, 0.6, 0.1);
  scene.world_from_body = RandomRigid(1.2, 20.0, &rng);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  for (const Eigen::Vector3d& point :
       RandomPointsInShell(scene.world_from_body.translation, 3.0, 25.0, points, &rng)) {
    for (const CameraView& view :
         ViewsOfPoint(scene.body_from_cam, scene.world_from_body, point, 100.0)) {
      if (camera >= 0 && view.camera != camera) continue;
      BearingPointCorrespondence correspondence;
      correspondence.camera = view.camera;
      correspondence.point_in_world = point;
      const bool outlier = uniform(rng) < outlier_ratio;
      correspondence.bearing_in_cam =
          outlier ? RandomUnitVector(&rng) : PerturbBearing(view.bearing_in_cam, noise_rad, &rng);
      if (!outlier && view.bearing_in_cam.z() < 0.0) ++scene.beyond_90_deg;
      scene.correspondences.push_back(correspondence);
      scene.is_outlier.push_back(outlier);
    }
  }
  return scene;
}

double RotationErrorDeg(const Rigid3d& estimate, const Rigid3d& truth) {
  return RotationAngle(estimate.rotation * truth.rotation.conjugate()) / kDegrees;
}

double TranslationError(const Rigid3d& estimate, const Rigid3d& truth) {
  return (estimate.translation - truth.translation).norm();
}

// Outliers are rejected and nearly all inliers kept.
void ExpectMaskMatches(const Scene& scene, const std::vector<bool>& mask) {
  ASSERT_EQ(mask.size(), scene.correspondences.size());
  int inliers = 0;
  int kept = 0;
  int accepted_outliers = 0;
  for (size_t i = 0; i < mask.size(); ++i) {
    if (scene.is_outlier[i]) {
      accepted_outliers += mask[i] ? 1 : 0;
    } else {
      ++inliers;
      kept += mask[i] ? 1 : 0;
    }
  }
  // A random bearing can land within a degree of the truth by chance.
  EXPECT_LE(accepted_outliers, 2);
  EXPECT_GE(kept, 0.97 * inliers);
}

TEST(GeometryAbsolutePose, GeneralizedPoseWithOutliersAndNoise) {
  const Scene scene = MakeScene(1, 160, kOnePixelRad, 0.3);
  ASSERT_GT(scene.correspondences.size(), 150u);
  ASSERT_GT(scene.beyond_90_deg, 10);
  const std::optional<AbsolutePoseResult> result = EstimateGeneralizedAbsolutePose(
      AbsolutePoseOptions(), scene.body_from_cam, scene.correspondences);
  ASSERT_TRUE(result);
  EXPECT_FALSE(result->central);
  EXPECT_LT(RotationErrorDeg(result->world_from_body, scene.world_from_body), 0.1);
  EXPECT_LT(TranslationError(result->world_from_body, scene.world_from_body), 0.01);
  ExpectMaskMatches(scene, result->inlier_mask);
  EXPECT_GT(result->ransac_iterations, 0);
  EXPECT_GT(result->refinement_iterations, 0);
  // The RMS of the angular noise: sqrt(2) sigma per bearing.
  EXPECT_NEAR(result->rms_error_deg, std::sqrt(2.0) * kOnePixelRad / kDegrees, 0.05);
}

TEST(GeometryAbsolutePose, GeneralizedPoseIsExactWithoutNoise) {
  const Scene scene = MakeScene(2, 60, 0.0, 0.2);
  const std::optional<AbsolutePoseResult> result = EstimateGeneralizedAbsolutePose(
      AbsolutePoseOptions(), scene.body_from_cam, scene.correspondences);
  ASSERT_TRUE(result);
  EXPECT_LT(RotationErrorDeg(result->world_from_body, scene.world_from_body), 1e-6);
  EXPECT_LT(TranslationError(result->world_from_body, scene.world_from_body), 1e-6);
  EXPECT_LT(result->rms_error_deg, 1e-6);
}

TEST(GeometryAbsolutePose, IsRepeatable) {
  const Scene scene = MakeScene(3, 80, kOnePixelRad, 0.3);
  const auto first = EstimateGeneralizedAbsolutePose(AbsolutePoseOptions(), scene.body_from_cam,
                                                     scene.correspondences);
  const auto second = EstimateGeneralizedAbsolutePose(AbsolutePoseOptions(), scene.body_from_cam,
                                                      scene.correspondences);
  ASSERT_TRUE(first && second);
  EXPECT_EQ(first->world_from_body.ToMatrix(), second->world_from_body.ToMatrix());
  EXPECT_EQ(first->inlier_mask, second->inlier_mask);
  EXPECT_EQ(first->ransac_iterations, second->ransac_iterations);
}

TEST(GeometryAbsolutePose, CentralPoseFromOneFisheyeCamera) {
  // Only the left camera, whose field reaches 100 degrees off-axis.
  const Scene scene = MakeScene(4, 400, kOnePixelRad, 0.3, /*camera=*/1);
  ASSERT_GT(scene.correspondences.size(), 60u);
  ASSERT_GT(scene.beyond_90_deg, 3);
  for (AbsolutePoseSolver solver :
       {AbsolutePoseSolver::kAuto, AbsolutePoseSolver::kKneip, AbsolutePoseSolver::kGao}) {
    AbsolutePoseOptions options;
    options.solver = solver;
    const std::optional<AbsolutePoseResult> result =
        EstimateGeneralizedAbsolutePose(options, scene.body_from_cam, scene.correspondences);
    ASSERT_TRUE(result) << AbsolutePoseSolverName(solver);
    EXPECT_TRUE(result->central);
    EXPECT_LT(RotationErrorDeg(result->world_from_body, scene.world_from_body), 0.1)
        << AbsolutePoseSolverName(solver);
    EXPECT_LT(TranslationError(result->world_from_body, scene.world_from_body), 0.03)
        << AbsolutePoseSolverName(solver);
    ExpectMaskMatches(scene, result->inlier_mask);
  }
}

TEST(GeometryAbsolutePose, Gp3pAlsoSolvesTheSingleCameraCase) {
  const Scene scene = MakeScene(5, 300, 0.0, 0.2, /*camera=*/2);
  AbsolutePoseOptions options;
  options.solver = AbsolutePoseSolver::kGp3p;
  const std::optional<AbsolutePoseResult> result =
      EstimateGeneralizedAbsolutePose(options, scene.body_from_cam, scene.correspondences);
  ASSERT_TRUE(result);
  EXPECT_FALSE(result->central);
  EXPECT_LT(RotationErrorDeg(result->world_from_body, scene.world_from_body), 1e-5);
  EXPECT_LT(TranslationError(result->world_from_body, scene.world_from_body), 1e-5);
}

TEST(GeometryAbsolutePose, WithoutRefinementRansacAloneIsClose) {
  const Scene scene = MakeScene(6, 160, kOnePixelRad, 0.3);
  AbsolutePoseOptions options;
  options.refine = false;
  const std::optional<AbsolutePoseResult> result =
      EstimateGeneralizedAbsolutePose(options, scene.body_from_cam, scene.correspondences);
  ASSERT_TRUE(result);
  EXPECT_EQ(result->refinement_iterations, 0);
  EXPECT_LT(RotationErrorDeg(result->world_from_body, scene.world_from_body), 1.0);
  EXPECT_LT(TranslationError(result->world_from_body, scene.world_from_body), 0.3);
}

TEST(GeometryAbsolutePose, RefineOnlyRecoversThePoseFromAPrior) {
  const Scene scene = MakeScene(7, 160, kOnePixelRad, 0.1);
  std::mt19937_64 rng(70);
  const Rigid3d prior = scene.world_from_body * RandomRigid(2.0 * kDegrees, 0.2, &rng);
  const std::optional<AbsolutePoseResult> result = RefineGeneralizedAbsolutePose(
      PoseRefinementOptions(), scene.body_from_cam, scene.correspondences, prior);
  ASSERT_TRUE(result);
  EXPECT_EQ(result->ransac_iterations, 0);
  EXPECT_LT(RotationErrorDeg(result->world_from_body, scene.world_from_body), 0.1);
  EXPECT_LT(TranslationError(result->world_from_body, scene.world_from_body), 0.01);
  ExpectMaskMatches(scene, result->inlier_mask);
}

TEST(GeometryAbsolutePose, TooFewCorrespondencesGiveNoPose) {
  Scene scene = MakeScene(8, 160, 0.0, 0.0);
  scene.correspondences.resize(3);
  EXPECT_FALSE(EstimateGeneralizedAbsolutePose(AbsolutePoseOptions(), scene.body_from_cam,
                                               scene.correspondences));
  EXPECT_FALSE(RefineGeneralizedAbsolutePose(PoseRefinementOptions(), scene.body_from_cam,
                                             scene.correspondences, scene.world_from_body));
}

TEST(GeometryAbsolutePose, RejectsBadInputNamingTheField) {
  const Scene scene = MakeScene(9, 40, 0.0, 0.0);
  std::vector<BearingPointCorrespondence> bad = scene.correspondences;
  bad[2].camera = 7;
  try {
    EstimateGeneralizedAbsolutePose(AbsolutePoseOptions(), scene.body_from_cam, bad);
    ADD_FAILURE() << "expected InputError";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("correspondences[2].camera"), std::string::npos);
  }
  bad = scene.correspondences;
  bad[0].bearing_in_cam = Eigen::Vector3d::Zero();
  EXPECT_THROW(EstimateGeneralizedAbsolutePose(AbsolutePoseOptions(), scene.body_from_cam, bad),
               InputError);

  AbsolutePoseOptions options;
  options.ransac_confidence = 1.0;
  try {
    options.Check();
    ADD_FAILURE() << "expected InputError";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("ransac_confidence"), std::string::npos);
  }
  options = AbsolutePoseOptions();
  options.refinement.rounds = 0;
  EXPECT_THROW(options.Check(), InputError);
  // A central solver on correspondences from several cameras.
  options = AbsolutePoseOptions();
  options.solver = AbsolutePoseSolver::kKneip;
  EXPECT_THROW(EstimateGeneralizedAbsolutePose(options, scene.body_from_cam, scene.correspondences),
               InputError);
}

}  // namespace
}  // namespace mcoo
