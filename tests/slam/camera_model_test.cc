// The CameraModel interface: names, parsing, the factory's validation, the
// validity domain of each model and the image helpers.

#include <cmath>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Core>

#include "graph/util/error.h"
#include "slam/camera/camera_model.h"

namespace mcoo {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

using P = ProjectionType;
using D = DistortionType;

Eigen::Vector3d Ray(double theta, double phi = 0.3) {
  return Eigen::Vector3d(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi),
                         std::cos(theta));
}

// The InputError message CreateCameraModel throws, or "" when it succeeds.
std::string CreateError(P projection, D distortion, std::vector<double> intrinsics,
                        std::vector<double> distortion_coeffs, int width = 640, int height = 480) {
  try {
    CreateCameraModel(projection, distortion, width, height, std::move(intrinsics),
                      std::move(distortion_coeffs));
  } catch (const InputError& error) {
    return error.what();
  }
  return "";
}

TEST(CameraNames, ProjectionAndDistortionNamesRoundTrip) {
  for (const P projection : {P::kPinhole, P::kUnified, P::kDoubleSphere, P::kEucm}) {
    EXPECT_EQ(ParseProjection(ProjectionName(projection)), projection);
  }
  for (const D distortion : {D::kNone, D::kRadtan, D::kEquidistant}) {
    EXPECT_EQ(ParseDistortion(DistortionName(distortion)), distortion);
  }
  EXPECT_EQ(ProjectionName(P::kUnified), "omni");
  EXPECT_EQ(ProjectionName(P::kDoubleSphere), "ds");
  EXPECT_EQ(DistortionName(D::kEquidistant), "equidistant");
}

TEST(CameraNames, ParsingAcceptsKalibrNamesAndAliases) {
  EXPECT_EQ(ParseProjection("pinhole"), P::kPinhole);
  EXPECT_EQ(ParseProjection("omni"), P::kUnified);
  EXPECT_EQ(ParseProjection("mei"), P::kUnified);
  EXPECT_EQ(ParseProjection("unified"), P::kUnified);
  EXPECT_EQ(ParseProjection("ds"), P::kDoubleSphere);
  EXPECT_EQ(ParseProjection("double_sphere"), P::kDoubleSphere);
  EXPECT_EQ(ParseProjection("eucm"), P::kEucm);
  EXPECT_EQ(ParseProjection(" Omni "), P::kUnified);
  EXPECT_EQ(ParseProjection("fisheye"), std::nullopt);
  EXPECT_EQ(ParseProjection(""), std::nullopt);

  EXPECT_EQ(ParseDistortion("none"), D::kNone);
  EXPECT_EQ(ParseDistortion("radtan"), D::kRadtan);
  EXPECT_EQ(ParseDistortion("plumb_bob"), D::kRadtan);
  EXPECT_EQ(ParseDistortion("equidistant"), D::kEquidistant);
  EXPECT_EQ(ParseDistortion("equi"), D::kEquidistant);
  EXPECT_EQ(ParseDistortion("kannala_brandt"), D::kEquidistant);
  EXPECT_EQ(ParseDistortion("fisheye"), D::kEquidistant);
  EXPECT_EQ(ParseDistortion("RadTan"), D::kRadtan);
  EXPECT_EQ(ParseDistortion("fov"), std::nullopt);
}

TEST(CameraNames, ModelNameJoinsProjectionAndDistortion) {
  EXPECT_EQ(
      CreateCameraModel(P::kPinhole, D::kRadtan, 640, 480, {400, 400, 320, 240}, {0.1, 0.01, 0, 0})
          ->Name(),
      "pinhole-radtan");
  EXPECT_EQ(
      CreateCameraModel(P::kPinhole, D::kEquidistant, 640, 480, {400, 400, 320, 240}, {0, 0, 0, 0})
          ->Name(),
      "pinhole-equidistant");
  EXPECT_EQ(CreateCameraModel(P::kUnified, D::kNone, 640, 480, {1, 400, 400, 320, 240}, {})->Name(),
            "omni-none");
  EXPECT_EQ(
      CreateCameraModel(P::kDoubleSphere, D::kNone, 640, 480, {0, 0.5, 400, 400, 320, 240}, {})
          ->Name(),
      "ds-none");
}

