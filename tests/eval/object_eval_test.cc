// Object-map evaluation (src/slam/eval/object_eval.h): 3-D IoU against
// analytic volumes and an independent grid count, one-to-one matching with
// gates and classes, duplicates, pairwise association on a hand-counted
// case, ground-truth parsing and the map-to-ground-truth alignment.

#include <cmath>
#include <functional>
#include <iterator>
#include <limits>
#include <map>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "graph/scene/scene_graph.h"
#include "graph/util/error.h"
#include "slam/eval/object_eval.h"

namespace mcoo {
namespace {

constexpr double kPi = 3.14159265358979323846;

objects::Ellipsoid Sphere(const Eigen::Vector3d& center, double radius) {
  objects::Ellipsoid e;
  e.center = center;
  e.semi_axes = Eigen::Vector3d::Constant(radius);
  return e;
}

objects::Ellipsoid MakeEllipsoid(const Eigen::Vector3d& center, const Eigen::Vector3d& axes,
                                 const Eigen::Quaterniond& rotation) {
  objects::Ellipsoid e;
  e.center = center;
  e.semi_axes = axes;
  e.rotation = rotation.normalized();
  return e;
}

Eigen::Quaterniond RandomRotation(std::mt19937& random) {
  std::normal_distribution<double> normal;
  Eigen::Quaterniond q(normal(random), normal(random), normal(random), normal(random));
  return q.normalized();
}

double SphereVolume(double r) { return 4.0 / 3.0 * kPi * r * r * r; }

// Volume of the lens where spheres of radii r1, r2 with centres d apart
// overlap (0 < |r1 - r2| < d < r1 + r2).
double LensVolume(double r1, double r2, double d) {
  return kPi * std::pow(r1 + r2 - d, 2) *
         (d * d + 2 * d * r2 - 3 * r2 * r2 + 2 * d * r1 + 6 * r1 * r2 - 3 * r1 * r1) / (12 * d);
}

bool Inside(const objects::Ellipsoid& e, const Eigen::Vector3d& x) {
  const Eigen::Vector3d local = e.rotation.conjugate() * (x - e.center);
  return local.cwiseQuotient(e.semi_axes).squaredNorm() <= 1.0;
}

// Independent reference: counts cell centres of an n^3 grid over the box
// around both ellipsoids.
double GridIoU(const objects::Ellipsoid& a, const objects::Ellipsoid& b, int n) {
  const double ra = a.semi_axes.maxCoeff();
  const double rb = b.semi_axes.maxCoeff();
  const Eigen::Vector3d low = (a.center.array() - ra).min(b.center.array() - rb).matrix();
  const Eigen::Vector3d high = (a.center.array() + ra).max(b.center.array() + rb).matrix();
  const Eigen::Vector3d step = (high - low) / n;
  long both = 0;
  long either = 0;
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      for (int k = 0; k < n; ++k) {
        const Eigen::Vector3d x =
            low + step.cwiseProduct(Eigen::Vector3d(i + 0.5, j + 0.5, k + 0.5));
        const bool in_a = Inside(a, x);
        const bool in_b = Inside(b, x);
        both += in_a && in_b;
        either += in_a || in_b;
      }
    }
  }
  return either > 0 ? static_cast<double>(both) / either : 0.0;
}

TEST(EllipsoidIoUTest, IdenticalEllipsoidsGiveOne) {
  std::mt19937 random(3);
  for (int trial = 0; trial < 5; ++trial) {
    const objects::Ellipsoid e =
        MakeEllipsoid(Eigen::Vector3d(trial, -2, 0.5), Eigen::Vector3d(0.3 + trial, 1.2, 0.4),
                      RandomRotation(random));
    EXPECT_NEAR(objects::EllipsoidIoU(e, e), 1.0, 1e-12);
  }
  // The same ellipsoid written with permuted axes and the matching rotation.
  const objects::Ellipsoid a = MakeEllipsoid(Eigen::Vector3d::Zero(), Eigen::Vector3d(2, 1, 0.5),
                                             Eigen::Quaterniond::Identity());
  const objects::Ellipsoid b =
      MakeEllipsoid(Eigen::Vector3d::Zero(), Eigen::Vector3d(1, 2, 0.5),
                    Eigen::Quaterniond(Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitZ())));
  EXPECT_NEAR(objects::EllipsoidIoU(a, b), 1.0, 1e-9);
}

TEST(EllipsoidIoUTest, NestedShapesGiveTheVolumeRatio) {
  // Concentric spheres: (r1 / r2)^3 exactly.
  for (const double r1 : {0.2, 0.5, 0.9}) {
    const double expected = std::pow(r1 / 1.0, 3);
    EXPECT_NEAR(objects::EllipsoidIoU(Sphere(Eigen::Vector3d(1, 2, 3), r1),
                                      Sphere(Eigen::Vector3d(1, 2, 3), 1.0)),
                expected, 1e-12);
    EXPECT_NEAR(objects::EllipsoidIoU(Sphere(Eigen::Vector3d(1, 2, 3), 1.0),
                                      Sphere(Eigen::Vector3d(1, 2, 3), r1)),
                expected, 1e-12);
  }
  // A small rotated, off-centre ellipsoid well inside a large one.
  std::mt19937 random(5);
  const objects::Ellipsoid big =
      MakeEllipsoid(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(4, 3, 2), RandomRotation(random));
  const objects::Ellipsoid small =
      MakeEllipsoid(big.center + big.rotation * Eigen::Vector3d(0.5, 0, 0),
                    Eigen::Vector3d(0.6, 0.3, 0.2), RandomRotation(random));
  EXPECT_NEAR(objects::EllipsoidIoU(small, big), small.Volume() / big.Volume(), 1e-12);
}

TEST(EllipsoidIoUTest, DisjointEllipsoidsGiveZero) {
  EXPECT_EQ(objects::EllipsoidIoU(Sphere(Eigen::Vector3d::Zero(), 1.0),
                                  Sphere(Eigen::Vector3d(2.001, 0, 0), 1.0)),
            0.0);
  // Bounding spheres overlap but the thin ellipsoids do not: side by side.
  const objects::Ellipsoid a = MakeEllipsoid(Eigen::Vector3d::Zero(), Eigen::Vector3d(3, 0.2, 0.2),
                                             Eigen::Quaterniond::Identity());
  const objects::Ellipsoid b = MakeEllipsoid(
      Eigen::Vector3d(0, 0.5, 0), Eigen::Vector3d(3, 0.2, 0.2), Eigen::Quaterniond::Identity());
  EXPECT_EQ(objects::EllipsoidIoU(a, b), 0.0);
  // Degenerate input.
  objects::Ellipsoid flat = a;
  flat.semi_axes.z() = 0.0;
  EXPECT_EQ(objects::EllipsoidIoU(flat, flat), 0.0);
}

TEST(EllipsoidIoUTest, OverlappingSpheresMatchTheLensVolume) {
  const struct {
    double r1, r2, d;
  } cases[] = {{1.0, 1.0, 0.3}, {1.0, 1.0, 1.0}, {1.0, 1.0, 1.8}, {0.7, 1.3, 1.0}, {0.5, 2.0, 2.2}};
  for (const auto& c : cases) {
    const double lens = LensVolume(c.r1, c.r2, c.d);
    const double expected = lens / (SphereVolume(c.r1) + SphereVolume(c.r2) - lens);
    const objects::Ellipsoid a = Sphere(Eigen::Vector3d(0.1, 0.2, 0.3), c.r1);
    const objects::Ellipsoid b = Sphere(Eigen::Vector3d(0.1, 0.2 + c.d, 0.3), c.r2);
    const double iou = objects::EllipsoidIoU(a, b);
    EXPECT_NEAR(iou, expected, 2e-3 * std::max(expected, 0.05))
        << "r1 " << c.r1 << " r2 " << c.r2 << " d " << c.d;
    EXPECT_EQ(iou, objects::EllipsoidIoU(b, a));  // symmetric
  }
}

