// Objects from rendered views of the synthetic town: instance ids from the
// ray caster, detections (contours of the visible masks, occlusions,
// truncation, misses, false positives, label confusions, track switches)
// from the simulated Grounding DINO + SAM2 stage with its default error
// rates, ground-truth poses, and map points inside each detection's box
// (object and background, as the pipeline passes them). Checks that the whole object chain holds up
// on realistic outlines (box-like silhouettes, partial views), not only on exact ellipsoid
// outlines.

#include <cmath>
#include <cstdio>
#include <optional>
#include <vector>

#include <gtest/gtest.h>

#include "objects/object_eval.h"
#include "objects/object_rendered_stream.h"
#include "slam/objects/ground.h"

namespace mcoo::objects {
namespace {

TEST(ObjectRenderedTest, DefaultDetectorErrors) {
  const testing::Stream stream = testing::MakeRenderedStream(testing::RenderedStreamOptions{});
  std::printf(
      "rendered stream: %zu keyframes, %d detections, %d track switches, %d label "
      "confusions (all frames)\n",
      stream.keyframes.size(), stream.detections, stream.track_switches, stream.label_confusions);
  ASSERT_GT(stream.detections, 300);
  for (const AssociationScore score :
       {AssociationScore::kWeighted, AssociationScore::kIoU, AssociationScore::kWasserstein}) {
    ObjectMapperOptions options;
    options.association.score = score;
    const ObjectMapper mapper = testing::RunMapper(stream, options);
    const testing::Evaluation ev = testing::Evaluate(stream, mapper);
    testing::Print(AssociationScoreName(score).c_str(), ev);
    if (score != AssociationScore::kWeighted) continue;
    testing::PrintDiagnostics(stream, mapper);
    // A regression guard at the level reached (see docs/objects.md,
    // "Measured" and "Known limits"), with margin: association is clean and
    // nearly complete (pair F1 0.95), the ellipsoids of occluded, far and
    // non-ellipsoidal objects (trees, lamps, cars seen close) are still far
    // from the targets.
    EXPECT_GE(ev.pair_precision, 0.98);
    EXPECT_GE(ev.pair_f1, 0.93);
    EXPECT_GE(ev.object_recall, 0.8);
    EXPECT_GE(ev.object_precision, 0.83);
    EXPECT_LT(ev.median_centre_error_m, 1.0);
    EXPECT_GE(ev.median_iou, 0.15);
  }
}

// Ground support on the same stream: the body height comes from the map
// points under the keyframes, as the pipeline estimates it, and the local
// ground from the points beside each object.
TEST(ObjectRenderedTest, GroundSupportPlacesObjectsBetter) {
  const testing::Stream stream = testing::MakeRenderedStream(testing::RenderedStreamOptions{});
  std::vector<Rigid3d> poses;
  std::vector<Eigen::Vector3d> points;
  for (const testing::StreamKeyframe& kf : stream.keyframes) {
    poses.push_back(kf.world_from_body);
    for (const auto& camera : kf.points) {
      for (const DetectionPoints& inside : camera) {
        points.insert(points.end(), inside.positions.begin(), inside.positions.end());
      }
    }
  }
  const std::optional<double> height = EstimateBodyHeight(poses, points, Eigen::Vector3d::UnitZ());
  ASSERT_TRUE(height);
  // The synthetic rig's body origin is 1.6 m above the road (docs/synthetic.md);
  // these points are only those inside detection boxes, many of them on the
  // 0.15 m kerbs beside the objects.
  EXPECT_NEAR(*height, 1.6, 0.05);

  // Ground support alone (no widening of occluded outlines, below).
  // (The body height also confirms the body's up for the aspect priors:
  // given to every run.)
  const auto setup = [&](ObjectMapper* m) {
    m->SetBodyHeight(*height);
    m->SetGroundPoints(points);
  };
  // Each step alone: the outlier pass (below) off until the last.
  ObjectMapperOptions defaults;
  defaults.outlier_factor = 0.0;
  ObjectMapperOptions off = defaults;
  off.ground_support = false;
  off.occlusion_passes = 0;
  const testing::Evaluation without =
      testing::Evaluate(stream, testing::RunMapper(stream, off, setup));
  testing::Print("no ground", without);
  ObjectMapperOptions ground_only = defaults;
  ground_only.occlusion_passes = 0;
  const ObjectMapper mapper = testing::RunMapper(stream, ground_only, setup);
  const testing::Evaluation with = testing::Evaluate(stream, mapper);
  testing::Print("ground", with);
  // Ground support moves objects to the right place (median centre error
  // 0.46 -> 0.33 m, median IoU 0.37 -> 0.43; before the upright local
  // planes 0.47 -> 0.39 m and 0.36 -> 0.39). (0.27 m before fragments
  // were gathered: one tree, 0.09 m off, takes six more outlines and is
  // 0.41 m off until the outlier pass below, 0.08 m after it; the median
  // sits in a gap of the errors.)
  EXPECT_GE(with.median_iou, without.median_iou - 0.01);
  EXPECT_LT(with.median_centre_error_m, without.median_centre_error_m - 0.03);
  EXPECT_GE(with.object_recall, without.object_recall - 0.02);
  EXPECT_GE(with.pair_f1, without.pair_f1 - 0.01);
  // Supported objects rest on the local ground: their lowest points lie
  // within a few centimetres of it.
  std::vector<double> gaps;
  for (const auto& [id, object] : mapper.objects()) {
    const std::optional<GroundPlane> ground = mapper.GroundFor(object);
    if (object.initialized && ground) {
      gaps.push_back(std::abs(LowestPointHeight(object.ellipsoid, *ground)));
    }
  }
  ASSERT_GT(gaps.size(), 10u);
  EXPECT_LT(testing::Median(gaps), 0.1);

  // Occluded outlines: the stream has them (parked cars, trees behind
  // objects). Widening their cut sides to the prediction in the last
  // refinement (the default) places objects better and, since it runs after
  // the merging, keeps the association.
  const ObjectMapper widened = testing::RunMapper(stream, defaults, setup);
  int cut = 0;
  for (const auto& [id, object] : widened.objects()) {
    for (const ObjectObservation& o : object.observations) cut += o.cut_sides != 0;
  }
  EXPECT_GT(cut, 20);
  const testing::Evaluation full = testing::Evaluate(stream, widened);
  testing::Print("ground+cuts", full);
  EXPECT_GT(full.median_iou, with.median_iou + 0.05);
  // (The centre moves less than the extent: 0.33 -> 0.31 m while the IoU
  // goes 0.43 -> 0.55; 0.27 -> 0.24 m before fragments were gathered,
  // 0.27 -> 0.31 m before degenerate estimates were removed ahead of the
  // merging, 0.39 -> 0.38 m before the upright planes.)
  EXPECT_LE(full.median_centre_error_m, with.median_centre_error_m + 0.07);
  EXPECT_GE(full.object_recall, with.object_recall - 0.02);
  EXPECT_GE(full.pair_f1, with.pair_f1 - 0.01);

  // The same with the local planes oriented by the cameras' x instead of
  // the body's down: upright objects off the image centre get extents
  // wider than they are (median centre error 0.38 m, IoU 0.44).
  ObjectMapperOptions camera_planes = defaults;
  camera_planes.observation.upright_plane = false;
  const testing::Evaluation tilted =
      testing::Evaluate(stream, testing::RunMapper(stream, camera_planes, setup));
  testing::Print("camera x", tilted);
  EXPECT_GT(full.median_iou, tilted.median_iou + 0.05);
  EXPECT_LT(full.median_centre_error_m, tilted.median_centre_error_m - 0.03);
  EXPECT_GE(full.object_recall, tilted.object_recall - 0.02);
  EXPECT_GE(full.pair_f1, tilted.pair_f1 - 0.01);

  // The outlier pass on top (the default): outlines the final estimates
  // explain far worse than their objects' others set aside (IoU 0.55 ->
  // 0.57, median centre error 0.31 -> 0.23 m; 0.24 -> 0.23 m before
  // fragments were gathered, 0.31 -> 0.25 m before degenerate estimates
  // were removed ahead of the merging).
  const ObjectMapper trimmed = testing::RunMapper(stream, ObjectMapperOptions{}, setup);
  int outliers = 0;
  for (const auto& [id, object] : trimmed.objects()) {
    for (const ObjectObservation& o : object.observations) outliers += o.outlier;
  }
  EXPECT_GT(outliers, 0);
  const testing::Evaluation all = testing::Evaluate(stream, trimmed);
  testing::Print("+outliers", all);
  EXPECT_GT(all.median_iou, full.median_iou + 0.01);
  EXPECT_LE(all.median_centre_error_m, full.median_centre_error_m);
  EXPECT_GE(all.object_recall, full.object_recall - 0.02);
  EXPECT_GE(all.pair_f1, full.pair_f1 - 0.01);
}

}  // namespace
}  // namespace mcoo::objects
