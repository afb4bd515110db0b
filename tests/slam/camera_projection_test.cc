// Round trips and Jacobians of every camera model on realistic parameters.

#include <algorithm>
#include <cmath>
#include <memory>
#include <optional>
#include <ostream>
#include <random>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Core>

#include "slam/camera/camera_model.h"

namespace mcoo {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

struct CameraCase {
  std::string label;
  ProjectionType projection;
  DistortionType distortion;
  int width;
  int height;
  std::vector<double> intrinsics;
  std::vector<double> distortion_coeffs;
  bool fisheye;               // must see beyond 90 degrees
  double min_valid_fraction;  // of the image pixels that must unproject
};

std::ostream& operator<<(std::ostream& stream, const CameraCase& test_case) {
  return stream << test_case.label;
}

CameraCase Case(std::string label, ProjectionType projection, DistortionType distortion, int width,
                int height, std::vector<double> intrinsics, std::vector<double> distortion_coeffs,
                bool fisheye, double min_valid_fraction) {
  return {std::move(label),
          projection,
          distortion,
          width,
          height,
          std::move(intrinsics),
          std::move(distortion_coeffs),
          fisheye,
          min_valid_fraction};
}

std::vector<CameraCase> Cases() {
  using P = ProjectionType;
  using D = DistortionType;
  std::vector<CameraCase> cases;
  cases.push_back(Case("pinhole_none", P::kPinhole, D::kNone, 640, 480, {500, 505, 319.5, 239.5},
                       {}, false, 1.0));
  // EuRoC cam0 (Kalibr pinhole-radtan).
  cases.push_back(Case("pinhole_radtan_euroc", P::kPinhole, D::kRadtan, 752, 480,
                       {458.654, 457.296, 367.215, 248.375},
                       {-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05}, false, 1.0));
  // Barrel distortion with k2 = 0: the radial part folds back at
  // r = 1 / sqrt(3 * 0.28), so the image corners must be rejected.
  cases.push_back(Case("pinhole_radtan_folding", P::kPinhole, D::kRadtan, 640, 480,
                       {380, 380, 320, 240}, {-0.28, 0.0, 1e-4, -2e-4}, false, 0.7));
  // TUM-VI 512x512 cam0 (Kalibr pinhole-equidistant), about 195 degrees.
  cases.push_back(
      Case("kb_tumvi", P::kPinhole, D::kEquidistant, 512, 512,
           {190.97847715128717, 190.9733070521226, 254.93170605935475, 256.8974428996504},
           {0.0034823894022493434, 0.0007150348452162257, -0.0020532361418706202,
            0.00020293673591811182},
           true, 1.0));
  // A 640x480 fisheye whose image circle reaches 210 degrees.
  cases.push_back(Case("kb_wide", P::kPinhole, D::kEquidistant, 640, 480, {130, 131, 321, 238},
                       {-0.012, 0.002, -0.0008, 0.00005}, true, 0.85));
  // MEI fisheyes beyond 180 degrees (xi > 1), at xi = 1 and below.
  cases.push_back(Case("omni_radtan_xi17", P::kUnified, D::kRadtan, 640, 480,
                       {1.7, 370, 372, 318, 241}, {-0.2, 0.05, 3e-4, -2e-4}, true, 0.58));
  cases.push_back(Case("omni_radtan_xi19", P::kUnified, D::kRadtan, 640, 480,
                       {1.9, 420, 421, 322, 239}, {-0.25, 0.06, -1e-4, 2e-4}, true, 0.55));
  cases.push_back(Case("omni_none_xi1", P::kUnified, D::kNone, 640, 480, {1.0, 180, 180, 320, 240},
                       {}, true, 1.0));
  cases.push_back(Case("omni_radtan_xi09", P::kUnified, D::kRadtan, 640, 480,
                       {0.9, 230, 231, 320, 240}, {-0.05, 0.01, 0.0, 0.0}, true, 1.0));
  // Double sphere and EUCM close to the TUM-VI calibrations of the papers.
  cases.push_back(Case("ds_tumvi", P::kDoubleSphere, D::kNone, 512, 512,
                       {-0.2, 0.6, 158.0, 158.2, 254.9, 256.9}, {}, true, 0.99));
  cases.push_back(Case("ds_positive_xi", P::kDoubleSphere, D::kNone, 640, 480,
                       {0.4, 0.45, 170, 170, 320, 240}, {}, true, 1.0));
  cases.push_back(Case("eucm_tumvi", P::kEucm, D::kNone, 512, 512,
                       {0.6, 1.1, 157.0, 157.1, 254.9, 256.9}, {}, true, 0.97));
  cases.push_back(Case("eucm_low_alpha", P::kEucm, D::kNone, 640, 480,
                       {0.4, 0.9, 100, 101, 320, 240}, {}, true, 1.0));
  return cases;
}

class CameraProjectionTest : public ::testing::TestWithParam<CameraCase> {
 protected:
  void SetUp() override {
    const CameraCase& c = GetParam();
    camera_ = CreateCameraModel(c.projection, c.distortion, c.width, c.height, c.intrinsics,
                                c.distortion_coeffs);
  }