TEST(EllipsoidIoUTest, IsInvariantUnderACommonStretch) {
  // IoU is a volume ratio, so stretching both spheres of a lens case by the
  // same axes and rotation keeps the analytic value.
  const double d = 0.8;
  const double lens = LensVolume(1.0, 1.0, d);
  const double expected = lens / (2 * SphereVolume(1.0) - lens);
  const Eigen::Vector3d axes(3.0, 0.7, 0.4);
  const Eigen::Quaterniond rotation(Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()));
  const objects::Ellipsoid a = MakeEllipsoid(Eigen::Vector3d(5, 5, 1), axes, rotation);
  // The second sphere's centre sits d along the object's x axis, stretched.
  const objects::Ellipsoid b =
      MakeEllipsoid(a.center + rotation * Eigen::Vector3d(d * axes.x(), 0, 0), axes, rotation);
  EXPECT_NEAR(objects::EllipsoidIoU(a, b), expected, 2e-3);
}

TEST(EllipsoidIoUTest, AgreesWithAGridCountOnRandomPairs) {
  std::mt19937 random(11);
  std::uniform_real_distribution<double> axis(0.3, 2.0);
  std::uniform_real_distribution<double> offset(-1.0, 1.0);
  int overlapping = 0;
  for (int trial = 0; trial < 6; ++trial) {
    const objects::Ellipsoid a = MakeEllipsoid(
        Eigen::Vector3d::Zero(), Eigen::Vector3d(axis(random), axis(random), axis(random)),
        RandomRotation(random));
    const objects::Ellipsoid b = MakeEllipsoid(
        Eigen::Vector3d(offset(random), offset(random), offset(random)),
        Eigen::Vector3d(axis(random), axis(random), axis(random)), RandomRotation(random));
    const double reference = GridIoU(a, b, 160);
    const double iou = objects::EllipsoidIoU(a, b);
    EXPECT_NEAR(iou, reference, 0.01) << "trial " << trial;
    if (reference > 0.05) ++overlapping;
  }
  EXPECT_GE(overlapping, 4);  // the trials exercise partial overlap
}

// --- Matching ---------------------------------------------------------------

GroundTruthObject Gt(int64_t id, const std::string& name, const Eigen::Vector3d& center,
                     double radius = 0.5) {
  GroundTruthObject object;
  object.instance_id = id;
  object.class_name = name;
  object.ellipsoid = Sphere(center, radius);
  return object;
}

EstimatedObject Est(int64_t id, const std::string& label, const Eigen::Vector3d& center,
                    double radius = 0.5) {
  EstimatedObject object;
  object.id = id;
  object.label = label;
  object.ellipsoid = Sphere(center, radius);
  return object;
}

TEST(ObjectEvalTest, MatchesOneToOneWithinTheGate) {
  const std::vector<GroundTruthObject> gt = {Gt(1, "car", {0, 0, 0}), Gt(2, "car", {10, 0, 0}),
                                             Gt(3, "bench", {20, 0, 0}), Gt(4, "tree", {30, 0, 0})};
  const std::vector<EstimatedObject> est = {
      Est(100, "car", {0.3, 0, 0}),       // car 1, 0.3 m
      Est(101, "Car ", {10, 0.4, 0}),     // car 2 (label case and blanks ignored), 0.4 m
      Est(102, "bench", {22.5, 0, 0}),    // outside the 2 m gate
      Est(103, "tree", {30, 0, 0}, 0.25)  // exact centre, half the radius
  };
  const ObjectEvaluation result = EvaluateObjects(gt, est);
  ASSERT_EQ(result.matches.size(), 3u);
  EXPECT_EQ(result.matches[0].est_index, 0u);
  EXPECT_EQ(result.matches[1].est_index, 1u);
  EXPECT_EQ(result.matches[2].gt_index, 3u);
  EXPECT_NEAR(result.matches[0].centre_error_m, 0.3, 1e-12);
  EXPECT_NEAR(result.matches[2].iou, 0.125, 1e-12);
  EXPECT_NEAR(result.precision, 0.75, 1e-12);
  EXPECT_NEAR(result.recall, 0.75, 1e-12);
  EXPECT_EQ(result.missed_gt, std::vector<size_t>{2});
  EXPECT_EQ(result.false_estimates, std::vector<size_t>{2});
  EXPECT_TRUE(result.duplicate_estimates.empty());
  EXPECT_NEAR(result.centre_error_m.median, 0.3, 1e-12);
  EXPECT_NEAR(result.centre_error_m.rmse, std::sqrt((0.09 + 0.16) / 3), 1e-12);
  // IoUs: ~0.37 (0.3 m offset), ~0.28 (0.4 m), 0.125: the median is car 2's.
  EXPECT_NEAR(result.iou.median, objects::EllipsoidIoU(gt[1].ellipsoid, est[1].ellipsoid), 1e-12);
  EXPECT_NEAR(result.iou.min, 0.125, 1e-12);
  EXPECT_FALSE(result.association);
  EXPECT_FALSE(result.visible_gt);

  // A wider gate takes the bench too.
  ObjectEvalOptions wide;
  wide.max_centre_distance_m = 3.0;
  EXPECT_EQ(EvaluateObjects(gt, est, wide).matches.size(), 4u);

  // Per class.
  ASSERT_EQ(result.classes.size(), 3u);
  const ClassEvaluation& bench = result.classes[0];
  EXPECT_EQ(bench.name, "bench");
  EXPECT_EQ(bench.gt_objects, 1u);
  EXPECT_EQ(bench.estimated_objects, 1u);
  EXPECT_EQ(bench.matched_gt, 0u);
  EXPECT_EQ(bench.recall, 0.0);
  const ClassEvaluation& car = result.classes[1];
  EXPECT_EQ(car.name, "car");
  EXPECT_EQ(car.gt_objects, 2u);
  EXPECT_EQ(car.matched_gt, 2u);
  EXPECT_EQ(car.matched_estimates, 2u);
  EXPECT_NEAR(car.centre_error_m.median, 0.35, 1e-12);
}

TEST(ObjectEvalTest, MaximizesMatchesBeforeDistance) {
  // Greedy nearest-first would pair X with B (0.9 m) and leave A and Y
  // unmatched; the optimal one-to-one assignment within the gate makes two
  // pairs: X-A (1.1 m) and Y-B (1.5 m).
  const std::vector<GroundTruthObject> gt = {Gt(1, "car", {0, 0, 0}), Gt(2, "car", {2, 0, 0})};
  const std::vector<EstimatedObject> est = {Est(10, "car", {1.1, 0, 0}),
                                            Est(11, "car", {3.5, 0, 0})};
  const ObjectEvaluation result = EvaluateObjects(gt, est);
  ASSERT_EQ(result.matches.size(), 2u);
  EXPECT_EQ(result.matches[0].est_index, 0u);
  EXPECT_EQ(result.matches[1].est_index, 1u);
  EXPECT_NEAR(result.centre_error_m.max, 1.5, 1e-12);
}

TEST(ObjectEvalTest, ClassesGateTheMatchUnlessTurnedOff) {
  const std::vector<GroundTruthObject> gt = {Gt(1, "car", {0, 0, 0})};
  const std::vector<EstimatedObject> est = {Est(10, "truck", {0.2, 0, 0})};
  const ObjectEvaluation by_class = EvaluateObjects(gt, est);
  EXPECT_TRUE(by_class.matches.empty());
  EXPECT_EQ(by_class.false_estimates.size(), 1u);
  EXPECT_TRUE(by_class.duplicate_estimates.empty());
  ObjectEvalOptions any_class;
  any_class.match_classes = false;
  const ObjectEvaluation any = EvaluateObjects(gt, est, any_class);
  ASSERT_EQ(any.matches.size(), 1u);
  EXPECT_EQ(any.precision, 1.0);
  EXPECT_EQ(any.recall, 1.0);
}

