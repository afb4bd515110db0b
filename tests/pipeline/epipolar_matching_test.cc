// MatchEpipolar against an independent brute-force reference (every pair
// compared: epipolar distance, rays meeting in front, Hamming distance and
// ratio test, mutual best): the angular index it uses to skip keypoints far
// from the epipolar plane must never change the result.

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <tuple>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "slam/matching/hamming.h"
#include "slam/pipeline/local_mapping.h"

namespace mcoo {
namespace {

std::vector<FeatureMatch> BruteForce(const CameraFeatures& a, const Rigid3d& world_from_a,
                                     const CameraFeatures& b, const Rigid3d& world_from_b,
                                     double max_epipolar_deg, const DescriptorMatchOptions& options) {
  const Eigen::Vector3d baseline = world_from_b.translation - world_from_a.translation;
  const double max_sine = std::sin(max_epipolar_deg * M_PI / 180.0);
  std::vector<FeatureMatch> best_of_a;
  for (size_t i = 0; i < a.size(); ++i) {
    const Eigen::Vector3d da = world_from_a.rotation * a.bearings[i];
    const Eigen::Vector3d normal = baseline.cross(da);
    if (normal.norm() < 1e-12) continue;
    int best = std::numeric_limits<int>::max();
    int second = best;
    int best_j = -1;
    for (size_t j = 0; j < b.size(); ++j) {
      const Eigen::Vector3d db = world_from_b.rotation * b.bearings[j];
      if (std::abs(normal.normalized().dot(db)) > max_sine) continue;
      // Closest approach of the two rays: both parameters positive.
      Eigen::Matrix2d m;
      m << da.dot(da), -da.dot(db), da.dot(db), -db.dot(db);
      const Eigen::Vector2d rhs(da.dot(baseline), db.dot(baseline));
      if (std::abs(m.determinant()) < 1e-10) continue;
      const Eigen::Vector2d st = m.inverse() * rhs;
      if (st.x() <= 0.0 || st.y() <= 0.0) continue;
      const int distance = HammingDistance(a.descriptors.ptr<uint8_t>(static_cast<int>(i)),
                                           b.descriptors.ptr<uint8_t>(static_cast<int>(j)));
      if (distance < best) {
        second = best;
        best = distance;
        best_j = static_cast<int>(j);
      } else if (distance < second) {
        second = distance;
      }
    }
    if (best_j < 0 || best > options.max_distance) continue;
    if (second != std::numeric_limits<int>::max() && best >= options.max_ratio * second) continue;
    best_of_a.push_back({static_cast<int>(i), best_j, best});
  }
  // Each keypoint of b keeps its best partner (the first on ties).
  std::vector<FeatureMatch> matches;
  for (const FeatureMatch& m : best_of_a) {
    bool kept = true;
    for (const FeatureMatch& other : best_of_a) {
      if (other.index_b != m.index_b || other.index_a == m.index_a) continue;
      if (other.distance < m.distance || (other.distance == m.distance && other.index_a < m.index_a)) {
        kept = false;
      }
    }
    if (kept) matches.push_back(m);
  }
  return matches;
}

// Two fisheye-wide views of one random scene: true correspondences (a few
// bits of descriptor noise), points seen by one view only, and repeated
// texture (copies of descriptors) to exercise the ratio test.
struct TwoViews {
  CameraFeatures a;
  CameraFeatures b;
  Rigid3d world_from_a;
  Rigid3d world_from_b;
};

TwoViews MakeViews(uint64_t seed, const Eigen::Vector3d& motion, double yaw_deg) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  std::uniform_int_distribution<int> byte(0, 255);
  std::uniform_int_distribution<int> bit(0, 255);
  TwoViews views;
  views.world_from_b.translation = motion;
  views.world_from_b.rotation =
      Eigen::Quaterniond(Eigen::AngleAxisd(yaw_deg * M_PI / 180.0, Eigen::Vector3d::UnitY()));
  const auto add = [](CameraFeatures* features, const Eigen::Vector3d& bearing,
                      const cv::Mat& descriptor) {
    features->keypoints.emplace_back(cv::Point2f(0, 0), 8.0f);
    features->bearings.push_back(bearing.normalized());
    features->descriptors.push_back(descriptor);
  };
  const auto random_descriptor = [&] {
    cv::Mat d(1, kOrbDescriptorBytes, CV_8U);
    for (int k = 0; k < kOrbDescriptorBytes; ++k) d.at<uint8_t>(0, k) = static_cast<uint8_t>(byte(rng));
    return d;
  };
  std::vector<cv::Mat> textures;
  for (int t = 0; t < 20; ++t) textures.push_back(random_descriptor());
  for (int n = 0; n < 600; ++n) {
    // A point in front of a (wide: up to ~100 degrees off its axis).
    const Eigen::Vector3d point(8.0 * unit(rng), 3.0 * unit(rng), 1.0 + 12.0 * (unit(rng) + 1.0));
    const Eigen::Vector3d in_a = point;
    const Eigen::Vector3d in_b = views.world_from_b.rotation.inverse() * (point - motion);
    // One in four points wears a repeated texture.
    cv::Mat descriptor = n % 4 == 0 ? textures[static_cast<size_t>(n) % textures.size()].clone()
                                    : random_descriptor();
    const bool seen_by_a = n % 7 != 0;
    const bool seen_by_b = n % 5 != 0 && in_b.z() > -0.3;
    if (seen_by_a) add(&views.a, in_a, descriptor);
    if (seen_by_b) {
      cv::Mat noisy = descriptor.clone();
      for (int f = 0; f < 6; ++f) {
        const int k = bit(rng);
        noisy.at<uint8_t>(0, k / 8) ^= static_cast<uint8_t>(1 << (k % 8));
      }
      // Bearing noise of ~0.2 degrees.
      const Eigen::Vector3d jitter(unit(rng), unit(rng), unit(rng));
      add(&views.b, in_b.normalized() + 0.002 * jitter, noisy);
    }
  }
  return views;
}

void ExpectSameAsBruteForce(const TwoViews& views, double max_epipolar_deg) {
  DescriptorMatchOptions options;
  std::vector<FeatureMatch> fast = MatchEpipolar(views.a, views.world_from_a, {}, views.b,
                                                 views.world_from_b, {}, max_epipolar_deg, options);
  std::vector<FeatureMatch> reference = BruteForce(views.a, views.world_from_a, views.b,
                                                   views.world_from_b, max_epipolar_deg, options);
  const auto key = [](const FeatureMatch& m) { return std::make_tuple(m.index_a, m.index_b, m.distance); };
  const auto by_key = [&](const FeatureMatch& x, const FeatureMatch& y) { return key(x) < key(y); };
  std::sort(fast.begin(), fast.end(), by_key);
  std::sort(reference.begin(), reference.end(), by_key);
  ASSERT_GT(reference.size(), 50u);
  ASSERT_EQ(fast.size(), reference.size());
  for (size_t k = 0; k < fast.size(); ++k) EXPECT_EQ(key(fast[k]), key(reference[k])) << k;
}

TEST(MatchEpipolar, SameAsBruteForceForwardMotion) {
  // Driving forward: the epipole is in view, many keypoints near it.
  ExpectSameAsBruteForce(MakeViews(1, Eigen::Vector3d(0.0, 0.0, 1.5), 0.0), 1.0);
  ExpectSameAsBruteForce(MakeViews(2, Eigen::Vector3d(0.1, 0.0, 2.0), 5.0), 2.0);
}

TEST(MatchEpipolar, SameAsBruteForceSidewaysAndTurning) {
  ExpectSameAsBruteForce(MakeViews(3, Eigen::Vector3d(1.0, 0.0, 0.0), 0.0), 1.0);
  ExpectSameAsBruteForce(MakeViews(4, Eigen::Vector3d(0.7, 0.1, 0.7), 25.0), 1.0);
  // A wide tolerance: windows of many degrees.
  ExpectSameAsBruteForce(MakeViews(5, Eigen::Vector3d(0.3, -0.2, 0.9), -15.0), 6.0);
}

}  // namespace
}  // namespace mcoo
