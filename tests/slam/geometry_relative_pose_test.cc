// Generalized (rig, non-overlapping cameras) and central relative pose.
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "graph/util/error.h"
#include "slam/geometry/bearing_residual.h"
#include "slam/geometry/bearing_scene.h"
#include "slam/geometry/relative_pose.h"

namespace mcoo {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDegrees = kPi / 180.0;
constexpr double kOnePixelRad = 1.0 / 400.0;

struct Scene {
  std::vector<Rigid3d> body_from_cam;
  Rigid3d first_from_second;  // body1_from_body2
  std::vector<RelativeCorrespondence> correspondences;
  std::vector<bool> is_outlier;
};

Rigid3d Motion() {
  const Eigen::Quaterniond rotation(Eigen::AngleAxisd(25.0 * kDegrees, Eigen::Vector3d::UnitZ()) *
                                    Eigen::AngleAxisd(3.0 * kDegrees, Eigen::Vector3d::UnitX()) *
                                    Eigen::AngleAxisd(-2.0 * kDegrees, Eigen::Vector3d::UnitY()));
  return Rigid3d(rotation, Eigen::Vector3d(1.2, 0.4, 0.05));
}

// Matches seen by the same camera in both multi-frames (no overlap between
// cameras is used); `outlier_ratio` of the second bearings replaced at random.
Scene MakeRigScene(uint64_t seed, int points, double noise_rad, double outlier_ratio) {
  std::mt19937_64 rng(seed);
  Scene scene;
  scene.body_from_cam = SurroundRigBodyFromCam(4, 1.0, 0.0);
  scene.first_from_second = Motion();
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  for (const Eigen::Vector3d& point :
       RandomPointsInShell(Eigen::Vector3d(0.6, 0.2, 0.0), 3.0, 15.0, points, &rng)) {
    const std::vector<CameraView> first =
        ViewsOfPoint(scene.body_from_cam, Rigid3d::Identity(), point, 100.0);
    const std::vector<CameraView> second =
        ViewsOfPoint(scene.body_from_cam, scene.first_from_second, point, 100.0);
    for (const CameraView& view1 : first) {
      for (const CameraView& view2 : second) {
        if (view1.camera != view2.camera) continue;
        const bool outlier = uniform(rng) < outlier_ratio;
        RelativeCorrespondence correspondence;
        correspondence.camera1 = view1.camera;
        correspondence.camera2 = view2.camera;
        correspondence.bearing1_in_cam = PerturbBearing(view1.bearing_in_cam, noise_rad, &rng);
        correspondence.bearing2_in_cam =
            outlier ? RandomUnitVector(&rng)
                    : PerturbBearing(view2.bearing_in_cam, noise_rad, &rng);
        scene.correspondences.push_back(correspondence);
        scene.is_outlier.push_back(outlier);
      }
    }
  }
  return scene;
}

// One fisheye camera (100-degree half field) moving by cam1_from_cam2.
Scene MakeCentralScene(uint64_t seed, int points, double noise_rad, double outlier_ratio) {
  std::mt19937_64 rng(seed);
  Scene scene;
  scene.body_from_cam = {Rigid3d::Identity()};
  scene.first_from_second =
      Rigid3d(Eigen::Quaterniond(
                  Eigen::AngleAxisd(12.0 * kDegrees, Eigen::Vector3d(0.2, 1.0, 0.1).normalized())),
              Eigen::Vector3d(0.8, 0.1, 0.5));
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  for (const Eigen::Vector3d& point :
       RandomPointsInShell(Eigen::Vector3d::Zero(), 3.0, 12.0, points, &rng)) {
    const auto first = ViewsOfPoint(scene.body_from_cam, Rigid3d::Identity(), point, 100.0);
    const auto second = ViewsOfPoint(scene.body_from_cam, scene.first_from_second, point, 100.0);
    if (first.empty() || second.empty()) continue;
    const bool outlier = uniform(rng) < outlier_ratio;
    RelativeCorrespondence correspondence;
    correspondence.bearing1_in_cam = PerturbBearing(first[0].bearing_in_cam, noise_rad, &rng);
    correspondence.bearing2_in_cam =
        outlier ? RandomUnitVector(&rng)
                : PerturbBearing(second[0].bearing_in_cam, noise_rad, &rng);
    scene.correspondences.push_back(correspondence);
    scene.is_outlier.push_back(outlier);
  }
  return scene;
}

double RotationErrorDeg(const Rigid3d& estimate, const Rigid3d& truth) {
  return RotationAngle(estimate.rotation * truth.rotation.conjugate()) / kDegrees;
}

int AcceptedOutliers(const Scene& scene, const std::vector<bool>& mask) {
  int accepted = 0;
  for (size_t i = 0; i < mask.size(); ++i) accepted += scene.is_outlier[i] && mask[i] ? 1 : 0;
  return accepted;
}

int KeptInliers(const Scene& scene, const std::vector<bool>& mask) {
  int kept = 0;
  for (size_t i = 0; i < mask.size(); ++i) kept += !scene.is_outlier[i] && mask[i] ? 1 : 0;
  return kept;
}

int Inliers(const Scene& scene) {
  int inliers = 0;
  for (bool outlier : scene.is_outlier) inliers += outlier ? 0 : 1;
  return inliers;
}

TEST(GeometryRelativePose, GeneralizedRecoversMetricMotionWithoutOverlap) {
  const Scene scene = MakeRigScene(1, 120, 0.0, 0.0);
  ASSERT_GT(scene.correspondences.size(), 100u);
  for (GeneralizedRelativeSolver solver :
       {GeneralizedRelativeSolver::kEigensolver, GeneralizedRelativeSolver::kSixPoint,
        GeneralizedRelativeSolver::kSeventeenPoint}) {
    RelativePoseOptions options;
    options.generalized_solver = solver;
    const std::optional<RelativePoseResult> result =
        EstimateGeneralizedRelativePose(options, scene.body_from_cam, scene.correspondences);
    ASSERT_TRUE(result) << GeneralizedRelativeSolverName(solver);
    EXPECT_LT(RotationErrorDeg(result->first_from_second, scene.first_from_second), 1e-5)
        << GeneralizedRelativeSolverName(solver);
    EXPECT_LT((result->first_from_second.translation - scene.first_from_second.translation).norm(),
              1e-5)
        << GeneralizedRelativeSolverName(solver);
    EXPECT_EQ(result->num_inliers, static_cast<int>(scene.correspondences.size()));
  }
}

TEST(GeometryRelativePose, GeneralizedWithNoiseAndOutliers) {
  const Scene scene = MakeRigScene(2, 200, 0.5 * kOnePixelRad, 0.2);
  const std::optional<RelativePoseResult> result = EstimateGeneralizedRelativePose(
      RelativePoseOptions(), scene.body_from_cam, scene.correspondences);
  ASSERT_TRUE(result);
  EXPECT_LT(RotationErrorDeg(result->first_from_second, scene.first_from_second), 0.1);
  // The metric scale comes from the 1 m lever arms under a 25-degree turn.
  const double translation_error =
      (result->first_from_second.translation - scene.first_from_second.translation).norm();
  EXPECT_LT(translation_error, 0.05 * scene.first_from_second.translation.norm());
  EXPECT_LE(AcceptedOutliers(scene, result->inlier_mask), 3);
  EXPECT_GE(KeptInliers(scene, result->inlier_mask), 0.95 * Inliers(scene));
  EXPECT_GT(result->ransac_iterations, 0);
  EXPECT_GT(result->refinement_iterations, 0);
}

TEST(GeometryRelativePose, GeneralizedSixPointWithNoiseAndOutliers) {
  const Scene scene = MakeRigScene(7, 150, 0.5 * kOnePixelRad, 0.2);
  RelativePoseOptions options;
  options.generalized_solver = GeneralizedRelativeSolver::kSixPoint;
  options.ransac_max_iterations = 100;  // about 10 ms a hypothesis
  const std::optional<RelativePoseResult> result =
      EstimateGeneralizedRelativePose(options, scene.body_from_cam, scene.correspondences);
  ASSERT_TRUE(result);
  EXPECT_LE(result->ransac_iterations, 101);
  EXPECT_LT(RotationErrorDeg(result->first_from_second, scene.first_from_second), 0.1);
  EXPECT_LT((result->first_from_second.translation - scene.first_from_second.translation).norm(),
            0.05 * scene.first_from_second.translation.norm());
  EXPECT_LE(AcceptedOutliers(scene, result->inlier_mask), 3);
}

TEST(GeometryRelativePose, GeneralizedEigensolverFromARotationPrior) {
  const Scene scene = MakeRigScene(3, 150, 0.5 * kOnePixelRad, 0.1);
  RelativePoseOptions options;
  options.generalized_solver = GeneralizedRelativeSolver::kEigensolver;
  // A prior 5 degrees off, as from a gyroscope or a motion model.
  const Eigen::Quaterniond prior =
      scene.first_from_second.rotation *
      Eigen::Quaterniond(Eigen::AngleAxisd(5.0 * kDegrees, Eigen::Vector3d::UnitZ()));
  const std::optional<RelativePoseResult> result =
      EstimateGeneralizedRelativePose(options, scene.body_from_cam, scene.correspondences, prior);
  ASSERT_TRUE(result);
  EXPECT_LT(RotationErrorDeg(result->first_from_second, scene.first_from_second), 0.1);
  EXPECT_LT((result->first_from_second.translation - scene.first_from_second.translation).norm(),
            0.05 * scene.first_from_second.translation.norm());
}

TEST(GeometryRelativePose, CentralRecoversRotationAndDirection) {
  const Scene scene = MakeCentralScene(4, 300, kOnePixelRad, 0.3);
  ASSERT_GT(scene.correspondences.size(), 100u);
  int beyond_90 = 0;
  for (size_t i = 0; i < scene.correspondences.size(); ++i) {
    beyond_90 += !scene.is_outlier[i] && scene.correspondences[i].bearing1_in_cam.z() < 0.0;
  }
  ASSERT_GT(beyond_90, 5);
  for (CentralRelativeSolver solver :
       {CentralRelativeSolver::kStewenius, CentralRelativeSolver::kNister,
        CentralRelativeSolver::kEightPoint}) {
    RelativePoseOptions options;
    options.central_solver = solver;
    const std::optional<RelativePoseResult> result =
        EstimateCentralRelativePose(options, scene.correspondences);
    ASSERT_TRUE(result) << CentralRelativeSolverName(solver);
    const Rigid3d& estimate = result->first_from_second;
    EXPECT_LT(RotationErrorDeg(estimate, scene.first_from_second), 0.1)
        << CentralRelativeSolverName(solver);
    EXPECT_NEAR(estimate.translation.norm(), 1.0, 1e-9);
    EXPECT_LT(AngleDeg(estimate.translation, scene.first_from_second.translation), 1.0)
        << CentralRelativeSolverName(solver);
    EXPECT_LE(AcceptedOutliers(scene, result->inlier_mask), 3);
    EXPECT_GE(KeptInliers(scene, result->inlier_mask), 0.95 * Inliers(scene));
  }
}

// A camera 1.5 m above a flat road looking along it (x right, y down, z
// forward) drives forward and turns slightly. All matches but
// `off_plane_ratio` of them (on poles 4 m left and right) lie on the road.
Scene MakePlanarScene(uint64_t seed, int points, double noise_rad, double outlier_ratio,
                      double off_plane_ratio = 0.25) {
  std::mt19937_64 rng(seed);
  Scene scene;
  scene.body_from_cam = {Rigid3d::Identity()};
  scene.first_from_second =
      Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(4.0 * kDegrees, Eigen::Vector3d::UnitY())),
              Eigen::Vector3d(0.1, 0.0, 1.0));
  std::uniform_real_distribution<double> across(-6.0, 6.0);
  std::uniform_real_distribution<double> along(4.0, 25.0);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  const Rigid3d second_from_first = scene.first_from_second.Inverse();
  while (static_cast<int>(scene.correspondences.size()) < points) {
    Eigen::Vector3d point(across(rng), 1.5, along(rng));
    if (uniform(rng) < off_plane_ratio) {
      point.x() = point.x() < 0 ? -3.0 : 3.0;
      point.y() = 1.5 - 3.0 * uniform(rng);
    }
    const Eigen::Vector3d in_second = second_from_first * point;
    if (in_second.z() < 1.0) continue;
    const bool outlier = uniform(rng) < outlier_ratio;
    RelativeCorrespondence correspondence;
    correspondence.bearing1_in_cam = PerturbBearing(point.normalized(), noise_rad, &rng);
    correspondence.bearing2_in_cam =
        outlier ? PerturbBearing(Eigen::Vector3d(across(rng), across(rng) / 4, 10).normalized(),
                                 0.0, &rng)
                : PerturbBearing(in_second.normalized(), noise_rad, &rng);
    scene.correspondences.push_back(correspondence);
    scene.is_outlier.push_back(outlier);
  }
  return scene;
}