TEST(ObjectEvalTest, CountsDuplicatesOfMatchedObjects) {
  const std::vector<GroundTruthObject> gt = {Gt(1, "car", {0, 0, 0}), Gt(2, "car", {20, 0, 0})};
  const std::vector<EstimatedObject> est = {
      Est(10, "car", {0.1, 0, 0}),    // matches car 1
      Est(11, "car", {1.5, 0, 0}),    // a second copy of car 1: duplicate
      Est(12, "bench", {0.5, 0, 0}),  // other class near car 1: a false positive
      Est(13, "car", {8, 0, 0}),      // far from everything: a false positive
      Est(14, "car", {19, 0.5, 0}),   // matches car 2
  };
  const ObjectEvaluation result = EvaluateObjects(gt, est);
  EXPECT_EQ(result.matches.size(), 2u);
  EXPECT_EQ(result.duplicate_estimates, std::vector<size_t>{1});
  EXPECT_EQ(result.false_estimates, (std::vector<size_t>{2, 3}));
  EXPECT_NEAR(result.precision, 0.4, 1e-12);
  EXPECT_EQ(result.recall, 1.0);
  for (const ClassEvaluation& c : result.classes) {
    EXPECT_EQ(c.duplicates, c.name == "car" ? 1u : 0u) << c.name;
  }
  const nlohmann::json json = result.ToJson(gt, est);
  EXPECT_EQ(json["duplicates"], 1);
  EXPECT_EQ(json["duplicate_objects"], nlohmann::json::array({11}));
  EXPECT_EQ(json["false_positive_objects"], nlohmann::json::array({12, 13}));
  EXPECT_EQ(json["matched"], 2);
}

TEST(ObjectEvalTest, EmptyInputsGiveZeroes) {
  const ObjectEvaluation none = EvaluateObjects({}, {});
  EXPECT_EQ(none.precision, 0.0);
  EXPECT_EQ(none.recall, 0.0);
  EXPECT_EQ(none.centre_error_m.count, 0u);
  const ObjectEvaluation missed = EvaluateObjects({Gt(1, "car", {0, 0, 0})}, {});
  EXPECT_EQ(missed.missed_gt.size(), 1u);
}

TEST(ObjectEvalTest, OptionsAreChecked) {
  ObjectEvalOptions options;
  EXPECT_NO_THROW(options.Check());
  for (const double gate : {0.0, -1.0, std::nan(""), std::numeric_limits<double>::infinity()}) {
    options.max_centre_distance_m = gate;
    EXPECT_THROW(options.Check(), InputError) << gate;
  }
  options = {};
  options.min_visible_frames = 0;
  EXPECT_THROW(options.Check(), InputError);
  for (const std::vector<double>& bins :
       {std::vector<double>{10, 10}, {20, 10}, {0, 10}, {-5}, {10, std::nan("")}}) {
    options = {};
    options.range_bins_m = bins;
    EXPECT_THROW(options.Check(), InputError) << ::testing::PrintToString(bins);
  }
  std::vector<double> many(1001);
  for (size_t k = 0; k < many.size(); ++k) many[k] = static_cast<double>(k + 1);
  EXPECT_EQ(RangeBinsProblem(many), "at most 1000 edges, got 1001");
  many.pop_back();
  EXPECT_EQ(RangeBinsProblem(many), "");
  EXPECT_EQ(RangeBinsProblem({20, 10}), "edges must increase: edge 2 (10) after 20");
  EXPECT_EQ(RangeBinsProblem({10, -5}), "edge 2 must be a finite number > 0, got -5");
  options = {};
  options.range_bins_m.clear();  // one bin
  EXPECT_NO_THROW(options.Check());
  options = {};
  options.iou_samples = 0;
  try {
    options.Check();
    ADD_FAILURE() << "no error";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("iou_samples"), std::string::npos);
  }
  EXPECT_THROW(EvaluateObjects({}, {}, options), InputError);
}

// --- Association --------------------------------------------------------------

DetectionTruth Det(int64_t t, int camera, int detection, std::optional<int64_t> instance) {
  DetectionTruth truth;
  truth.key = {t, camera, detection};
  truth.label = "car";
  truth.instance_id = instance;
  return truth;
}

TEST(ObjectEvalTest, PairwiseAssociationOnAHandCountedCase) {
  // Frames 1 and 2 are observed; frame 3 is not (its detection is ignored).
  const std::vector<DetectionTruth> detections = {
      Det(1, 0, 0, 1), Det(1, 0, 1, 2), Det(1, 0, 2, std::nullopt),
      Det(1, 1, 0, 1), Det(2, 0, 0, 1), Det(2, 0, 1, 2),
      Det(2, 1, 0, 3), Det(2, 1, 1, 1), Det(3, 0, 0, 4)};
  std::vector<GroundTruthObject> gt = {Gt(1, "car", {0, 0, 0}), Gt(2, "car", {10, 0, 0}),
                                       Gt(3, "car", {20, 0, 0}), Gt(4, "car", {30, 0, 0})};
  std::vector<EstimatedObject> est = {Est(100, "car", {0, 0, 0}), Est(101, "car", {10, 0, 0}),
                                      Est(102, "car", {50, 0, 0})};
  est[0].observations = {{1, 0, 0}, {1, 1, 0}, {2, 0, 1}};  // instances 1, 1, 2
  est[1].observations = {{2, 0, 0}, {1, 0, 1}, {1, 0, 2}};  // 1, 2, false positive
  est[2].observations = {{2, 5, 0}};                        // names no detection

  const ObjectEvaluation result = EvaluateObjects(gt, est, {}, &detections);
  ASSERT_TRUE(result.association);
  const AssociationEvaluation& a = *result.association;
  EXPECT_EQ(a.frames, 2u);
  EXPECT_EQ(a.detections, 8u);
  EXPECT_EQ(a.true_detections, 7u);
  EXPECT_EQ(a.assigned_detections, 5u);
  EXPECT_EQ(a.observations, 7u);
  EXPECT_EQ(a.unresolved_observations, 1u);
  // Same instance: instance 1 has 4 detections (6 pairs), instance 2 has 2
  // (1 pair). Same object: 3 true detections of object 100 (3 pairs), 2 of
  // object 101 (1 pair). Both: only object 100's two instance-1 detections.
  EXPECT_EQ(a.pairs_same_instance, 7.0);
  EXPECT_EQ(a.pairs_same_object, 4.0);
  EXPECT_EQ(a.pairs_both, 1.0);
  EXPECT_NEAR(a.precision, 0.25, 1e-12);
  EXPECT_NEAR(a.recall, 1.0 / 7.0, 1e-12);
  EXPECT_NEAR(a.f1, 2.0 / 11.0, 1e-12);

  // Instances 1-3 were seen in frames 1-2; instance 4 only in frame 3.
  ASSERT_TRUE(result.visible_gt);
  EXPECT_EQ(*result.visible_gt, 3u);
  EXPECT_EQ(*result.matched_visible_gt, 2u);
  EXPECT_NEAR(*result.recall_visible, 2.0 / 3.0, 1e-12);
  EXPECT_NEAR(result.recall, 0.5, 1e-12);
  ASSERT_EQ(result.classes.size(), 1u);
  EXPECT_EQ(*result.classes[0].visible_gt, 3u);

  // Seen in two frames: instances 1 and 2 only.
  ObjectEvalOptions twice;
  twice.min_visible_frames = 2;
  const ObjectEvaluation seen_twice = EvaluateObjects(gt, est, twice, &detections);
  EXPECT_EQ(*seen_twice.visible_gt, 2u);
  EXPECT_EQ(*seen_twice.recall_visible, 1.0);

  // The recall by the frames detecting each object, whatever
  // min_visible_frames says: instances 1 and 2 (matched) in two frames,
  // instance 3 (missed) in one.
  for (const ObjectEvaluation* evaluation : {&result, &seen_twice}) {
    const std::vector<FramesBin>& bins = evaluation->by_min_frames;
    ASSERT_EQ(bins.size(), std::size(kMinFramesSteps));
    EXPECT_EQ(bins[0].min_frames, 1);
    EXPECT_EQ(bins[0].gt_objects, 3u);
    EXPECT_EQ(bins[0].matched, 2u);
    EXPECT_NEAR(*bins[0].recall, 2.0 / 3.0, 1e-12);
    EXPECT_EQ(bins[1].min_frames, 2);
    EXPECT_EQ(bins[1].gt_objects, 2u);
    EXPECT_EQ(*bins[1].recall, 1.0);
    EXPECT_EQ(bins[2].min_frames, 3);
    EXPECT_EQ(bins[2].gt_objects, 0u);
    EXPECT_FALSE(bins[2].recall);
  }

  const nlohmann::json json = result.ToJson(gt, est);
  EXPECT_EQ(json["association"]["pairs_both"], 1.0);
  EXPECT_EQ(json["visible"]["gt_objects"], 3);
  const nlohmann::json& bins = json["visible"]["by_min_frames"];
  ASSERT_EQ(bins.size(), std::size(kMinFramesSteps));
  EXPECT_EQ(bins[1]["min_frames"], 2);
  EXPECT_EQ(bins[1]["matched"], 2);
  EXPECT_EQ(bins[1]["recall"], 1.0);
  EXPECT_TRUE(bins[2]["recall"].is_null());
}