  // A unit ray at incidence `theta` and azimuth `phi`.
  static Eigen::Vector3d Ray(double theta, double phi) {
    return Eigen::Vector3d(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi),
                           std::cos(theta));
  }

  std::unique_ptr<CameraModel> camera_;
  std::mt19937 random_{20240611};
};

// Every pixel of a dense grid (edges and corners included) that unprojects
// must come back to itself, and a pixel may only be rejected where it lies
// outside the image of the model's valid domain.
TEST_P(CameraProjectionTest, PixelRoundTripOverTheWholeImage) {
  const CameraCase& c = GetParam();
  const std::vector<double>& k = c.intrinsics;
  const size_t f = k.size() - 4;  // index of fx
  std::uniform_real_distribution<double> depth(0.05, 200.0);
  std::vector<double> xs;
  std::vector<double> ys;
  for (double x = 0.0; x < c.width - 1; x += 3.0) xs.push_back(x);
  for (double y = 0.0; y < c.height - 1; y += 3.0) ys.push_back(y);
  xs.push_back(c.width - 1.0);
  ys.push_back(c.height - 1.0);
  xs.push_back(-0.5);
  ys.push_back(-0.5);

  int total = 0;
  int valid = 0;
  int beyond_90 = 0;
  double worst_error = 0.0;
  for (const double y : ys) {
    for (const double x : xs) {
      ++total;
      const Eigen::Vector2d pixel(x, y);
      const std::optional<Eigen::Vector3d> bearing = camera_->Unproject(pixel);
      if (!bearing) {
        // Rejected: the boundary ray in this pixel's direction must project
        // no farther out than the pixel.
        const double mx = (x - k[f + 2]) / k[f];
        const double my = (y - k[f + 3]) / k[f + 1];
        const double phi = std::atan2(my, mx);
        const std::optional<Eigen::Vector2d> edge =
            camera_->Project(Ray(camera_->MaxIncidenceAngle() * (1.0 - 1e-6), phi));
        ASSERT_TRUE(edge.has_value());
        const double edge_radius =
            std::hypot((edge->x() - k[f + 2]) / k[f], (edge->y() - k[f + 3]) / k[f + 1]);
        EXPECT_GE(std::hypot(mx, my), edge_radius * (1.0 - 2e-3))
            << "rejected pixel " << x << "," << y << " inside the valid image";
        continue;
      }
      ++valid;
      ASSERT_NEAR(bearing->norm(), 1.0, 1e-12);
      if (bearing->z() < 0.0) ++beyond_90;
      ASSERT_LT(CameraModel::IncidenceAngle(*bearing), camera_->MaxIncidenceAngle());
      const std::optional<Eigen::Vector2d> back = camera_->Project(*bearing * depth(random_));
      ASSERT_TRUE(back.has_value()) << "pixel " << x << "," << y;
      const double error = (*back - pixel).norm();
      worst_error = std::max(worst_error, error);
      ASSERT_LT(error, 1e-6) << "pixel " << x << "," << y;
    }
  }
  EXPECT_GE(valid, c.min_valid_fraction * total)
      << valid << " of " << total << " pixels unprojected";
  if (c.fisheye) {
    EXPECT_GT(beyond_90, 0) << "no bearing beyond 90 degrees";
  } else {
    EXPECT_EQ(beyond_90, 0);
  }
  std::ostringstream worst;
  worst << std::scientific << worst_error;
  RecordProperty("worst_pixel_error", worst.str());
  RecordProperty("valid_fraction", std::to_string(static_cast<double>(valid) / total));
  RecordProperty("beyond_90", beyond_90);
}