TEST(GeometryRelativePose, HomographyRefusesTheTwofoldAmbiguityOfAPurePlane) {
  // Only the plane: two decompositions explain every match; no guess.
  const Scene scene = MakePlanarScene(8, 300, kOnePixelRad, 0.2, 0.0);
  const std::optional<RelativePoseResult> result =
      EstimateCentralHomographyPose(RelativePoseOptions(), scene.correspondences);
  EXPECT_FALSE(result.has_value()) << "a guess between two equally good solutions";
}

TEST(GeometryRelativePose, HomographyRecoversMotionOverAPlane) {
  const Scene scene = MakePlanarScene(8, 300, kOnePixelRad, 0.2);
  const std::optional<RelativePoseResult> result =
      EstimateCentralHomographyPose(RelativePoseOptions(), scene.correspondences);
  ASSERT_TRUE(result);
  EXPECT_LT(RotationErrorDeg(result->first_from_second, scene.first_from_second), 0.2);
  EXPECT_NEAR(result->first_from_second.translation.norm(), 1.0, 1e-9);
  EXPECT_LT(AngleDeg(result->first_from_second.translation, scene.first_from_second.translation),
            2.0);
  EXPECT_LE(AcceptedOutliers(scene, result->inlier_mask), 3);
  EXPECT_GE(KeptInliers(scene, result->inlier_mask), 0.95 * Inliers(scene));
}