// Why each visible object was missed, from the estimate holding most of its
// detections: none (unmapped); another object's, matched to it or holding
// as many of its detections (merged); its own outside the gate (misplaced)
// or inside it under another label (mislabelled).
TEST(ObjectEvalTest, SaysWhyEachVisibleObjectWasMissed) {
  const std::vector<DetectionTruth> detections = {
      Det(1, 0, 0, 1),
      Det(2, 0, 0, 1),
      Det(3, 0, 0, 1),  // instance 1, three frames
      Det(1, 0, 1, 2),
      Det(2, 0, 1, 2),  // instance 2
      Det(3, 0, 1, 3),  // instance 3
      Det(1, 1, 0, 4),
      Det(2, 1, 0, 4),
      Det(2, 1, 1, 4),             // instance 4: 3 detections, 2 frames
      Det(3, 1, 0, std::nullopt),  // a false detection
      Det(1, 2, 0, 6),
      Det(2, 2, 0, 6),  // instance 6
      Det(1, 3, 0, 7),
      Det(2, 3, 0, 7),
      Det(3, 3, 0, 8),  // instances 7 and 8
      Det(1, 4, 0, 9),
      Det(1, 4, 1, 10)};  // instances 9 and 10
  const std::vector<GroundTruthObject> gt = {
      Gt(1, "car", {0, 0, 0}),  Gt(2, "car", {10, 0, 0}), Gt(3, "car", {20, 0, 0}),
      Gt(4, "car", {30, 0, 0}), Gt(5, "car", {40, 0, 0}),  // 5: never detected
      Gt(6, "car", {50, 0, 0}), Gt(7, "car", {60, 0, 0}), Gt(8, "car", {62, 0, 0}),
      Gt(9, "car", {70, 0, 0}), Gt(10, "car", {80, 0, 0})};
  std::vector<EstimatedObject> est = {Est(100, "car", {0.2, 0, 0}), Est(101, "car", {15, 0, 0}),
                                      Est(102, "truck", {50.1, 0, 0}),
                                      Est(103, "car", {62.5, 0, 0}), Est(104, "car", {75, 0, 0})};
  est[0].observations = {{1, 0, 0}, {2, 0, 0}, {3, 0, 0}, {3, 0, 1}};  // 1, 1, 1 and 3
  est[1].observations = {{1, 0, 1}, {2, 0, 1}, {3, 1, 0}};             // 2, 2, a false one
  est[2].observations = {{1, 2, 0}, {2, 2, 0}};                        // 6, 6
  est[3].observations = {{1, 3, 0}, {2, 3, 0}, {3, 3, 0}};             // 7, 7 and 8
  est[4].observations = {{1, 4, 0}, {1, 4, 1}};                        // 9 and 10: a tie
  const ObjectEvaluation result = EvaluateObjects(gt, est, {}, &detections);
  ASSERT_EQ(*result.visible_gt, 9u);
  EXPECT_EQ(result.matches.size(), 2u);  // 1 (est 100) and 8 (est 103)
  std::map<int64_t, const MissedObject*> missed;
  for (const MissedObject& m : result.missed_visible) missed[gt[m.gt_index].instance_id] = &m;
  ASSERT_EQ(missed.size(), 7u);  // 2, 3, 4, 6, 7, 9, 10 (5 is not visible)
  ASSERT_EQ(missed.count(5), 0u);
  const MissedObject& misplaced = *missed.at(2);
  EXPECT_EQ(misplaced.cause, MissCause::kMisplaced);
  ASSERT_TRUE(misplaced.est_index);
  EXPECT_EQ(*misplaced.est_index, 1u);
  EXPECT_EQ(misplaced.held, 2u);
  EXPECT_NEAR(misplaced.distance_m, 5.0, 1e-12);
  // One of its detections in an estimate holding three of another's.
  EXPECT_EQ(missed.at(3)->cause, MissCause::kMerged);
  EXPECT_EQ(*missed.at(3)->est_index, 0u);
  EXPECT_EQ(missed.at(3)->held, 1u);
  EXPECT_NEAR(missed.at(3)->distance_m, 19.8, 1e-12);
  const MissedObject& unmapped = *missed.at(4);
  EXPECT_EQ(unmapped.cause, MissCause::kUnmapped);
  EXPECT_FALSE(unmapped.est_index);
  EXPECT_EQ(unmapped.frames, 2u);
  EXPECT_EQ(unmapped.detections, 3u);
  // Its own detections, 0.1 m off, but a truck.
  EXPECT_EQ(missed.at(6)->cause, MissCause::kMislabelled);
  // Most of its detections in the estimate matched to its neighbour 8.
  EXPECT_EQ(missed.at(7)->cause, MissCause::kMerged);
  EXPECT_EQ(*missed.at(7)->est_index, 3u);
  EXPECT_EQ(missed.at(7)->held, 2u);
  // One detection each in one unmatched estimate: both merged.
  EXPECT_EQ(missed.at(9)->cause, MissCause::kMerged);
  EXPECT_EQ(missed.at(10)->cause, MissCause::kMerged);

  const nlohmann::json json = result.ToJson(gt, est);
  const nlohmann::json& visible = json["visible"];
  EXPECT_EQ(visible["missed_causes"],
            nlohmann::json({{"unmapped", 1}, {"merged", 4}, {"misplaced", 1}, {"mislabelled", 1}}));
  ASSERT_EQ(visible["missed"].size(), 7u);
  EXPECT_EQ(visible["missed"][0]["gt_id"], 2);
  EXPECT_EQ(visible["missed"][0]["cause"], "misplaced");
  EXPECT_EQ(visible["missed"][0]["object_id"], 101);
  EXPECT_EQ(visible["missed"][0]["label"], "car");
  EXPECT_EQ(visible["missed"][1]["cause"], "merged");
  EXPECT_EQ(visible["missed"][1]["object_id"], 100);
  EXPECT_EQ(visible["missed"][2]["cause"], "unmapped");
  EXPECT_TRUE(visible["missed"][2]["object_id"].is_null());
  EXPECT_TRUE(visible["missed"][2]["label"].is_null());
  EXPECT_TRUE(visible["missed"][2]["distance_m"].is_null());
  EXPECT_EQ(visible["missed"][2]["frames"], 2);
  EXPECT_EQ(visible["missed"][3]["cause"], "mislabelled");
  EXPECT_EQ(visible["missed"][3]["label"], "truck");
  EXPECT_TRUE(visible["missed"][0]["closest_approach_m"].is_null());  // no drive given
  // Without detections there is no visibility, so no list.
  EXPECT_TRUE(EvaluateObjects(gt, est).missed_visible.empty());
  EXPECT_TRUE(EvaluateObjects(gt, est).ToJson(gt, est)["visible"].is_null());
}