TEST(CameraFactory, CountsAndSupportedCombinations) {
  EXPECT_EQ(ExpectedIntrinsicsCount(P::kPinhole), 4u);
  EXPECT_EQ(ExpectedIntrinsicsCount(P::kUnified), 5u);
  EXPECT_EQ(ExpectedIntrinsicsCount(P::kDoubleSphere), 6u);
  EXPECT_EQ(ExpectedIntrinsicsCount(P::kEucm), 6u);
  EXPECT_EQ(ExpectedDistortionCount(D::kNone), 0u);
  EXPECT_EQ(ExpectedDistortionCount(D::kRadtan), 4u);
  EXPECT_EQ(ExpectedDistortionCount(D::kEquidistant), 4u);

  EXPECT_TRUE(IsSupportedCombination(P::kPinhole, D::kNone));
  EXPECT_TRUE(IsSupportedCombination(P::kPinhole, D::kRadtan));
  EXPECT_TRUE(IsSupportedCombination(P::kPinhole, D::kEquidistant));
  EXPECT_TRUE(IsSupportedCombination(P::kUnified, D::kNone));
  EXPECT_TRUE(IsSupportedCombination(P::kUnified, D::kRadtan));
  EXPECT_FALSE(IsSupportedCombination(P::kUnified, D::kEquidistant));
  EXPECT_TRUE(IsSupportedCombination(P::kDoubleSphere, D::kNone));
  EXPECT_FALSE(IsSupportedCombination(P::kDoubleSphere, D::kRadtan));
  EXPECT_FALSE(IsSupportedCombination(P::kDoubleSphere, D::kEquidistant));
  EXPECT_TRUE(IsSupportedCombination(P::kEucm, D::kNone));
  EXPECT_FALSE(IsSupportedCombination(P::kEucm, D::kRadtan));
  EXPECT_FALSE(IsSupportedCombination(P::kEucm, D::kEquidistant));
}

TEST(CameraFactory, CreatesEveryCombinationWithItsParameters) {
  const auto camera = CreateCameraModel(P::kUnified, D::kRadtan, 752, 480,
                                        {1.5, 400, 401, 376, 240}, {-0.1, 0.02, 1e-4, 2e-4});
  EXPECT_EQ(camera->projection(), P::kUnified);
  EXPECT_EQ(camera->distortion(), D::kRadtan);
  EXPECT_EQ(camera->width(), 752);
  EXPECT_EQ(camera->height(), 480);
  EXPECT_EQ(camera->intrinsics(), (std::vector<double>{1.5, 400, 401, 376, 240}));
  EXPECT_EQ(camera->distortion_coeffs(), (std::vector<double>{-0.1, 0.02, 1e-4, 2e-4}));
  EXPECT_EQ(CreateError(P::kPinhole, D::kNone, {400, 400, 320, 240}, {}), "");
  EXPECT_EQ(CreateError(P::kEucm, D::kNone, {1.0, 0.5, 400, 400, 320, 240}, {}), "");
  EXPECT_EQ(CreateError(P::kDoubleSphere, D::kNone, {-1.0, 0.0, 400, 400, 320, 240}, {}), "");
}