// Random points up to the maximum incidence angle come back as their bearing.
TEST_P(CameraProjectionTest, PointRoundTripUpToMaxIncidence) {
  const double max_angle = camera_->MaxIncidenceAngle();
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  int beyond_90 = 0;
  for (int i = 0; i < 3000; ++i) {
    // Mix uniform angles with angles crowded against the limit.
    const double fraction = i % 4 == 0 ? 1.0 - 1e-3 * unit(random_) : 0.999 * unit(random_);
    const double theta = fraction * max_angle;
    const Eigen::Vector3d ray = Ray(theta, 2.0 * kPi * unit(random_));
    const double depth = std::exp(std::log(0.01) + unit(random_) * std::log(1e5));
    const std::optional<Eigen::Vector2d> pixel = camera_->Project(ray * depth);
    ASSERT_TRUE(pixel.has_value()) << "theta " << theta / kDeg << " deg";
    const std::optional<Eigen::Vector3d> bearing = camera_->Unproject(*pixel);
    ASSERT_TRUE(bearing.has_value()) << "theta " << theta / kDeg << " deg";
    ASSERT_LT((*bearing - ray).norm(), 1e-9) << "theta " << theta / kDeg << " deg";
    if (theta > kPi / 2) ++beyond_90;
  }
  if (GetParam().fisheye) {
    EXPECT_GT(beyond_90, 0);
  }
}

// Just inside the maximum incidence angle projects; just beyond does not.
TEST_P(CameraProjectionTest, MaxIncidenceAngleIsTheDomainBoundary) {
  const double max_angle = camera_->MaxIncidenceAngle();
  EXPECT_GT(max_angle, 0.0);
  EXPECT_LE(max_angle, kPi);
  if (GetParam().fisheye) {
    EXPECT_GT(max_angle, kPi / 2);
  } else {
    EXPECT_LT(max_angle, kPi / 2);
  }
  for (double phi = 0.0; phi < 2.0 * kPi; phi += 0.1) {
    EXPECT_TRUE(camera_->Project(3.0 * Ray(max_angle - 1e-6, phi)).has_value()) << phi;
    if (max_angle + 1e-6 < kPi) {
      EXPECT_FALSE(camera_->Project(3.0 * Ray(max_angle + 1e-6, phi)).has_value()) << phi;
    }
  }
  EXPECT_FALSE(camera_->Project(Eigen::Vector3d::Zero()).has_value());
  EXPECT_FALSE(camera_->Project(Eigen::Vector3d(0.0, 0.0, -1.0)).has_value());
  EXPECT_FALSE(camera_->Project(Eigen::Vector3d(NAN, 0.0, 1.0)).has_value());
  EXPECT_FALSE(camera_->Unproject(Eigen::Vector2d(NAN, 3.0)).has_value());
}