// What each false positive holds, from the ground-truth object whose true
// detections it holds most: a matched object's (a piece split off it), an
// unmatched one's (its misplaced estimate), one of another class within
// the gate (mislabelled), or none (false detections only). Duplicates are
// counted apart and not listed.
TEST(ObjectEvalTest, SaysWhatEachFalsePositiveHolds) {
  const std::vector<DetectionTruth> detections = {
      Det(1, 0, 0, 1),
      Det(2, 0, 0, 1),
      Det(3, 0, 0, 1),  // instance 1
      Det(4, 0, 0, 1),
      Det(5, 0, 0, 1),  // ... seen again
      Det(1, 1, 0, 2),
      Det(2, 1, 0, 2),  // instance 2
      Det(1, 2, 0, 3),
      Det(2, 2, 0, 3),  // instance 3
      Det(1, 3, 0, std::nullopt),
      Det(2, 3, 0, std::nullopt),
      Det(3, 3, 0, 4)};  // two false detections and one of instance 4
  const std::vector<GroundTruthObject> gt = {Gt(1, "car", {0, 0, 0}), Gt(2, "car", {20, 0, 0}),
                                             Gt(3, "car", {40, 0, 0}), Gt(4, "car", {60, 0, 0})};
  std::vector<EstimatedObject> est = {
      Est(100, "car", {0.1, 0, 0}),     // instance 1: matched
      Est(101, "car", {4, 0, 0}),       // more of instance 1, 4 m off: a piece
      Est(102, "car", {25, 0, 0}),      // instance 2, 5 m off: misplaced
      Est(103, "truck", {40.5, 0, 0}),  // instance 3 as a truck: mislabelled
      Est(104, "car", {80, 0, 0}),      // two false detections only
      Est(105, "car", {1.5, 0, 0})};    // within the gate of object 1: a duplicate
  est[0].observations = {{1, 0, 0}, {2, 0, 0}};
  est[1].observations = {{3, 0, 0}, {4, 0, 0}};
  est[2].observations = {{1, 1, 0}, {2, 1, 0}};
  est[3].observations = {{1, 2, 0}, {2, 2, 0}};
  est[4].observations = {{1, 3, 0}, {2, 3, 0}};
  est[5].observations = {{5, 0, 0}};
  const ObjectEvaluation result = EvaluateObjects(gt, est, {}, &detections);
  ASSERT_EQ(result.matches.size(), 1u);
  ASSERT_EQ(result.duplicate_estimates, std::vector<size_t>({5}));
  ASSERT_EQ(result.false_estimates.size(), 4u);
  ASSERT_EQ(result.false_positives.size(), 4u);
  std::map<int64_t, const FalseEstimate*> by_id;
  for (const FalseEstimate& f : result.false_positives) by_id[est[f.est_index].id] = &f;
  const FalseEstimate& piece = *by_id.at(101);
  EXPECT_EQ(piece.cause, FalseCause::kPiece);
  ASSERT_TRUE(piece.gt_index);
  EXPECT_EQ(*piece.gt_index, 0u);
  EXPECT_EQ(piece.held, 2u);
  EXPECT_NEAR(piece.distance_m, 4.0, 1e-12);
  EXPECT_EQ(piece.false_detections, 0u);
  EXPECT_EQ(by_id.at(102)->cause, FalseCause::kMisplaced);
  EXPECT_EQ(*by_id.at(102)->gt_index, 1u);
  EXPECT_NEAR(by_id.at(102)->distance_m, 5.0, 1e-12);
  EXPECT_EQ(by_id.at(103)->cause, FalseCause::kMislabelled);
  EXPECT_EQ(*by_id.at(103)->gt_index, 2u);
  const FalseEstimate& phantom = *by_id.at(104);
  EXPECT_EQ(phantom.cause, FalseCause::kFalseDetections);
  EXPECT_FALSE(phantom.gt_index);
  EXPECT_EQ(phantom.held, 0u);
  EXPECT_EQ(phantom.false_detections, 2u);

  // One false detection next to a true one: the true one decides.
  est[4].observations.push_back({3, 3, 0});
  const ObjectEvaluation mixed = EvaluateObjects(gt, est, {}, &detections);
  ASSERT_EQ(mixed.false_positives.size(), 4u);
  const FalseEstimate& mixed_one = mixed.false_positives.back();
  ASSERT_EQ(est[mixed_one.est_index].id, 104);
  EXPECT_EQ(mixed_one.cause, FalseCause::kMisplaced);  // instance 4, 20 m off
  EXPECT_EQ(mixed_one.held, 1u);
  EXPECT_EQ(mixed_one.false_detections, 2u);

  const nlohmann::json json = result.ToJson(gt, est);
  EXPECT_EQ(json["false_positive_causes"],
            nlohmann::json(
                {{"piece", 1}, {"misplaced", 1}, {"mislabelled", 1}, {"false detections", 1}}));
  ASSERT_EQ(json["false_positive_details"].size(), 4u);
  const nlohmann::json& first = json["false_positive_details"][0];
  EXPECT_EQ(first["object_id"], 101);
  EXPECT_EQ(first["cause"], "piece");
  EXPECT_EQ(first["gt_id"], 1);
  EXPECT_EQ(first["held_detections"], 2);
  EXPECT_EQ(first["observations"], 2);
  const nlohmann::json& last = json["false_positive_details"][3];
  EXPECT_EQ(last["object_id"], 104);
  EXPECT_EQ(last["cause"], "false detections");
  EXPECT_TRUE(last["gt_id"].is_null());
  EXPECT_EQ(last["false_detections"], 2);
  // Without detections nothing tells what they hold.
  EXPECT_TRUE(EvaluateObjects(gt, est).false_positives.empty());
  EXPECT_TRUE(EvaluateObjects(gt, est).ToJson(gt, est)["false_positive_causes"].is_null());
}