TEST(CameraFactory, RejectsWrongCountsNamingTheField) {
  EXPECT_EQ(CreateError(P::kUnified, D::kNone, {400, 400, 320, 240}, {}),
            "intrinsics: omni expects 5 values [xi fx fy cx cy], got 4");
  EXPECT_EQ(CreateError(P::kPinhole, D::kNone, {400, 400, 320}, {}),
            "intrinsics: pinhole expects 4 values [fx fy cx cy], got 3");
  EXPECT_EQ(CreateError(P::kDoubleSphere, D::kNone, {0.1, 400, 400, 320, 240}, {}),
            "intrinsics: ds expects 6 values [xi alpha fx fy cx cy], got 5");
  EXPECT_EQ(CreateError(P::kEucm, D::kNone, {}, {}),
            "intrinsics: eucm expects 6 values [alpha beta fx fy cx cy], got 0");
  EXPECT_EQ(CreateError(P::kPinhole, D::kRadtan, {400, 400, 320, 240}, {0.1, 0.1, 0.0}),
            "distortion_coeffs: radtan expects 4 values [k1 k2 p1 p2], got 3");
  EXPECT_EQ(CreateError(P::kPinhole, D::kEquidistant, {400, 400, 320, 240}, {0.1, 0, 0, 0, 0}),
            "distortion_coeffs: equidistant expects 4 values [k1 k2 k3 k4], got 5");
  EXPECT_EQ(CreateError(P::kUnified, D::kNone, {1, 400, 400, 320, 240}, {0.1}),
            "distortion_coeffs: none expects 0 values [], got 1");
}

TEST(CameraFactory, RejectsUnsupportedCombinations) {
  EXPECT_EQ(CreateError(P::kDoubleSphere, D::kRadtan, {0, 0.5, 400, 400, 320, 240}, {0, 0, 0, 0}),
            "distortion_model: ds does not support radtan (supported: none)");
  EXPECT_EQ(CreateError(P::kUnified, D::kEquidistant, {1, 400, 400, 320, 240}, {0, 0, 0, 0}),
            "distortion_model: omni does not support equidistant (supported: none, radtan)");
  EXPECT_NE(CreateError(P::kEucm, D::kEquidistant, {0.5, 1, 400, 400, 320, 240}, {0, 0, 0, 0})
                .find("distortion_model: eucm does not support equidistant"),
            std::string::npos);
}

TEST(CameraFactory, RejectsBadValuesNamingTheParameter) {
  EXPECT_EQ(CreateError(P::kPinhole, D::kNone, {0, 400, 320, 240}, {}),
            "intrinsics: fx must be > 0, got 0");
  EXPECT_EQ(CreateError(P::kPinhole, D::kNone, {400, -2, 320, 240}, {}),
            "intrinsics: fy must be > 0, got -2");
  EXPECT_EQ(CreateError(P::kUnified, D::kNone, {1, -400, 400, 320, 240}, {}),
            "intrinsics: fx must be > 0, got -400");
  EXPECT_EQ(CreateError(P::kUnified, D::kNone, {-0.5, 400, 400, 320, 240}, {}),
            "intrinsics: xi must be >= 0, got -0.5");
  EXPECT_EQ(CreateError(P::kDoubleSphere, D::kNone, {0.1, 1.5, 400, 400, 320, 240}, {}),
            "intrinsics: alpha must be in [0, 1], got 1.5");
  EXPECT_EQ(CreateError(P::kDoubleSphere, D::kNone, {1.2, 0.5, 400, 400, 320, 240}, {}),
            "intrinsics: xi must be in [-1, 1], got 1.2");
  EXPECT_EQ(CreateError(P::kEucm, D::kNone, {-0.1, 1, 400, 400, 320, 240}, {}),
            "intrinsics: alpha must be in [0, 1], got -0.1");
  EXPECT_EQ(CreateError(P::kEucm, D::kNone, {0.5, 0, 400, 400, 320, 240}, {}),
            "intrinsics: beta must be > 0, got 0");
  EXPECT_EQ(CreateError(P::kPinhole, D::kNone, {400, 400, NAN, 240}, {}),
            "intrinsics: cx must be finite, got nan");
  EXPECT_EQ(CreateError(P::kPinhole, D::kRadtan, {400, 400, 320, 240}, {0, INFINITY, 0, 0}),
            "distortion_coeffs: k2 must be finite, got inf");
  EXPECT_EQ(CreateError(P::kPinhole, D::kNone, {400, 400, 320, 240}, {}, 0, 480),
            "resolution: width and height must be > 0, got 0x480");
  EXPECT_EQ(CreateError(P::kPinhole, D::kNone, {400, 400, 320, 240}, {}, 640, -1),
            "resolution: width and height must be > 0, got 640x-1");
}