Eigen::Matrix<double, 2, 3> NumericJacobian(const CameraModel& camera, const Eigen::Vector3d& point,
                                            double step) {
  Eigen::Matrix<double, 2, 3> jacobian;
  for (int i = 0; i < 3; ++i) {
    Eigen::Vector3d plus = point;
    Eigen::Vector3d minus = point;
    plus[i] += step;
    minus[i] -= step;
    const std::optional<Eigen::Vector2d> a = camera.Project(plus);
    const std::optional<Eigen::Vector2d> b = camera.Project(minus);
    EXPECT_TRUE(a && b);
    if (!a || !b) return Eigen::Matrix<double, 2, 3>::Constant(NAN);
    jacobian.col(i) = (*a - *b) / (2.0 * step);
  }
  return jacobian;
}

void ExpectJacobianMatches(const CameraModel& camera, const Eigen::Vector3d& point,
                           double tolerance) {
  Eigen::Matrix<double, 2, 3> analytic;
  analytic.setConstant(NAN);
  const std::optional<Eigen::Vector2d> with = camera.ProjectWithJacobian(point, &analytic);
  const std::optional<Eigen::Vector2d> without = camera.Project(point);
  ASSERT_TRUE(with && without);
  EXPECT_EQ(*with, *without);
  ASSERT_TRUE(analytic.allFinite()) << analytic;
  const Eigen::Matrix<double, 2, 3> numeric = NumericJacobian(camera, point, 1e-5 * point.norm());
  EXPECT_LE((analytic - numeric).norm(), tolerance * analytic.norm())
      << "point " << point.transpose() << "\nanalytic\n"
      << analytic << "\nnumeric\n"
      << numeric;
}

TEST_P(CameraProjectionTest, AnalyticJacobianMatchesCentralDifferences) {
  const double max_angle = camera_->MaxIncidenceAngle();
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int i = 0; i < 300; ++i) {
    const double theta = 0.97 * max_angle * unit(random_);
    const double depth = 0.2 + 20.0 * unit(random_);
    ExpectJacobianMatches(*camera_, depth * Ray(theta, 2.0 * kPi * unit(random_)), 1e-6);
  }
  // On and next to the optical axis, where KB's theta_d / rho is 0 / 0.
  for (const double offset : {0.0, 1e-12, 1e-9, 0.99e-7, 1.01e-7, 1e-6, 1e-4}) {
    ExpectJacobianMatches(*camera_, Eigen::Vector3d(offset, -0.5 * offset, 2.0), 1e-6);
  }
  Eigen::Matrix<double, 2, 3> jacobian;
  EXPECT_FALSE(camera_->ProjectWithJacobian(Eigen::Vector3d(0, 0, -1), &jacobian).has_value());
}

// The analytic Jacobian is continuous where KB switches to its series.
TEST_P(CameraProjectionTest, JacobianIsContinuousNearTheAxis) {
  Eigen::Matrix<double, 2, 3> inside;
  Eigen::Matrix<double, 2, 3> outside;
  Eigen::Matrix<double, 2, 3> on_axis;
  ASSERT_TRUE(camera_->ProjectWithJacobian(Eigen::Vector3d(0.999e-7, 0.0, 1.0), &inside));
  ASSERT_TRUE(camera_->ProjectWithJacobian(Eigen::Vector3d(1.001e-7, 0.0, 1.0), &outside));
  ASSERT_TRUE(camera_->ProjectWithJacobian(Eigen::Vector3d(0.0, 0.0, 1.0), &on_axis));
  // 2e-10 apart, so only the series switch could make them differ.
  EXPECT_LE((inside - outside).norm(), 1e-9 * inside.norm());
  const std::vector<double>& k = GetParam().intrinsics;
  const size_t f = k.size() - 4;
  // On the axis every model is a pinhole with the model's focal length scale.
  EXPECT_NEAR(on_axis(0, 1), 0.0, 1e-12);
  EXPECT_NEAR(on_axis(0, 2), 0.0, 1e-12);
  EXPECT_NEAR(on_axis(1, 0), 0.0, 1e-12);
  EXPECT_NEAR(on_axis(1, 2), 0.0, 1e-12);
  EXPECT_NEAR(on_axis(0, 0) / on_axis(1, 1), k[f] / k[f + 1], 1e-12);
}