TEST(ObjectEvalTest, RecallByRangeUsesTheClosestApproach) {
  // The drive passes the origin and (100, 0, 0); the objects' closest
  // approaches are 5, 15, 15 (to the second position), 25 and 67 m.
  const std::vector<Eigen::Vector3d> drive = {{0, 0, 0}, {100, 0, 0}};
  const std::vector<GroundTruthObject> gt = {Gt(1, "car", {5, 0, 0}), Gt(2, "car", {0, 15, 0}),
                                             Gt(3, "car", {100, -15, 0}), Gt(4, "car", {0, 25, 0}),
                                             Gt(5, "car", {50, 45, 0})};
  const std::vector<EstimatedObject> est = {
      Est(100, "car", {5.2, 0, 0}), Est(101, "car", {100, -15.5, 0}), Est(102, "car", {50, 44, 0})};
  // Instances 1, 3, 4 and 5 are detected; 2 is not.
  const std::vector<DetectionTruth> detections = {Det(1, 0, 0, 1), Det(1, 0, 1, 3), Det(1, 0, 2, 4),
                                                  Det(1, 0, 3, 5)};
  std::vector<EstimatedObject> observed = est;
  observed[0].observations = {{1, 0, 0}};
  const ObjectEvaluation result = EvaluateObjects(gt, observed, {}, &detections, &drive);
  ASSERT_EQ(result.by_range.size(), 5u);  // 0-10, 10-20, 20-30, 30-50, 50+
  const auto expect_bin = [&](size_t k, double from, std::optional<double> to, size_t n,
                              size_t matched, size_t visible, size_t matched_visible) {
    const RangeBin& bin = result.by_range[k];
    EXPECT_EQ(bin.from_m, from) << k;
    EXPECT_EQ(bin.to_m, to) << k;
    EXPECT_EQ(bin.gt_objects, n) << k;
    EXPECT_EQ(bin.matched, matched) << k;
    EXPECT_EQ(bin.visible_gt, visible) << k;
    EXPECT_EQ(bin.matched_visible_gt, matched_visible) << k;
  };
  expect_bin(0, 0.0, 10.0, 1, 1, 1, 1);
  expect_bin(1, 10.0, 20.0, 2, 1, 1, 1);  // object 2 is neither matched nor visible
  expect_bin(2, 20.0, 30.0, 1, 0, 1, 0);
  expect_bin(3, 30.0, 50.0, 0, 0, 0, 0);
  expect_bin(4, 50.0, std::nullopt, 1, 1, 1, 1);
  // The one visible miss (4) carries its closest approach.
  ASSERT_EQ(result.missed_visible.size(), 1u);
  EXPECT_EQ(gt[result.missed_visible[0].gt_index].instance_id, 4);
  ASSERT_TRUE(result.missed_visible[0].closest_approach_m);
  EXPECT_DOUBLE_EQ(*result.missed_visible[0].closest_approach_m, 25.0);

  const nlohmann::json json = result.ToJson(gt, observed);
  EXPECT_DOUBLE_EQ(json["visible"]["missed"][0]["closest_approach_m"].get<double>(), 25.0);
  ASSERT_EQ(json["by_range"].size(), 5u);
  EXPECT_TRUE(json["by_range"][4]["to_m"].is_null());
  EXPECT_DOUBLE_EQ(json["by_range"][1]["recall"].get<double>(), 0.5);
  EXPECT_DOUBLE_EQ(json["by_range"][1]["recall_visible"].get<double>(), 1.0);
  EXPECT_TRUE(json["by_range"][3]["recall"].is_null());  // an empty bin has none

  // Without perception the bins count every object; one edge makes two bins;
  // without a drive there are none.
  ObjectEvalOptions one_edge;
  one_edge.range_bins_m = {20.0};
  const ObjectEvaluation coarse = EvaluateObjects(gt, est, one_edge, nullptr, &drive);
  ASSERT_EQ(coarse.by_range.size(), 2u);
  EXPECT_EQ(coarse.by_range[0].gt_objects, 3u);
  EXPECT_EQ(coarse.by_range[0].matched, 2u);
  EXPECT_FALSE(coarse.by_range[0].visible_gt);
  EXPECT_EQ(coarse.by_range[1].gt_objects, 2u);
  // An object exactly on an edge falls in the bin above it; non-finite
  // drive positions are skipped, and none finite means no bins.
  const std::vector<Eigen::Vector3d> with_nan = {
      {std::nan(""), 0, 0}, {0, 0, 0}, {100, 0, 0}, Eigen::Vector3d::Constant(INFINITY)};
  const std::vector<GroundTruthObject> on_edge = {Gt(1, "car", {0, 20, 0})};
  const ObjectEvaluation edge = EvaluateObjects(on_edge, {}, {}, nullptr, &with_nan);
  ASSERT_EQ(edge.by_range.size(), 5u);
  EXPECT_EQ(edge.by_range[2].gt_objects, 1u);  // 20-30 m
  const std::vector<Eigen::Vector3d> all_nan = {{std::nan(""), 0, 0}};
  EXPECT_TRUE(EvaluateObjects(on_edge, {}, {}, nullptr, &all_nan).by_range.empty());
  EXPECT_TRUE(EvaluateObjects(gt, est).by_range.empty());
  EXPECT_TRUE(EvaluateObjects(gt, est).ToJson(gt, est)["by_range"].is_null());
  const std::vector<Eigen::Vector3d> nowhere;
  EXPECT_TRUE(EvaluateObjects(gt, est, {}, nullptr, &nowhere).by_range.empty());
}

TEST(ObjectEvalTest, RelatesCentreCovariancesToTheErrors) {
  const std::vector<GroundTruthObject> gt = {Gt(1, "car", {0, 0, 0}), Gt(2, "car", {10, 0, 0}),
                                             Gt(3, "car", {20, 0, 0}), Gt(4, "car", {30, 0, 0}),
                                             Gt(5, "car", {40, 0, 0})};
  std::vector<EstimatedObject> est = {Est(100, "car", {0.1, 0, 0}), Est(101, "car", {10, 0.2, 0}),
                                      Est(102, "car", {20, 0, 0.5}), Est(103, "car", {31, 0, 0}),
                                      Est(104, "car", {45, 0, 0})};
  const Eigen::Matrix3d centimetres = 0.01 * Eigen::Matrix3d::Identity();
  est[0].centre_covariance = centimetres;  // sigma 0.1, normalized 1
  est[1].centre_covariance = Eigen::Vector3d(1.0, 0.01, 1.0).asDiagonal();  // sigma 1, 2
  est[2].centre_covariance = centimetres;  // sigma 0.1, normalized 5
  // est[3] has none; est[4] is misplaced (5 m from instance 5, whose only
  // detection it holds) with sigma 5.
  est[4].centre_covariance = 25.0 * Eigen::Matrix3d::Identity();
  est[4].observations = {{1, 0, 0}};
  const std::vector<DetectionTruth> detections = {Det(1, 0, 0, 5)};
  const ObjectEvaluation result = EvaluateObjects(gt, est, {}, &detections);
  ASSERT_EQ(result.matches.size(), 4u);
  ASSERT_TRUE(result.uncertainty);
  const UncertaintyEvaluation& u = *result.uncertainty;
  EXPECT_EQ(u.matched_objects, 3u);
  EXPECT_NEAR(u.normalized_error_median, 2.0, 1e-9);
  EXPECT_NEAR(u.within_3_sigma, 2.0 / 3.0, 1e-12);
  // Sigmas 0.1, 1, 0.1, 5 (ranks 0.5, 2, 0.5, 3) against errors 0.1, 0.2,
  // 0.5, 5 (ranks 0-3): 3 / sqrt(4.5 * 5).
  EXPECT_EQ(u.ranked_objects, 4u);
  ASSERT_TRUE(u.rank_correlation);
  EXPECT_NEAR(*u.rank_correlation, 3.0 / std::sqrt(22.5), 1e-12);
  const nlohmann::json json = result.ToJson(gt, est);
  EXPECT_NEAR(json["uncertainty"]["rank_correlation"].get<double>(), 3.0 / std::sqrt(22.5), 1e-12);
  EXPECT_EQ(json["uncertainty"]["matched_objects"], 3);
  EXPECT_NEAR(json["matches"][1]["centre_sigma_m"].get<double>(), 1.0, 1e-12);
  EXPECT_TRUE(json["matches"][3]["centre_sigma_m"].is_null());
  // Fewer than three ranked: no correlation.
  std::vector<EstimatedObject> two = est;
  two[2].centre_covariance.reset();
  two[4].centre_covariance.reset();
  const ObjectEvaluation few = EvaluateObjects(gt, two, {}, &detections);
  ASSERT_TRUE(few.uncertainty);
  EXPECT_EQ(few.uncertainty->ranked_objects, 2u);
  EXPECT_FALSE(few.uncertainty->rank_correlation);
  EXPECT_TRUE(few.ToJson(gt, two)["uncertainty"]["rank_correlation"].is_null());
  // A covariance that overflowed (a huge scale) is left out, not counted
  // within 3 sigma.
  two[1].centre_covariance = Eigen::Matrix3d::Constant(std::numeric_limits<double>::infinity());
  EXPECT_EQ(EvaluateObjects(gt, two, {}, &detections).uncertainty->matched_objects, 1u);
  // Without covariances: no figures.
  for (EstimatedObject& e : est) e.centre_covariance.reset();
  EXPECT_FALSE(EvaluateObjects(gt, est, {}, &detections).uncertainty);
  EXPECT_TRUE(EvaluateObjects(gt, est).ToJson(gt, est)["uncertainty"].is_null());
}