TEST(CameraValidity, PinholeRejectsPointsBehindAndBeyondItsLimit) {
  const auto camera = CreateCameraModel(P::kPinhole, D::kNone, 640, 480, {400, 400, 320, 240}, {});
  EXPECT_TRUE(camera->Project(Eigen::Vector3d(0.1, 0.2, 1.0)).has_value());
  EXPECT_FALSE(camera->Project(Eigen::Vector3d(0.1, 0.2, -1.0)).has_value());
  EXPECT_FALSE(camera->Project(Eigen::Vector3d(0.1, 0.2, 0.0)).has_value());
  EXPECT_FALSE(camera->Project(Eigen::Vector3d(0.0, 0.0, 0.0)).has_value());
  EXPECT_FALSE(camera->Project(Eigen::Vector3d(0.0, 0.0, -1e-300)).has_value());
  EXPECT_NEAR(camera->MaxIncidenceAngle(), 89.0 * kDeg, 1e-12);
  EXPECT_TRUE(camera->Project(Ray(88.9 * kDeg)).has_value());
  EXPECT_FALSE(camera->Project(Ray(89.1 * kDeg)).has_value());
  EXPECT_FALSE(camera->Project(Eigen::Vector3d(1.0, 0.0, 1e-300)).has_value());
  // Far outside the image is still a valid projection (InImage decides).
  const std::optional<Eigen::Vector2d> far = camera->Project(Ray(80 * kDeg, 0.0));
  ASSERT_TRUE(far.has_value());
  EXPECT_NEAR(far->x(), 320 + 400 * std::tan(80 * kDeg), 1e-9);
  EXPECT_FALSE(camera->InImage(*far));
}

TEST(CameraValidity, RadtanIsCutWhereTheRadialPartFolds) {
  // d/dr [r (1 + k1 r^2)] = 1 + 3 k1 r^2 vanishes at r = 1 / sqrt(-3 k1).
  const double k1 = -0.28;
  const auto camera = CreateCameraModel(P::kPinhole, D::kRadtan, 640, 480, {380, 380, 320, 240},
                                        {k1, 0.0, 0.0, 0.0});
  const double r_max = 1.0 / std::sqrt(-3.0 * k1);
  EXPECT_NEAR(camera->MaxIncidenceAngle(), std::atan(r_max), 1e-12);
  EXPECT_TRUE(camera->Project(Eigen::Vector3d(0.999 * r_max, 0.0, 1.0)).has_value());
  EXPECT_FALSE(camera->Project(Eigen::Vector3d(1.001 * r_max, 0.0, 1.0)).has_value());
  // Beyond the fold the same pixel would have a second preimage; the image
  // of the valid domain ends at r_max (1 + k1 r_max^2).
  const double r_d_max = r_max * (1.0 + k1 * r_max * r_max);
  EXPECT_TRUE(camera->Unproject(Eigen::Vector2d(320 + 380 * 0.999 * r_d_max, 240)).has_value());
  EXPECT_FALSE(camera->Unproject(Eigen::Vector2d(320 + 380 * 1.001 * r_d_max, 240)).has_value());

  // With k2 the fold is the smallest root of 1 + 3 k1 s + 5 k2 s^2 (s = r^2).
  const double k2 = 0.03;
  const auto with_k2 = CreateCameraModel(P::kPinhole, D::kRadtan, 640, 480, {380, 380, 320, 240},
                                         {-0.4, k2, 0.0, 0.0});
  const double s = (1.2 - std::sqrt(1.44 - 20.0 * k2)) / (10.0 * k2);
  EXPECT_NEAR(with_k2->MaxIncidenceAngle(), std::atan(std::sqrt(s)), 1e-12);
  // Monotonic everywhere: only the 89 degree pinhole limit applies.
  const auto euroc =
      CreateCameraModel(P::kPinhole, D::kRadtan, 752, 480, {458.654, 457.296, 367.215, 248.375},
                        {-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05});
  EXPECT_NEAR(euroc->MaxIncidenceAngle(), 89.0 * kDeg, 1e-12);
}