INSTANTIATE_TEST_SUITE_P(AllModels, CameraProjectionTest, ::testing::ValuesIn(Cases()),
                         [](const ::testing::TestParamInfo<CameraCase>& info) {
                           return info.param.label;
                         });

std::unique_ptr<CameraModel> Make(ProjectionType projection, std::vector<double> intrinsics) {
  return CreateCameraModel(projection, DistortionType::kNone, 640, 480, std::move(intrinsics), {});
}

void ExpectSameProjection(const CameraModel& a, const CameraModel& b) {
  std::mt19937 random(7);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  int compared = 0;
  for (int i = 0; i < 500; ++i) {
    const Eigen::Vector3d point(unit(random), unit(random), unit(random));
    const std::optional<Eigen::Vector2d> pa = a.Project(point);
    const std::optional<Eigen::Vector2d> pb = b.Project(point);
    if (!pa || !pb) continue;
    ++compared;
    // Relative: close to the domain boundary the pixels grow large.
    EXPECT_LT((*pa - *pb).norm(), 1e-12 * (1e3 + pa->norm())) << point.transpose();
  }
  EXPECT_GT(compared, 200);
}

// Special cases that reduce one model to another, checked independently of
// each model's own formulas: EUCM with beta = 1 and DS with xi = 0 are the
// unified model with xi = alpha / (1 - alpha) and f / (1 - alpha); DS with
// alpha = 0 is the unified model with the same xi.
TEST(CameraModelReductions, EucmWithUnitBetaIsUnified) {
  const double alpha = 0.6;
  const auto eucm = Make(ProjectionType::kEucm, {alpha, 1.0, 200, 210, 320, 240});
  const auto omni = Make(ProjectionType::kUnified,
                         {alpha / (1 - alpha), 200 / (1 - alpha), 210 / (1 - alpha), 320, 240});
  ExpectSameProjection(*eucm, *omni);
  EXPECT_NEAR(eucm->MaxIncidenceAngle(), omni->MaxIncidenceAngle(), 1e-12);
}

TEST(CameraModelReductions, DoubleSphereWithZeroXiIsUnified) {
  const double alpha = 0.4;
  const auto ds = Make(ProjectionType::kDoubleSphere, {0.0, alpha, 200, 210, 320, 240});
  const auto omni = Make(ProjectionType::kUnified,
                         {alpha / (1 - alpha), 200 / (1 - alpha), 210 / (1 - alpha), 320, 240});
  ExpectSameProjection(*ds, *omni);
  EXPECT_NEAR(ds->MaxIncidenceAngle(), omni->MaxIncidenceAngle(), 1e-12);
}

TEST(CameraModelReductions, DoubleSphereWithZeroAlphaIsUnified) {
  const auto ds = Make(ProjectionType::kDoubleSphere, {0.7, 0.0, 200, 210, 320, 240});
  const auto omni = Make(ProjectionType::kUnified, {0.7, 200, 210, 320, 240});
  ExpectSameProjection(*ds, *omni);
}

TEST(CameraModelReductions, ZeroDistortionModelsArePinholes) {
  const auto pinhole = Make(ProjectionType::kPinhole, {200, 210, 320, 240});
  ExpectSameProjection(*pinhole, *Make(ProjectionType::kUnified, {0.0, 200, 210, 320, 240}));
  ExpectSameProjection(*pinhole, *Make(ProjectionType::kEucm, {0.0, 1.3, 200, 210, 320, 240}));
  ExpectSameProjection(
      *pinhole, *CreateCameraModel(ProjectionType::kPinhole, DistortionType::kRadtan, 640, 480,
                                   {200, 210, 320, 240}, {0, 0, 0, 0}));
}

}  // namespace
}  // namespace mcoo