TEST(GeometryRelativePose, TwoViewSelectionPicksTheModelThatFitsTheScene) {
  // Planar: the homography explains the matches as well as the essential
  // matrix does, with stronger constraints.
  const Scene planar = MakePlanarScene(9, 300, kOnePixelRad, 0.2);
  const std::optional<CentralTwoViewResult> on_plane =
      EstimateCentralTwoViewPose(RelativePoseOptions(), planar.correspondences);
  ASSERT_TRUE(on_plane);
  EXPECT_EQ(on_plane->model, TwoViewModel::kHomography) << on_plane->homography_ratio;
  EXPECT_GT(on_plane->homography_ratio, 0.45);
  EXPECT_LT(RotationErrorDeg(on_plane->pose.first_from_second, planar.first_from_second), 0.2);
  EXPECT_LT(
      AngleDeg(on_plane->pose.first_from_second.translation, planar.first_from_second.translation),
      2.0);
  // Depth spread over 3-12 m all around: no plane fits; the essential
  // matrix is chosen and recovers the motion.
  const Scene general = MakeCentralScene(4, 300, kOnePixelRad, 0.3);
  const std::optional<CentralTwoViewResult> in_space =
      EstimateCentralTwoViewPose(RelativePoseOptions(), general.correspondences);
  ASSERT_TRUE(in_space);
  EXPECT_EQ(in_space->model, TwoViewModel::kEssential) << in_space->homography_ratio;
  EXPECT_LT(in_space->homography_ratio, 0.45);
  EXPECT_LT(RotationErrorDeg(in_space->pose.first_from_second, general.first_from_second), 0.1);
  // Forcing either model: threshold 0 always prefers the homography, 1 never.
  EXPECT_EQ(EstimateCentralTwoViewPose(RelativePoseOptions(), planar.correspondences, 1.0)->model,
            TwoViewModel::kEssential);
  EXPECT_THROW(EstimateCentralTwoViewPose(RelativePoseOptions(), planar.correspondences, 1.5),
               InputError);
  EXPECT_EQ(TwoViewModelName(TwoViewModel::kHomography), "homography");
}

