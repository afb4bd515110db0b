// The SLAM map: consistency under random edits, covisibility against brute
// force counts, reference descriptors, viewing directions and culling.
#include <algorithm>
#include <bitset>
#include <map>
#include <random>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "graph/util/error.h"
#include "slam/geometry/bearing_scene.h"
#include "slam/map/slam_map.h"
#include "slam/matching/hamming.h"

namespace mcoo {
namespace {

cv::Mat RandomDescriptors(int rows, std::mt19937_64* rng) {
  cv::Mat descriptors(rows, kOrbDescriptorBytes, CV_8U);
  std::uniform_int_distribution<int> byte(0, 255);
  for (int r = 0; r < rows; ++r) {
    for (int i = 0; i < kOrbDescriptorBytes; ++i) descriptors.at<uint8_t>(r, i) = byte(*rng);
  }
  return descriptors;
}

MultiFrameFeatures RandomFeatures(int cameras, int keypoints, std::mt19937_64* rng) {
  MultiFrameFeatures features;
  std::uniform_real_distribution<float> pixel(0.0f, 600.0f);
  for (int c = 0; c < cameras; ++c) {
    CameraFeatures camera;
    for (int k = 0; k < keypoints; ++k) {
      camera.keypoints.emplace_back(pixel(*rng), pixel(*rng), 7.0f);
      camera.bearings.push_back(RandomUnitVector(rng));
    }
    camera.descriptors = RandomDescriptors(keypoints, rng);
    features.cameras.push_back(std::move(camera));
  }
  return features;
}

// Shared points counted from the keyframes' associations alone.
std::map<std::pair<KeyframeId, KeyframeId>, int> BruteForceCovisibility(const SlamMap& map) {
  std::map<KeyframeId, std::set<MapPointId>> seen;
  for (const auto& [id, keyframe] : map.keyframes()) {
    for (const auto& slots : keyframe.point_ids) {
      for (MapPointId point : slots) {
        if (point != kNoMapPoint) seen[id].insert(point);
      }
    }
  }
  std::map<std::pair<KeyframeId, KeyframeId>, int> weights;
  for (const auto& [a, points_a] : seen) {
    for (const auto& [b, points_b] : seen) {
      if (a == b) continue;
      int shared = 0;
      for (MapPointId point : points_a) shared += points_b.count(point) > 0 ? 1 : 0;
      if (shared > 0) weights[{a, b}] = shared;
    }
  }
  return weights;
}

void ExpectCovisibilityMatchesBruteForce(const SlamMap& map) {
  const auto weights = BruteForceCovisibility(map);
  for (const auto& [a, keyframe_a] : map.keyframes()) {
    for (const auto& [b, keyframe_b] : map.keyframes()) {
      const auto it = weights.find({a, b});
      ASSERT_EQ(map.CovisibilityWeight(a, b), it == weights.end() ? 0 : it->second)
          << a << "-" << b;
    }
    for (int min_weight : {1, 2, 3}) {
      const auto covisible = map.Covisible(a, min_weight);
      size_t expected_count = 0;
      for (const auto& [pair, weight] : weights) {
        if (pair.first == a && weight >= min_weight) ++expected_count;
      }
      ASSERT_EQ(covisible.size(), expected_count);
      for (size_t i = 0; i < covisible.size(); ++i) {
        EXPECT_EQ(covisible[i].second, weights.at({a, covisible[i].first}));
        if (i > 0) {
          EXPECT_TRUE(covisible[i - 1].second > covisible[i].second ||
                      (covisible[i - 1].second == covisible[i].second &&
                       covisible[i - 1].first < covisible[i].first));
        }
      }
    }
  }
}

TEST(SlamMapTest, RandomEditsKeepInvariants) {
  constexpr int kCameras = 3;
  constexpr int kKeypoints = 40;
  std::mt19937_64 rng(7);
  SlamMap map(SurroundRigBodyFromCam(kCameras, 0.5));
  std::uniform_int_distribution<int> operation(0, 99);
  std::uniform_int_distribution<int> camera_index(0, kCameras - 1);
  std::uniform_int_distribution<int> keypoint_index(0, kKeypoints - 1);
  auto pick = [&rng](const auto& container) {
    auto it = container.begin();
    std::advance(it, std::uniform_int_distribution<size_t>(0, container.size() - 1)(rng));
    return it->first;
  };
  int observations_added = 0;
  int keyframes_removed = 0;
  int points_removed = 0;
  for (int step = 0; step < 3000; ++step) {
    const int op = operation(rng);
    if (op < 5 || map.keyframes().size() < 3) {
      if (map.keyframes().size() < 15) {
        map.AddKeyframe(step, RandomRigid(0.3, 2.0, &rng),
                        RandomFeatures(kCameras, kKeypoints, &rng));
      }
    } else if (op < 20) {
      map.AddPoint(Eigen::Vector3d::Random() * 10.0, RandomDescriptors(1, &rng),
                   pick(map.keyframes()));
    } else if (op < 70 && !map.points().empty()) {
      const MapPointId point = pick(map.points());
      const KeyframeId keyframe = pick(map.keyframes());
      const int camera = camera_index(rng);
      const int keypoint = keypoint_index(rng);
      const bool free =
          map.keyframe(keyframe)
              .point_ids[static_cast<size_t>(camera)][static_cast<size_t>(keypoint)] == kNoMapPoint;
      if (free) {
        map.AddObservation(point, keyframe, camera, keypoint);
        ++observations_added;
      } else {
        EXPECT_THROW(map.AddObservation(point, keyframe, camera, keypoint), InputError);
      }
    } else if (op < 88 && !map.points().empty()) {
      const MapPointId point = pick(map.points());
      const auto& observations = map.point(point).observations;
      if (!observations.empty()) {
        const PointObservation observation =
            observations[std::uniform_int_distribution<size_t>(0, observations.size() - 1)(rng)];
        map.RemoveObservation(point, observation.keyframe, observation.camera,
                              observation.keypoint);
        EXPECT_THROW(map.RemoveObservation(point, observation.keyframe, observation.camera,
                                           observation.keypoint),
                     InputError);
      }
    } else if (op < 96 && !map.points().empty()) {
      const MapPointId point = pick(map.points());
      map.RemovePoint(point);
      EXPECT_FALSE(map.HasPoint(point));
      ++points_removed;
    } else if (map.keyframes().size() > 3) {
      const KeyframeId keyframe = pick(map.keyframes());
      for (MapPointId removed : map.RemoveKeyframe(keyframe)) EXPECT_FALSE(map.HasPoint(removed));
      EXPECT_FALSE(map.HasKeyframe(keyframe));
      ++keyframes_removed;
    }
    const std::vector<std::string> problems = map.CheckInvariants();
    ASSERT_TRUE(problems.empty()) << "step " << step << ": " << problems.front();
    if (step % 100 == 0) ExpectCovisibilityMatchesBruteForce(map);
  }
  ExpectCovisibilityMatchesBruteForce(map);
  EXPECT_GT(observations_added, 500);
  EXPECT_GT(keyframes_removed, 3);
  EXPECT_GT(points_removed, 20);
}

TEST(SlamMapTest, SeveralCamerasOfOneKeyframeCountOnce) {
  std::mt19937_64 rng(8);
  SlamMap map(SurroundRigBodyFromCam(2, 0.5));
  const KeyframeId a = map.AddKeyframe(0, Rigid3d(), RandomFeatures(2, 10, &rng));
  const KeyframeId b = map.AddKeyframe(1, Rigid3d(), RandomFeatures(2, 10, &rng));
  const MapPointId point = map.AddPoint(Eigen::Vector3d(1, 2, 3), RandomDescriptors(1, &rng), a);
  map.AddObservation(point, a, 0, 1);
  map.AddObservation(point, a, 1, 4);
  map.AddObservation(point, b, 0, 2);
  EXPECT_EQ(map.CovisibilityWeight(a, b), 1);
  EXPECT_EQ(map.NumObservingKeyframes(point), 2);
  map.RemoveObservation(point, a, 0, 1);
  EXPECT_EQ(map.CovisibilityWeight(a, b), 1);
  map.RemoveObservation(point, a, 1, 4);
  EXPECT_EQ(map.CovisibilityWeight(a, b), 0);
  EXPECT_TRUE(map.Covisible(a).empty());
  EXPECT_TRUE(map.CheckInvariants().empty());
}

TEST(SlamMapTest, LocalKeyframesAreTheHeaviestNeighbours) {
  std::mt19937_64 rng(9);
  SlamMap map(SurroundRigBodyFromCam(1, 0.0));
  std::vector<KeyframeId> keyframes;
  for (int i = 0; i < 5; ++i) {
    keyframes.push_back(map.AddKeyframe(i, Rigid3d(), RandomFeatures(1, 20, &rng)));
  }
  // Keyframe 0 shares i + 1 points with keyframe i (i = 1..4).
  for (int i = 1; i < 5; ++i) {
    for (int p = 0; p <= i; ++p) {
      const MapPointId point = map.AddPoint(Eigen::Vector3d::Zero(), RandomDescriptors(1, &rng), 0);
      map.AddObservation(point, keyframes[0], 0, static_cast<int>(map.points().size()) - 1);
      map.AddObservation(point, keyframes[static_cast<size_t>(i)], 0, p);
    }
  }
  EXPECT_EQ(map.LocalKeyframes(keyframes[0], 2),
            (std::vector<KeyframeId>{keyframes[4], keyframes[3]}));
  EXPECT_EQ(map.Covisible(keyframes[0], 4).size(), 2u);
  EXPECT_EQ(map.LocalKeyframes(keyframes[0], 10).size(), 4u);
  EXPECT_TRUE(map.CheckInvariants().empty());
}

TEST(SlamMapTest, BestDescriptorHasTheSmallestMedianDistance) {
  std::mt19937_64 rng(10);
  constexpr int kObservations = 7;
  SlamMap map(SurroundRigBodyFromCam(1, 0.0));
  const MapPointId point = map.AddPoint(Eigen::Vector3d::Zero(), RandomDescriptors(1, &rng), 0);
  std::vector<cv::Mat> observed;
  const cv::Mat base = RandomDescriptors(1, &rng);
  for (int i = 0; i < kObservations; ++i) {
    MultiFrameFeatures features = RandomFeatures(1, 3, &rng);
    cv::Mat descriptor = base.clone();
    std::uniform_int_distribution<int> byte(0, kOrbDescriptorBytes - 1);
    for (int flip = 0; flip < 4 * i + 3; ++flip) {
      descriptor.at<uint8_t>(0, byte(rng)) ^= static_cast<uint8_t>(1u << (flip % 8));
    }
    descriptor.copyTo(features.cameras[0].descriptors.row(1));
    observed.push_back(descriptor);
    const KeyframeId keyframe = map.AddKeyframe(i, Rigid3d(), std::move(features));
    map.AddObservation(point, keyframe, 0, 1);
  }
  map.UpdatePointDescriptor(point);
  int best = -1;
  int best_median = 1 << 30;
  for (int i = 0; i < kObservations; ++i) {
    std::vector<int> distances;
    for (int j = 0; j < kObservations; ++j) {
      int distance = 0;
      for (int b = 0; b < kOrbDescriptorBytes; ++b) {
        distance += static_cast<int>(
            std::bitset<8>(observed[i].at<uint8_t>(0, b) ^ observed[j].at<uint8_t>(0, b)).count());
      }
      distances.push_back(distance);
    }
    std::sort(distances.begin(), distances.end());
    if (distances[(kObservations - 1) / 2] < best_median) {
      best_median = distances[(kObservations - 1) / 2];
      best = i;
    }
  }
  ASSERT_GE(best, 0);
  EXPECT_EQ(HammingDistance(map.point(point).descriptor, 0, observed[static_cast<size_t>(best)], 0),
            0);
}

TEST(SlamMapTest, NormalIsTheMeanViewingDirection) {
  std::mt19937_64 rng(11);
  SlamMap map({Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.0, 1.0, 0.0))});
  const KeyframeId a = map.AddKeyframe(0, Rigid3d(), RandomFeatures(1, 2, &rng));
  const KeyframeId b =
      map.AddKeyframe(1, Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(2.0, 0.0, 0.0)),
                      RandomFeatures(1, 2, &rng));
  // Camera centres (0, 1, 0) and (2, 1, 0); the point at (1, 1, 1) sees both at 45 degrees.
  const MapPointId point =
      map.AddPoint(Eigen::Vector3d(1.0, 1.0, 1.0), RandomDescriptors(1, &rng), a);
  map.AddObservation(point, a, 0, 0);
  map.AddObservation(point, b, 0, 1);
  map.UpdatePointNormal(point);
  EXPECT_TRUE(map.point(point).normal_world.isApprox(Eigen::Vector3d::UnitZ(), 1e-12));
}