TEST(CameraValidity, UnifiedRadtanIsCutWhereTheRadialPartFolds) {
  // r (1 + k1 r^2 + k2 r^4) rises to a fold at s = r^2 = 1.8 - sqrt(1.24),
  // falls, then rises again: beyond the fold's image a pixel has a second
  // preimage far out, which Unproject must not return.
  const double k1 = -0.6;
  const double k2 = 0.1;
  const double xi = 0.5;
  const auto camera = CreateCameraModel(P::kUnified, D::kRadtan, 640, 480, {xi, 300, 300, 320, 240},
                                        {k1, k2, 0.0, 0.0});
  const double s = 1.8 - std::sqrt(1.24);
  const double r_max = std::sqrt(s);
  const double r_d_max = r_max * (1.0 + k1 * s + k2 * s * s);
  // The incidence angle of the fold, from lifting m = (r_max, 0) to the sphere.
  const double lambda = (xi + std::sqrt(1.0 + (1.0 - xi * xi) * s)) / (1.0 + s);
  EXPECT_NEAR(camera->MaxIncidenceAngle(), std::atan2(lambda * r_max, lambda - xi), 1e-9);
  EXPECT_TRUE(camera->Unproject(Eigen::Vector2d(320 + 300 * 0.999 * r_d_max, 240)).has_value());
  for (const double beyond : {1.001, 1.1, 1.5, 3.0}) {
    EXPECT_FALSE(camera->Unproject(Eigen::Vector2d(320 + 300 * beyond * r_d_max, 240)).has_value())
        << beyond;
  }
}

TEST(CameraValidity, KannalaBrandtStopsWhereThetaDStopsIncreasing) {
  // theta_d = theta (1 + k1 theta^2) peaks at theta = 1 / sqrt(-3 k1).
  const double k1 = -0.1;
  const auto camera = CreateCameraModel(P::kPinhole, D::kEquidistant, 640, 480,
                                        {200, 200, 320, 240}, {k1, 0, 0, 0});
  const double theta_max = 1.0 / std::sqrt(-3.0 * k1);
  EXPECT_NEAR(camera->MaxIncidenceAngle(), theta_max, 1e-12);
  EXPECT_GT(theta_max, kPi / 2);
  EXPECT_TRUE(camera->Project(Ray(theta_max - 1e-4)).has_value());
  EXPECT_FALSE(camera->Project(Ray(theta_max + 1e-4)).has_value());
  // Beyond 90 degrees the point is behind the camera, as a fisheye sees it.
  const std::optional<Eigen::Vector2d> behind = camera->Project(Ray(100 * kDeg, 0.0));
  ASSERT_TRUE(behind.has_value());
  const double theta = 100 * kDeg;
  EXPECT_NEAR(behind->x(), 320 + 200 * theta * (1 + k1 * theta * theta), 1e-9);
  EXPECT_NEAR(behind->y(), 240, 1e-9);

  // Without a fold the limit is pi, where the map stops being injective.
  const auto full =
      CreateCameraModel(P::kPinhole, D::kEquidistant, 640, 480, {100, 100, 320, 240}, {0, 0, 0, 0});
  EXPECT_DOUBLE_EQ(full->MaxIncidenceAngle(), kPi);
  EXPECT_TRUE(full->Project(Ray(179.9 * kDeg)).has_value());
  EXPECT_FALSE(full->Project(Eigen::Vector3d(0, 0, -1)).has_value());
  EXPECT_FALSE(full->Unproject(Eigen::Vector2d(320 + 100 * kPi, 240)).has_value());
  const std::optional<Eigen::Vector3d> centre = full->Unproject(Eigen::Vector2d(320, 240));
  ASSERT_TRUE(centre.has_value());
  EXPECT_EQ(*centre, Eigen::Vector3d(0, 0, 1));
}