// Embeddings: cosine to the true one, and whether the nearest true
// embedding is the object's own / of its class, on hand-made vectors.
TEST(ObjectEvalTest, ComparesEmbeddingsWithTheTrueOnes) {
  std::vector<GroundTruthObject> gt = {Gt(1, "car", {0, 0, 0}), Gt(2, "car", {10, 0, 0}),
                                       Gt(3, "tree", {20, 0, 0}), Gt(4, "tree", {30, 0, 0})};
  gt[0].embedding = {1, 0, 0, 0};
  gt[1].embedding = {0.8f, 0.6f, 0, 0};  // another car: near car 1
  gt[2].embedding = {0, 0, 1, 0};
  gt[3].embedding = {0, 0, 0, 1};
  std::vector<EstimatedObject> est = {Est(100, "car", {0, 0, 0}), Est(101, "car", {10, 0, 0}),
                                      Est(102, "tree", {20, 0, 0}), Est(103, "tree", {30, 0, 0})};
  est[0].embedding = {2, 0, 0, 0};        // cosine 1 (not normalized on purpose)
  est[1].embedding = {1, 0, 0, 0};        // cosine 0.8 to its own, 1 to car 1: wrong instance
  est[2].embedding = {0, 0, 0.6f, 0.8f};  // 0.6 to its own, 0.8 to tree 4: wrong instance
  // est[3] has none; not counted.
  const ObjectEvaluation result = EvaluateObjects(gt, est);
  ASSERT_EQ(result.matches.size(), 4u);
  ASSERT_TRUE(result.embeddings);
  const EmbeddingEvaluation& e = *result.embeddings;
  EXPECT_EQ(e.matched_objects, 3u);
  EXPECT_EQ(e.gt_with_embedding, 4u);
  EXPECT_NEAR(e.cosine.median, 0.8, 1e-6);
  EXPECT_NEAR(e.cosine.min, 0.6, 1e-6);
  EXPECT_NEAR(e.cosine.max, 1.0, 1e-6);
  EXPECT_NEAR(e.nearest_is_own, 1.0 / 3.0, 1e-12);
  EXPECT_NEAR(e.nearest_has_class, 1.0, 1e-12);  // each nearest is of the right class
  const nlohmann::json json = result.ToJson(gt, est);
  EXPECT_EQ(json["embeddings"]["matched_objects"], 3);
  EXPECT_NEAR(json["embeddings"]["cosine"]["median"].get<double>(), 0.8, 1e-6);
  // Another dimension, or no true embeddings: no figures.
  est[0].embedding = {1, 0};
  est[1].embedding.clear();
  est[2].embedding.clear();
  EXPECT_FALSE(EvaluateObjects(gt, est).embeddings);
  for (GroundTruthObject& g : gt) g.embedding.clear();
  EXPECT_TRUE(EvaluateObjects(gt, est).ToJson(gt, est)["embeddings"].is_null());
}

TEST(ObjectEvalTest, PerfectAssociationScoresOne) {
  const std::vector<DetectionTruth> detections = {Det(1, 0, 0, 1), Det(2, 0, 0, 1), Det(2, 1, 0, 2),
                                                  Det(3, 1, 0, 2)};
  std::vector<GroundTruthObject> gt = {Gt(1, "car", {0, 0, 0}), Gt(2, "car", {10, 0, 0})};
  std::vector<EstimatedObject> est = {Est(1, "car", {0, 0, 0}), Est(2, "car", {10, 0, 0})};
  est[0].observations = {{1, 0, 0}, {2, 0, 0}};
  est[1].observations = {{2, 1, 0}, {3, 1, 0}};
  const ObjectEvaluation result = EvaluateObjects(gt, est, {}, &detections);
  EXPECT_EQ(result.association->precision, 1.0);
  EXPECT_EQ(result.association->recall, 1.0);
  EXPECT_EQ(result.association->f1, 1.0);
  EXPECT_EQ(*result.recall_visible, 1.0);
}

// --- Inputs -------------------------------------------------------------------

std::string InputErrorOf(const std::function<void()>& action) {
  try {
    action();
  } catch (const InputError& error) {
    return error.what();
  }
  return "";
}

TEST(ObjectGroundTruthTest, ParsesObjectsGtJson) {
  const std::vector<GroundTruthObject> objects = ParseObjectsGroundTruth(
      R"({"frame": "world", "objects": [
           {"id": 1, "class": "car", "center": [1, 2, 0.7], "semi_axes": [2.2, 0.9, 0.7],
            "rotation": [0, 0, 0.7071067811865476, 0.7071067811865476], "road_segment": 3},
           {"id": 7, "class": "fire hydrant", "center": [4, 5, 0.4], "semi_axes": [0.2, 0.2, 0.4],
            "embedding": [0.5, -0.25, 1]}]})",
      "objects_gt.json");
  ASSERT_EQ(objects.size(), 2u);
  EXPECT_TRUE(objects[0].embedding.empty());
  EXPECT_EQ(objects[1].embedding, (std::vector<float>{0.5f, -0.25f, 1.0f}));
  EXPECT_EQ(objects[0].instance_id, 1);
  EXPECT_EQ(objects[0].class_name, "car");
  EXPECT_EQ(objects[0].ellipsoid.center, Eigen::Vector3d(1, 2, 0.7));
  EXPECT_NEAR(objects[0].ellipsoid.rotation.angularDistance(
                  Eigen::Quaterniond(Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitZ()))),
              0.0, 1e-12);
  EXPECT_EQ(objects[1].instance_id, 7);
  EXPECT_TRUE(objects[1].ellipsoid.rotation.isApprox(Eigen::Quaterniond::Identity()));
}

TEST(ObjectGroundTruthTest, BadInputNamesTheFileAndField) {
  const auto error = [](const std::string& text) {
    return InputErrorOf([&] { ParseObjectsGroundTruth(text, "gt.json"); });
  };
  EXPECT_NE(error("{").find("gt.json: malformed JSON"), std::string::npos);
  EXPECT_NE(error("[]").find("gt.json"), std::string::npos);
  EXPECT_NE(error(R"({"roads": []})").find("objects: missing required field"), std::string::npos);
  EXPECT_NE(error(R"({"objects": [{"id": 1, "class": "car", "center": [0, 0],
                                   "semi_axes": [1, 1, 1]}]})")
                .find("objects[0].center: expected an array of 3 numbers"),
            std::string::npos);
  EXPECT_NE(error(R"({"objects": [{"id": 1, "class": "car", "center": [0, 0, 0],
                                   "semi_axes": [1, 0, 1]}]})")
                .find("objects[0].semi_axes: every semi-axis must be > 0 and at most 1e5 m"),
            std::string::npos);
  EXPECT_NE(error(R"({"objects": [{"id": 1, "class": "car", "center": [0, 0, 0],
                                   "semi_axes": [1, 1e308, 1]}]})")
                .find("objects[0].semi_axes: every semi-axis must be > 0 and at most 1e5 m"),
            std::string::npos);
  EXPECT_NE(error(R"({"objects": [{"id": 1, "class": "car", "center": [0, 0, 0],
                                   "semi_axes": [1, 1, 1]},
                                  {"id": 1, "class": "car", "center": [0, 0, 0],
                                   "semi_axes": [1, 1, 1]}]})")
                .find("objects[1].id: repeated id 1"),
            std::string::npos);
  EXPECT_NE(error(R"({"objects": [{"class": "car"}]})").find("objects[0].id"), std::string::npos);
  EXPECT_NE(error(R"({"objects": [{"id": 1, "class": "car", "center": [0, 0, 0],
                                   "semi_axes": [1, 1, 1], "embedding": []}]})")
                .find("objects[0].embedding: expected an array of 1 to 65536 numbers"),
            std::string::npos);
  EXPECT_NE(error(R"({"objects": [{"id": 1, "class": "car", "center": [0, 0, 0],
                                   "semi_axes": [1, 1, 1], "embedding": [1, "x"]}]})")
                .find("objects[0].embedding[1]: expected a number"),
            std::string::npos);
  EXPECT_NE(error(R"({"objects": [{"id": 1, "class": "car", "center": [0, 0, 0],
                                   "semi_axes": [1, 1, 1], "embedding": [1, 0]},
                                  {"id": 2, "class": "car", "center": [5, 0, 0],
                                   "semi_axes": [1, 1, 1], "embedding": [1, 0, 0]}]})")
                .find("objects[1].embedding: 3 values where objects[0].embedding has 2"),
            std::string::npos);
  EXPECT_NE(InputErrorOf([] {
              ReadObjectsGroundTruth("/nonexistent/objects_gt.json");
            }).find("/nonexistent/objects_gt.json: no such file"),
            std::string::npos);
}