TEST(SlamMapTest, CullsPointsWithLowFoundRatioAfterEnoughKeyframes) {
  std::mt19937_64 rng(12);
  SlamMap map(SurroundRigBodyFromCam(1, 0.0));
  std::vector<KeyframeId> keyframes;
  for (int i = 0; i < 4; ++i) {
    keyframes.push_back(map.AddKeyframe(i, Rigid3d(), RandomFeatures(1, 10, &rng)));
  }
  auto add_point = [&](int found, int visible) {
    const MapPointId point = map.AddPoint(Eigen::Vector3d::Zero(), RandomDescriptors(1, &rng), 0);
    const int slot = static_cast<int>(point);
    map.AddObservation(point, keyframes[0], 0, slot);
    map.AddObservation(point, keyframes[1], 0, slot);
    map.IncreaseVisible(point, visible - 1);
    map.IncreaseFound(point, found - 1);
    return point;
  };
  const MapPointId good = add_point(5, 10);
  const MapPointId bad = add_point(1, 10);
  const MapPointId lonely = map.AddPoint(Eigen::Vector3d::Zero(), RandomDescriptors(1, &rng), 0);
  map.AddObservation(lonely, keyframes[0], 0, 9);

  MapPointCullingOptions options;
  EXPECT_TRUE(map.PointsToCull(options, keyframes[1]).empty());
  EXPECT_EQ(map.CullPoints(options, keyframes[2]), (std::vector<MapPointId>{bad, lonely}));
  EXPECT_TRUE(map.HasPoint(good));
  EXPECT_FALSE(map.HasPoint(bad));
  EXPECT_TRUE(map.CheckInvariants().empty());
  options.min_found_ratio = 1.5;
  EXPECT_THROW(options.Check(), InputError);
}