TEST(CameraValidity, UnifiedDomainDependsOnXi) {
  // xi <= 1: the shifted point must stay in front, z / |p| > -xi.
  const auto low =
      CreateCameraModel(P::kUnified, D::kNone, 640, 480, {0.6, 300, 300, 320, 240}, {});
  EXPECT_NEAR(low->MaxIncidenceAngle(), std::acos(-0.6), 1e-12);
  EXPECT_TRUE(low->Project(Ray(std::acos(-0.6) - 1e-6)).has_value());
  EXPECT_FALSE(low->Project(Ray(std::acos(-0.6) + 1e-6)).has_value());
  // Every normalized radius lifts for xi <= 1.
  EXPECT_TRUE(low->Unproject(Eigen::Vector2d(320 + 300 * 1e3, 240)).has_value());

  // xi > 1: the radius sin t / (cos t + xi) peaks at cos t = -1 / xi, where
  // r^2 = 1 / (xi^2 - 1).
  const double xi = 1.8;
  const auto high =
      CreateCameraModel(P::kUnified, D::kNone, 640, 480, {xi, 300, 300, 320, 240}, {});
  EXPECT_NEAR(high->MaxIncidenceAngle(), std::acos(-1.0 / xi), 1e-12);
  EXPECT_TRUE(high->Project(Ray(std::acos(-1.0 / xi) - 1e-6)).has_value());
  EXPECT_FALSE(high->Project(Ray(std::acos(-1.0 / xi) + 1e-6)).has_value());
  const double r_max = 1.0 / std::sqrt(xi * xi - 1.0);
  EXPECT_TRUE(high->Unproject(Eigen::Vector2d(320 + 300 * 0.999 * r_max, 240)).has_value());
  EXPECT_FALSE(high->Unproject(Eigen::Vector2d(320 + 300 * 1.001 * r_max, 240)).has_value());

  // xi = 1: everything but the back pole.
  const auto one =
      CreateCameraModel(P::kUnified, D::kNone, 640, 480, {1.0, 300, 300, 320, 240}, {});
  EXPECT_TRUE(one->Project(Ray(179.0 * kDeg)).has_value());
  EXPECT_FALSE(one->Project(Eigen::Vector3d(0, 0, -2)).has_value());
}

TEST(CameraValidity, DoubleSphereAndEucmDomains) {
  const double xi = -0.2;
  const double alpha = 0.6;
  const auto ds =
      CreateCameraModel(P::kDoubleSphere, D::kNone, 512, 512, {xi, alpha, 158, 158, 256, 256}, {});
  const double w1 = (1 - alpha) / alpha;
  const double w2 = (w1 + xi) / std::sqrt(2 * w1 * xi + xi * xi + 1);
  EXPECT_NEAR(ds->MaxIncidenceAngle(), std::acos(-w2), 1e-12);
  EXPECT_FALSE(ds->Project(Ray(std::acos(-w2) + 1e-6)).has_value());
  // Unproject needs r^2 < 1 / (2 alpha - 1) for alpha > 0.5.
  const double r_max = 1.0 / std::sqrt(2 * alpha - 1);
  EXPECT_FALSE(ds->Unproject(Eigen::Vector2d(256 + 158 * 1.001 * r_max, 256)).has_value());

  const double beta = 1.1;
  const auto eucm =
      CreateCameraModel(P::kEucm, D::kNone, 512, 512, {alpha, beta, 157, 157, 256, 256}, {});
  // z > -w rho with rho = sqrt(beta (x^2 + y^2) + z^2), w = (1 - alpha) / alpha.
  const double w = (1 - alpha) / alpha;
  const double limit = std::atan2(std::sqrt(1 - w * w) / std::sqrt(beta), -w);
  EXPECT_NEAR(eucm->MaxIncidenceAngle(), limit, 1e-12);
  EXPECT_TRUE(eucm->Project(Ray(limit - 1e-6)).has_value());
  EXPECT_FALSE(eucm->Project(Ray(limit + 1e-6)).has_value());
  const double eucm_r_max = 1.0 / std::sqrt((2 * alpha - 1) * beta);
  EXPECT_FALSE(eucm->Unproject(Eigen::Vector2d(256 + 157 * 1.001 * eucm_r_max, 256)).has_value());
  EXPECT_TRUE(eucm->Unproject(Eigen::Vector2d(256 + 157 * 0.99 * eucm_r_max, 256)).has_value());
}