TEST(GeometryRelativePose, CentralIsExactWithoutNoise) {
  const Scene scene = MakeCentralScene(5, 200, 0.0, 0.2);
  // Tight thresholds: a random outlier near its epipolar line passes a
  // loose one and then pulls the estimate by a fraction of the threshold.
  RelativePoseOptions options;
  options.ransac_max_error_deg = 0.05;
  options.max_error_deg = 0.01;
  options.loss_scale_deg = 0.01;
  const std::optional<RelativePoseResult> result =
      EstimateCentralRelativePose(options, scene.correspondences);
  ASSERT_TRUE(result);
  EXPECT_LT(RotationErrorDeg(result->first_from_second, scene.first_from_second), 1e-6);
  EXPECT_LT(AngleDeg(result->first_from_second.translation, scene.first_from_second.translation),
            1e-6);
  EXPECT_LT(result->rms_error_deg, 1e-6);
}

TEST(GeometryRelativePose, TooFewMatchesAndBadInput) {
  Scene scene = MakeRigScene(6, 40, 0.0, 0.0);
  std::vector<RelativeCorrespondence> few(scene.correspondences.begin(),
                                          scene.correspondences.begin() + 8);
  EXPECT_FALSE(EstimateGeneralizedRelativePose(RelativePoseOptions(), scene.body_from_cam, few));
  EXPECT_FALSE(EstimateCentralRelativePose(RelativePoseOptions(), few));
  scene.correspondences[3].camera2 = 4;
  try {
    EstimateGeneralizedRelativePose(RelativePoseOptions(), scene.body_from_cam,
                                    scene.correspondences);
    ADD_FAILURE() << "expected InputError";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("correspondences[3].camera"), std::string::npos);
  }
  RelativePoseOptions options;
  options.min_inliers = 2;
  EXPECT_THROW(options.Check(), InputError);
}

}  // namespace
}  // namespace mcoo