// --- Alignment ----------------------------------------------------------------

Trajectory Drive(bool straight) {
  Trajectory trajectory;
  trajectory.source = "gt";
  for (int i = 0; i < 20; ++i) {
    const double s = 0.5 * i;
    const double yaw = straight ? 0.0 : 0.15 * s;
    trajectory.poses.push_back(
        {1'000'000'000 + i * 100'000'000LL,
         Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ())),
                 straight
                     ? Eigen::Vector3d(s, 2, 1.6)
                     : Eigen::Vector3d(4 * std::sin(0.15 * s), 4 - 4 * std::cos(0.15 * s), 1.6))});
  }
  return trajectory;
}

TEST(ObjectEvalTest, ReadsCentreCovariancesFromTheMap) {
  SceneGraph graph;
  IdGenerator ids(7);
  ObjectAttributes attributes;
  attributes.label = "car";
  attributes.center = Eigen::Vector3d(1, 2, 3);
  const NodeId id = graph.NewNodeId(ids);
  Node node(id, attributes);
  node.metadata = {{"centre_covariance", {{4.0, 1.0, 0.0}, {1.0, 2.0, 0.0}, {0.0, 0.0, 1.0}}}};
  graph.AddNode(node);
  const std::vector<EstimatedObject> objects = EstimatedObjectsFromGraph(graph, std::nullopt, "m");
  ASSERT_EQ(objects.size(), 1u);
  ASSERT_TRUE(objects[0].centre_covariance);
  EXPECT_EQ((*objects[0].centre_covariance)(0, 1), 1.0);
  EXPECT_EQ((*objects[0].centre_covariance)(0, 0), 4.0);
  {  // Integers are numbers too.
    SceneGraph integers;
    Node copy = node;
    copy.metadata = {{"centre_covariance", {{2, 0, 0}, {0, 3, 0}, {0, 0, 1}}}};
    integers.AddNode(copy);
    const auto read = EstimatedObjectsFromGraph(integers, std::nullopt, "m");
    ASSERT_TRUE(read[0].centre_covariance);
    EXPECT_EQ((*read[0].centre_covariance)(1, 1), 3.0);
  }
  // Malformed ones are refused, naming the map, the node and the field.
  const auto error_with = [&](const nlohmann::json& covariance) {
    SceneGraph bad;
    Node copy = node;
    copy.metadata = {{"centre_covariance", covariance}};
    bad.AddNode(copy);
    return InputErrorOf([&] { EstimatedObjectsFromGraph(bad, std::nullopt, "m"); });
  };
  const std::string prefix = "object node " + std::to_string(id) + ": metadata.centre_covariance";
  for (const nlohmann::json& bad : {nlohmann::json(1.0), nlohmann::json({{1.0, 0.0}, {0.0, 1.0}}),
                                    nlohmann::json({{1, 0, 0}, {0, 1, 0}, {0, 0}})}) {
    EXPECT_NE(error_with(bad).find(prefix + ": expected 3 rows of 3 numbers"), std::string::npos)
        << bad;
  }
  EXPECT_NE(
      error_with({{1, 0, 0}, {0, "x", 0}, {0, 0, 1}}).find("[1][1]: expected a finite number"),
      std::string::npos);
  EXPECT_NE(error_with({{1, 0.5, 0}, {0, 1, 0}, {0, 0, 1}}).find("not symmetric"),
            std::string::npos);
  EXPECT_NE(error_with({{1, 0, 0}, {0, -1, 0}, {0, 0, 1}}).find("not positive definite"),
            std::string::npos);
  EXPECT_NE(error_with({{0, 0, 0}, {0, 0, 0}, {0, 0, 0}}).find("not positive definite"),
            std::string::npos);
  EXPECT_EQ(error_with(nullptr), "");
}

TEST(ObjectMapAlignmentTest, RecoversTheMapFrame) {
  Sim3d gt_from_map;
  gt_from_map.rotation =
      Eigen::Quaterniond(Eigen::AngleAxisd(0.8, Eigen::Vector3d(0.1, 0.2, 1).normalized()));
  gt_from_map.translation = Eigen::Vector3d(3, -4, 0.5);
  const Sim3d map_from_gt = gt_from_map.Inverse();
  for (const bool straight : {false, true}) {
    const Trajectory gt = Drive(straight);
    Trajectory map = gt;
    for (StampedPose& pose : map.poses) pose.world_from_body = map_from_gt * pose.world_from_body;
    // A straight drive has collinear positions; the poses' axes still fix
    // the rotation.
    const ObjectMapAlignment alignment = AlignMapToGroundTruth(map, gt, AlignmentMode::kSe3);
    EXPECT_EQ(alignment.pairs, 20u);
    EXPECT_NEAR(alignment.position_rmse_m, 0.0, 1e-9);
    EXPECT_NEAR(alignment.gt_from_map.rotation.angularDistance(gt_from_map.rotation), 0.0, 1e-9);
    EXPECT_NEAR((alignment.gt_from_map.translation - gt_from_map.translation).norm(), 0.0, 1e-9);
    EXPECT_NEAR(alignment.gt_from_map.scale, 1.0, 1e-12);

    // Objects move with it.
    std::vector<EstimatedObject> objects = {Est(1, "car", map_from_gt * Eigen::Vector3d(1, 2, 3))};
    objects[0].ellipsoid.rotation = map_from_gt.rotation;
    TransformEstimates(alignment.gt_from_map, &objects);
    EXPECT_NEAR((objects[0].ellipsoid.center - Eigen::Vector3d(1, 2, 3)).norm(), 0.0, 1e-9);
    EXPECT_NEAR(objects[0].ellipsoid.rotation.angularDistance(Eigen::Quaterniond::Identity()), 0.0,
                1e-9);
  }
  // ... and so do their covariances: R S R^T, times the scale squared.
  {
    Sim3d turned = gt_from_map;
    turned.scale = 2.0;
    std::vector<EstimatedObject> objects = {Est(1, "car", Eigen::Vector3d::Zero())};
    const Eigen::Matrix3d s = Eigen::Vector3d(1.0, 4.0, 9.0).asDiagonal();
    objects[0].centre_covariance = s;
    TransformEstimates(turned, &objects);
    const Eigen::Matrix3d r = turned.rotation.toRotationMatrix();
    ASSERT_TRUE(objects[0].centre_covariance);
    EXPECT_LT((*objects[0].centre_covariance - 4.0 * r * s * r.transpose()).norm(), 1e-9);
  }
  // Sim3: scale too (a curved drive).
  Sim3d scaled = gt_from_map;
  scaled.scale = 2.5;
  const Trajectory gt = Drive(false);
  Trajectory map = gt;
  for (StampedPose& pose : map.poses) {
    pose.world_from_body.translation = scaled.Inverse() * pose.world_from_body.translation;
  }
  const ObjectMapAlignment sim3 = AlignMapToGroundTruth(map, gt, AlignmentMode::kSim3);
  EXPECT_NEAR(sim3.gt_from_map.scale, 2.5, 1e-9);
  std::vector<EstimatedObject> objects = {
      Est(1, "car", scaled.Inverse() * Eigen::Vector3d(1, 2, 3), 0.2)};
  TransformEstimates(sim3.gt_from_map, &objects);
  EXPECT_NEAR(objects[0].ellipsoid.semi_axes.x(), 0.5, 1e-9);

  // No overlap in time: a clear error.
  Trajectory late = map;
  for (StampedPose& pose : late.poses) pose.timestamp_ns += 1'000'000'000'000LL;
  EXPECT_NE(InputErrorOf([&] {
              AlignMapToGroundTruth(late, gt, AlignmentMode::kSe3);
            }).find("0 keyframe(s)"),
            std::string::npos);
  EXPECT_TRUE(AlignMapToGroundTruth(late, gt, AlignmentMode::kNone)
                  .gt_from_map.rotation.isApprox(Eigen::Quaterniond::Identity()));
}

}  // namespace
}  // namespace mcoo