TEST(SlamMapTest, RejectsBadInput) {
  std::mt19937_64 rng(13);
  SlamMap map(SurroundRigBodyFromCam(2, 0.5));
  EXPECT_THROW(map.AddKeyframe(0, Rigid3d(), RandomFeatures(3, 5, &rng)), InputError);
  const KeyframeId keyframe = map.AddKeyframe(0, Rigid3d(), RandomFeatures(2, 5, &rng));
  EXPECT_THROW(map.keyframe(keyframe + 1), InputError);
  EXPECT_THROW(map.AddPoint(Eigen::Vector3d::Zero(), cv::Mat(1, 16, CV_8U), keyframe), InputError);
  const MapPointId point =
      map.AddPoint(Eigen::Vector3d::Zero(), RandomDescriptors(1, &rng), keyframe);
  EXPECT_THROW(map.AddObservation(point, keyframe, 2, 0), InputError);
  EXPECT_THROW(map.AddObservation(point, keyframe, 0, 5), InputError);
  EXPECT_THROW(map.AddObservation(point + 1, keyframe, 0, 0), InputError);
  EXPECT_THROW(map.RemoveObservation(point, keyframe, 0, 0), InputError);
  EXPECT_THROW(SlamMap({}), InputError);
}

}  // namespace
}  // namespace mcoo