TEST(CameraImage, InImageUsesPixelCentresAndBorder) {
  const auto camera = CreateCameraModel(P::kPinhole, D::kNone, 640, 480, {400, 400, 320, 240}, {});
  EXPECT_TRUE(camera->InImage(Eigen::Vector2d(0, 0)));
  EXPECT_TRUE(camera->InImage(Eigen::Vector2d(-0.5, -0.5)));
  EXPECT_TRUE(camera->InImage(Eigen::Vector2d(639.4, 479.4)));
  EXPECT_FALSE(camera->InImage(Eigen::Vector2d(639.5, 100)));
  EXPECT_FALSE(camera->InImage(Eigen::Vector2d(100, 479.5)));
  EXPECT_FALSE(camera->InImage(Eigen::Vector2d(-0.6, 100)));
  EXPECT_FALSE(camera->InImage(Eigen::Vector2d(NAN, 100)));
  EXPECT_TRUE(camera->InImage(Eigen::Vector2d(10, 10), 10));
  EXPECT_FALSE(camera->InImage(Eigen::Vector2d(9, 10), 10));
  EXPECT_FALSE(camera->InImage(Eigen::Vector2d(630, 10), 10));

  EXPECT_TRUE(camera->IsVisible(Eigen::Vector3d(0, 0, 1)));
  EXPECT_FALSE(camera->IsVisible(Eigen::Vector3d(0, 0, -1)));
  EXPECT_FALSE(camera->IsVisible(Eigen::Vector3d(2, 0, 1)));  // projects to x = 1120
  EXPECT_TRUE(camera->IsVisible(Eigen::Vector3d(0.7, 0, 1)));
  EXPECT_FALSE(camera->IsVisible(Eigen::Vector3d(0.7, 0, 1), 50));
}

TEST(CameraImage, IncidenceAngle) {
  EXPECT_DOUBLE_EQ(CameraModel::IncidenceAngle(Eigen::Vector3d(0, 0, 5)), 0.0);
  EXPECT_DOUBLE_EQ(CameraModel::IncidenceAngle(Eigen::Vector3d(1, 0, 1)), kPi / 4);
  EXPECT_DOUBLE_EQ(CameraModel::IncidenceAngle(Eigen::Vector3d(0, -3, 0)), kPi / 2);
  EXPECT_DOUBLE_EQ(CameraModel::IncidenceAngle(Eigen::Vector3d(0, 0, -2)), kPi);
  EXPECT_NEAR(CameraModel::IncidenceAngle(Ray(2.5, 1.0) * 7), 2.5, 1e-12);
}

TEST(CameraImage, CloneIsAnIndependentEqualCamera) {
  std::unique_ptr<CameraModel> original = CreateCameraModel(
      P::kUnified, D::kRadtan, 640, 480, {1.7, 370, 372, 318, 241}, {-0.2, 0.05, 3e-4, -2e-4});
  const std::unique_ptr<CameraModel> copy = original->Clone();
  EXPECT_EQ(copy->Name(), original->Name());
  EXPECT_EQ(copy->intrinsics(), original->intrinsics());
  EXPECT_EQ(copy->MaxIncidenceAngle(), original->MaxIncidenceAngle());
  const Eigen::Vector3d point(0.3, -0.8, -0.2);
  const std::optional<Eigen::Vector2d> expected = original->Project(point);
  ASSERT_TRUE(expected.has_value());
  original.reset();
  EXPECT_EQ(copy->Project(point), expected);
  EXPECT_TRUE(copy->Unproject(*expected).has_value());
}

}  // namespace
}  // namespace mcoo
