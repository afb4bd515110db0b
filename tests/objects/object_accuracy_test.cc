// The accuracy measures of the object layer taken against the full SLAM run
// (docs/objects.md, "Known limits"): outlines traced through mask pixel
// centres moved out to the silhouette, split objects merged when one
// explains the other's outlines, and the final prune of objects whose
// depth rests on too little parallax.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iterator>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <opencv2/imgproc.hpp>

#include "graph/scene/scene_graph.h"
#include "graph/util/error.h"
#include "objects/object_test_util.h"
#include "slam/objects/ellipsoid.h"
#include "slam/objects/object_graph.h"
#include "slam/objects/object_mapper.h"
#include "slam/objects/object_observation.h"
#include "slam/rig/rig_presets.h"

namespace mcoo::objects {
namespace {

Rig MonoPinhole() {
  RigPresetOptions preset;
  preset.preset = "mono";
  preset.model = "pinhole";
  return MakeRigPreset(preset);
}

// A mask of W x H pixels traced the way cv::findContours traces it: through
// the centres of its boundary pixels. Its silhouette is one pixel wider and
// taller than that polygon; the offset outline recovers it.
TEST(ObjectAccuracyTest, OutlineOffsetRecoversTheMaskSilhouette) {
  const Rig rig = MonoPinhole();
  const CameraModel& camera = *rig.camera(0).model;
  const double cx = 0.5 * (camera.width() - 1);
  const double cy = 0.5 * (camera.height() - 1);
  const int width_px = 12;
  const int height_px = 8;
  const double x0 = std::round(cx) - width_px / 2;
  const double y0 = std::round(cy) - height_px / 2;
  const double x1 = x0 + width_px - 1;  // last pixel centre
  const double y1 = y0 + height_px - 1;
  Detection detection;
  detection.label = "trash bin";
  detection.score = 0.9;
  // Both windings: the offset must point outward either way.
  for (const bool clockwise : {false, true}) {
    detection.contour = {Eigen::Vector2d(x0, y0), Eigen::Vector2d(x1, y0), Eigen::Vector2d(x1, y1),
                         Eigen::Vector2d(x0, y1)};
    if (clockwise) std::reverse(detection.contour.begin(), detection.contour.end());
    // Plane units per pixel at the image centre, from the camera itself.
    const Eigen::Vector3d left = *camera.Unproject(Eigen::Vector2d(cx - 0.5, cy));
    const Eigen::Vector3d right = *camera.Unproject(Eigen::Vector2d(cx + 0.5, cy));
    const double per_px = right.x() / right.z() - left.x() / left.z();
    for (const double offset : {0.0, 0.5}) {
      ObservationOptions options;
      options.outline_offset_px = offset;
      const std::optional<ObjectObservation> o =
          MakeObservation(detection, camera, Rigid3d::Identity(), Rigid3d::Identity(), options);
      ASSERT_TRUE(o);
      // Extent model: the half extents are the outline's (+ the offset).
      EXPECT_NEAR(o->ellipse.semi_axes.x(), (0.5 * (width_px - 1) + offset) * per_px, 0.02 * per_px)
          << offset << " " << clockwise;
      EXPECT_NEAR(o->ellipse.semi_axes.y(), (0.5 * (height_px - 1) + offset) * per_px,
                  0.02 * per_px)
          << offset << " " << clockwise;
    }
  }
  // A detection with only a box keeps the box: its edges are pixel edges.
  Detection boxed;
  boxed.label = "trash bin";
  boxed.score = 0.9;
  boxed.bbox = {x0 - 0.5, y0 - 0.5, x1 + 0.5, y1 + 0.5};
  ObservationOptions with_offset;
  ObservationOptions without_offset;
  without_offset.outline_offset_px = 0.0;
  const std::optional<ObjectObservation> a =
      MakeObservation(boxed, camera, Rigid3d::Identity(), Rigid3d::Identity(), with_offset);
  const std::optional<ObjectObservation> b =
      MakeObservation(boxed, camera, Rigid3d::Identity(), Rigid3d::Identity(), without_offset);
  ASSERT_TRUE(a && b);
  EXPECT_DOUBLE_EQ(a->ellipse.semi_axes.x(), b->ellipse.semi_axes.x());
  ObservationOptions bad;
  bad.outline_offset_px = -1.0;
  EXPECT_THROW(bad.Check(), InputError);
}

// A street lamp whose mask is in two parts (the thin pole breaks up): its
// contour is the head alone, its box the whole lamp. The box is used.
TEST(ObjectAccuracyTest, AFragmentOfTheMaskGivesWayToTheBox) {
  const Rig rig = MonoPinhole();
  const CameraModel& camera = *rig.camera(0).model;
  const double cx = std::round(0.5 * (camera.width() - 1));
  const double cy = std::round(0.5 * (camera.height() - 1));
  Detection lamp;
  lamp.label = "street lamp";
  lamp.score = 0.9;
  lamp.bbox = {cx - 5.5, cy - 60.5, cx + 5.5, cy + 60.5};
  // The head: the box's full width, its top 16 rows (pixel centres).
  lamp.contour = {Eigen::Vector2d(cx - 5, cy - 60), Eigen::Vector2d(cx + 5, cy - 60),
                  Eigen::Vector2d(cx + 5, cy - 45), Eigen::Vector2d(cx - 5, cy - 45)};
  EXPECT_NEAR(OutlineBoxCoverage(lamp.contour, lamp.bbox), 16.0 / 121.0, 1e-9);
  Detection box_only = lamp;
  box_only.contour.clear();
  const ObservationOptions options;
  ObservationOptions keep_outline;
  keep_outline.min_box_coverage = 0.0;
  const std::optional<ObjectObservation> fragment =
      MakeObservation(lamp, camera, Rigid3d::Identity(), Rigid3d::Identity(), options);
  const std::optional<ObjectObservation> box =
      MakeObservation(box_only, camera, Rigid3d::Identity(), Rigid3d::Identity(), options);
  const std::optional<ObjectObservation> head =
      MakeObservation(lamp, camera, Rigid3d::Identity(), Rigid3d::Identity(), keep_outline);
  ASSERT_TRUE(fragment && box && head);
  // Same ellipse as the box's (the planes may differ by the outline's mean
  // bearing, so compare the bearings of the centres and the extents).
  EXPECT_NEAR(fragment->ellipse.semi_axes.y(), box->ellipse.semi_axes.y(),
              1e-6 * box->ellipse.semi_axes.y());
  EXPECT_NEAR(fragment->ellipse.semi_axes.x(), box->ellipse.semi_axes.x(),
              1e-6 * box->ellipse.semi_axes.x());
  // The head alone is less than a fifth as tall and sits near the top.
  EXPECT_LT(head->ellipse.semi_axes.y(), 0.2 * box->ellipse.semi_axes.y());
  // A whole outline (pixel centres one pixel inside the box) keeps its own fit.
  Detection whole = lamp;
  whole.contour = {Eigen::Vector2d(cx - 5, cy - 60), Eigen::Vector2d(cx + 5, cy - 60),
                   Eigen::Vector2d(cx + 5, cy + 60), Eigen::Vector2d(cx - 5, cy + 60)};
  EXPECT_NEAR(OutlineBoxCoverage(whole.contour, whole.bbox), 1.0, 1e-9);
  EXPECT_DOUBLE_EQ(OutlineBoxCoverage(whole.contour, {0.0, 0.0, 0.0, 0.0}), 1.0);  // no box
  ObservationOptions bad;
  bad.min_box_coverage = 1.5;
  EXPECT_THROW(bad.Check(), InputError);
}

// One object seen by a forward camera while the body drives along x; the
// tracker id switches at `switch_keyframe` (no re-assignment: a split).
struct Drive {
  Rig rig = MonoPinhole();
  std::vector<Rigid3d> world_from_body;
};

Drive StraightDrive(int keyframes, double step_m) {
  Drive drive;
  for (int k = 0; k < keyframes; ++k) {
    drive.world_from_body.emplace_back(Eigen::Quaterniond::Identity(),
                                       Eigen::Vector3d(step_m * k, 0.0, 0.0));
  }
  return drive;
}

// The camera's forward axis in the body frame, to place objects in view.
Eigen::Vector3d Forward(const Rig& rig) {
  return rig.camera(0).body_from_cam.rotation * Eigen::Vector3d::UnitZ();
}

Ellipsoid Box(const Eigen::Vector3d& center) {
  Ellipsoid e;
  e.center = center;
  e.semi_axes = Eigen::Vector3d(0.6, 0.4, 0.5);
  return e;
}

// Adds the exact outline of every (ellipsoid, track id, first, last
// keyframe) to the keyframes that see it.
struct Sighting {
  Ellipsoid ellipsoid;
  int64_t track_id = 0;
  int first = 0;
  int last = 0;
};

void Feed(const Drive& drive, const std::vector<Sighting>& sightings, ObjectMapper* mapper) {
  const RigCamera& rig_camera = drive.rig.camera(0);
  for (size_t k = 0; k < drive.world_from_body.size(); ++k) {
    const Rigid3d world_from_cam = drive.world_from_body[k] * rig_camera.body_from_cam;
    std::vector<CameraPerception> cameras(1);
    cameras[0].camera_index = 0;
    for (const Sighting& s : sightings) {
      if (static_cast<int>(k) < s.first || static_cast<int>(k) > s.last) continue;
      const std::optional<std::vector<Eigen::Vector2d>> outline =
          testing::PixelOutline(s.ellipsoid, *rig_camera.model, world_from_cam, 64);
      ASSERT_TRUE(outline) << k;
      Detection detection;
      detection.label = "car";
      detection.score = 0.9;
      detection.contour = *outline;
      detection.track_id = s.track_id;
      cameras[0].detections.push_back(detection);
    }
    mapper->AddKeyframe(static_cast<int64_t>(k), static_cast<int64_t>(k) * 100000000,
                        drive.world_from_body[k], drive.rig, cameras);
  }
}

ObjectMapperOptions SplitOptions(double merge_score) {
  ObjectMapperOptions options;
  options.observation.ellipse_model = EllipseModel::kOutlineFit;
  options.observation.outline_offset_px = 0.0;  // exact outlines
  options.association.assign_score = 1.0;       // no re-assignment: a new track id splits
  options.merge_iou = 1.0;                      // only the explain test may merge
  options.merge_centre_factor = 0.0;
  options.merge_score = merge_score;
  options.min_parallax_span_deg = 0.0;
  options.use_aspect_priors = false;  // the test boxes have no car's proportions
  return options;
}

TEST(ObjectAccuracyTest, MergesAPieceTheWholeExplains) {
  const Drive drive = StraightDrive(12, 0.8);
  const Eigen::Vector3d forward = Forward(drive.rig);
  const Eigen::Vector3d centre = 14.0 * forward + Eigen::Vector3d(0.0, 3.0, 0.0);
  const std::vector<Sighting> split = {{Box(centre), 1, 0, 5}, {Box(centre), 2, 6, 11}};
  for (const double merge_score : {0.0, 0.1}) {
    ObjectMapper mapper(SplitOptions(merge_score));
    Feed(drive, split, &mapper);
    ASSERT_EQ(mapper.objects().size(), 2u) << "the id switch splits the object";
    mapper.Optimize();
    mapper.Prune(true);
    if (merge_score == 0.0) {
      EXPECT_EQ(mapper.objects().size(), 2u);
      continue;
    }
    ASSERT_EQ(mapper.objects().size(), 1u);
    const ObjectLandmark& object = mapper.objects().begin()->second;
    EXPECT_EQ(object.observation_count(), 12);
    EXPECT_LT((object.ellipsoid.center - centre).norm(), 0.1);
  }
  // Two objects of one label, each seen alone and far apart: not merged.
  const std::vector<Sighting> apart = {{Box(centre), 1, 0, 5},
                                       {Box(centre + Eigen::Vector3d(0.0, -6.0, 0.0)), 2, 6, 11}};
  ObjectMapper mapper(SplitOptions(0.1));
  Feed(drive, apart, &mapper);
  mapper.Optimize();
  mapper.Prune(true);
  EXPECT_EQ(mapper.objects().size(), 2u);
}

// `association.score` names the association's score; Score() gives any of
// the three (the weighted one is the product of the other two), and the
// merging judges by the weighted one whatever the association uses: a piece
// whose outlines the other object explains by IoU (0.47-0.51) and by
// Wasserstein (0.39-0.55) but not by the weighted score (0.20-0.26, below
// merge_score 0.35) stays apart under all three.
TEST(ObjectAccuracyTest, ScoresByNameAndMergesByTheWeightedScore) {
  const Drive drive = StraightDrive(12, 0.8);
  const Eigen::Vector3d forward = Forward(drive.rig);
  const Eigen::Vector3d centre = 14.0 * forward + Eigen::Vector3d(0.0, 3.0, 0.0);
  // The piece's box is a little off the whole's: the scores tell apart.
  Ellipsoid off = Box(centre + Eigen::Vector3d(0.0, 0.25, 0.1));
  off.semi_axes *= 1.2;
  const std::vector<Sighting> split = {{Box(centre), 1, 0, 5}, {off, 2, 6, 11}};
  for (const AssociationScore score :
       {AssociationScore::kWeighted, AssociationScore::kIoU, AssociationScore::kWasserstein}) {
    SCOPED_TRACE(AssociationScoreName(score));
    ObjectMapperOptions options = SplitOptions(0.35);
    options.association.score = score;
    ObjectMapper mapper(options);
    Feed(drive, split, &mapper);
    ASSERT_EQ(mapper.objects().size(), 2u);
    {
      const ObjectLandmark& whole = mapper.objects().begin()->second;
      const ObjectLandmark& piece = std::next(mapper.objects().begin())->second;
      ASSERT_TRUE(whole.initialized);
      for (const ObjectObservation& o : piece.observations) {
        const double iou = mapper.Score(whole, o, AssociationScore::kIoU);
        const double wasserstein = mapper.Score(whole, o, AssociationScore::kWasserstein);
        EXPECT_EQ(mapper.Score(whole, o), mapper.Score(whole, o, score));
        // (The weighted score is 0 below a Wasserstein factor of 1e-4.)
        EXPECT_NEAR(mapper.Score(whole, o, AssociationScore::kWeighted), iou * wasserstein, 1e-12);
      }
    }
    mapper.Optimize();
    ASSERT_EQ(mapper.objects().size(), 2u);
    // The premise, at the estimates the final merging judges: the plain
    // scores would merge the piece, the weighted one does not.
    const ObjectLandmark& whole = mapper.objects().begin()->second;
    const ObjectLandmark& piece = std::next(mapper.objects().begin())->second;
    double iou = 0.0;
    double wasserstein = 0.0;
    double weighted = 0.0;
    for (const ObjectObservation& o : piece.observations) {
      iou += mapper.Score(whole, o, AssociationScore::kIoU);
      wasserstein += mapper.Score(whole, o, AssociationScore::kWasserstein);
      weighted += mapper.Score(whole, o, AssociationScore::kWeighted);
    }
    const double n = static_cast<double>(piece.observations.size());
    EXPECT_GE(iou / n, 0.35);
    EXPECT_GE(wasserstein / n, 0.35);
    EXPECT_LT(weighted / n, 0.35);
    mapper.Prune(true);
    EXPECT_EQ(mapper.objects().size(), 2u);
  }
}

// A car ahead, seen from behind along nearly one direction: its length is
// in no outline. The round shape prior makes it about as long as it is
// wide; the class aspect (4.5 x 1.8 x 1.5 m) gives it a car's length.
TEST(ObjectAccuracyTest, TheClassAspectGivesACarSeenFromBehindItsLength) {
  const Drive drive = StraightDrive(12, 0.8);
  const Eigen::Vector3d forward = Forward(drive.rig);
  Ellipsoid car;
  car.center = 16.0 * forward + Eigen::Vector3d(0.0, 3.0, 0.0);
  car.semi_axes = Eigen::Vector3d(2.25, 0.9, 0.75);
  car.rotation = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitX(), forward);
  // The same drive with the camera frame as the body frame (x right, y
  // down, z forward, as KITTI's cam0): up is the body's -y.
  Drive camera_body;
  {
    RigCamera camera = drive.rig.camera(0);
    camera.body_from_cam = Rigid3d::Identity();
    camera_body.rig = Rig();
    camera_body.rig.AddCamera(camera);
    for (const Rigid3d& pose : drive.world_from_body) {
      camera_body.world_from_body.push_back(pose * drive.rig.camera(0).body_from_cam);
    }
  }
  double round_length = 0.0;
  double round_iou = 0.0;
  double camera_body_length = 0.0;
  // (Without a known body height, body_up is not trusted: no aspect prior.)
  // Runs 3 and 4: the camera-frame body with body_up -y, and left at z.
  for (const int run : {0, 1, 2, 3, 4}) {
    ObjectMapperOptions options = SplitOptions(0.0);
    options.use_aspect_priors = run != 0;
    options.box_passes = 0;  // exact ellipsoid outlines
    options.ground_support = false;
    if (run == 3) options.body_up = -Eigen::Vector3d::UnitY();
    ObjectMapper mapper(options);
    if (run != 1) mapper.SetBodyHeight(1.5);
    Feed(run >= 3 ? camera_body : drive, {{car, 1, 0, 11}}, &mapper);
    mapper.Optimize();
    mapper.Prune(true);
    ASSERT_EQ(mapper.objects().size(), 1u);
    const Ellipsoid& e = mapper.objects().begin()->second.ellipsoid;
    // The semi-axis closest to the driving direction.
    const Eigen::Matrix3d r = e.rotation.toRotationMatrix();
    int along = 0;
    for (int k = 1; k < 3; ++k) {
      if (std::abs(r.col(k).dot(forward)) > std::abs(r.col(along).dot(forward))) along = k;
    }
    const double length = e.semi_axes[along];
    const double iou = EllipsoidIoU(e, car);
    std::printf("run %d: length %.2f m (truth 2.25), IoU %.3f, centre off %.2f m\n", run, length,
                iou, (e.center - car.center).norm());
    if (run == 0) {
      round_length = length;
      round_iou = iou;
      continue;
    }
    if (run == 1) {
      EXPECT_NEAR(length, round_length, 1e-6) << "an untrusted up gave an aspect prior";
      continue;
    }
    if (run == 3) camera_body_length = length;
    if (run == 4) {
      // The prior's vertical along the driving direction: a car shorter
      // than the round prior's, and far from the -y body up's.
      EXPECT_LT(length, camera_body_length - 0.5);
      EXPECT_LT(iou, 0.6);
      continue;
    }
    // (This car has the prior's proportions exactly: 1.22 m, IoU 0.41 and
    // 0.69 m off with the round prior; 2.25 m, IoU 0.997 with the aspect.)
    EXPECT_GT(length, round_length + 0.5);
    EXPECT_NEAR(length, 2.25, 0.25);
    EXPECT_GT(iou, std::max(0.8, round_iou + 0.2));
    EXPECT_LT((e.center - car.center).norm(), 0.2);
  }
}

// Feeds a box 20 m ahead and 3 m to the side, sighted as track 1 over
// keyframes 0..whole_last, then a part of it (half its size) as track 2
// over the rest of the drive. The part forms an object of its own; with
// `merging` it merges into the whole (one object of every sighting, within
// `max_off_m` of the box's centre), with `apart` the two stay.
void ExpectThePartMerges(const Drive& drive, int whole_last, const ObjectMapperOptions& merging,
                         const ObjectMapperOptions& apart, double max_off_m) {
  const Eigen::Vector3d centre = 20.0 * Forward(drive.rig) + Eigen::Vector3d(0.0, 3.0, 0.0);
  Ellipsoid part = Box(centre + Eigen::Vector3d(0.0, 0.0, 0.1));
  part.semi_axes *= 0.5;
  const int last = static_cast<int>(drive.world_from_body.size()) - 1;
  for (const bool merge : {false, true}) {
    ObjectMapper mapper(merge ? merging : apart);
    Feed(drive, {{Box(centre), 1, 0, whole_last}, {part, 2, whole_last + 1, last}}, &mapper);
    ASSERT_EQ(mapper.objects().size(), 2u) << "the part is an object of its own";
    mapper.Optimize();
    mapper.Prune(true);
    ASSERT_EQ(mapper.objects().size(), merge ? 1u : 2u);
    if (merge) {
      const ObjectLandmark& object = mapper.objects().begin()->second;
      EXPECT_EQ(object.observation_count(), last + 1);
      EXPECT_LT((object.ellipsoid.center - centre).norm(), max_off_m);
    }
  }
}

// A part of an object sighted under its own track id (a car's rear seen
// over the last keyframes) forms a small object of its own; its outline
// rays pass through the whole, so it merges into it. A separate object,
// off to the side, does not.
TEST(ObjectAccuracyTest, MergesAPieceWhoseRaysPointAtTheWhole) {
  const Drive drive = StraightDrive(16, 0.8);
  ObjectMapperOptions options = SplitOptions(0.0);  // only the ray test may merge
  ObjectMapperOptions off = options;
  off.merge_ray_max_observations = 0;
  // 0.30 m off (the part's outlines pull it): within 0.35 m, so that
  // rounding-level changes to the optimizer's path do not decide it.
  ExpectThePartMerges(drive, 11, options, off, 0.35);
  // Four sightings of another car 5 m to the side: their rays miss the first.
  const Eigen::Vector3d centre = 20.0 * Forward(drive.rig) + Eigen::Vector3d(0.0, 3.0, 0.0);
  Ellipsoid other = Box(centre + Eigen::Vector3d(0.0, -5.0, 0.0));
  ObjectMapper mapper(options);
  Feed(drive, {{Box(centre), 1, 0, 11}, {other, 2, 12, 15}}, &mapper);
  mapper.Optimize();
  mapper.Prune(true);
  EXPECT_EQ(mapper.objects().size(), 2u);
  ObjectMapperOptions bad;
  bad.merge_ray_max_observations = -1;
  EXPECT_THROW(bad.Check(), InputError);
  bad = ObjectMapperOptions();
  bad.merge_ray_max_size_ratio = 0.0;
  EXPECT_THROW(bad.Check(), InputError);
}

// A revisited object's piece can hold more sightings than a fleeting part
// does (pieces of trees passed on each loop of a long drive held 25-37):
// the default limit (40) merges a piece of 20 that the former limit (15)
// left apart.
TEST(ObjectAccuracyTest, MergesALargerPieceUpToTheDefaultLimit) {
  const ObjectMapperOptions defaults = SplitOptions(0.0);
  ASSERT_EQ(defaults.merge_ray_max_observations, 40);
  ObjectMapperOptions former = defaults;
  former.merge_ray_max_observations = 15;
  // 0.33 m off: the part's outlines pull it, as in the test above.
  ExpectThePartMerges(StraightDrive(80, 0.15), 59, defaults, former, 0.45);
}

TEST(ObjectAccuracyTest, FinalPruneNeedsParallax) {
  // Driving 8.8 m past an object 3 m to the side and 14 m ahead: the rays
  // to it turn by atan(3/5.2) - atan(3/14) = 18 degrees.
  const Drive drive = StraightDrive(12, 0.8);
  const Eigen::Vector3d centre = 14.0 * Forward(drive.rig) + Eigen::Vector3d(0.0, 3.0, 0.0);
  const double span_deg =
      (std::atan2(3.0, 14.0 - 8.8) - std::atan2(3.0, 14.0)) * 180.0 / 3.14159265358979323846;
  ASSERT_NEAR(span_deg, 18.0, 1.0);
  for (const double threshold : {0.0, span_deg - 3.0, span_deg + 3.0}) {
    ObjectMapperOptions options = SplitOptions(0.0);
    options.min_parallax_span_deg = threshold;
    ObjectMapper mapper(options);
    Feed(drive, {{Box(centre), 1, 0, 11}}, &mapper);
    mapper.Optimize();
    ASSERT_EQ(mapper.objects().size(), 1u);
    mapper.Prune(true);
    EXPECT_EQ(mapper.objects().size(), threshold > span_deg ? 0u : 1u) << threshold;
  }
  ObjectMapperOptions bad;
  bad.min_parallax_span_deg = 180.0;
  EXPECT_THROW(bad.Check(), InputError);
  bad = ObjectMapperOptions{};
  bad.merge_score = 1.5;
  EXPECT_THROW(bad.Check(), InputError);
}

// An object seen through a gap in three of its fourteen keyframes: there the
// outline is a thin slab at its left end, off the whole's centre (a far
// bus passing behind a tree). Optimize() sets those three outlines aside,
// keeps them in the object, and the estimate returns to the whole.
TEST(ObjectAccuracyTest, SetsAsideTheOutlinesOfAPartSeenThroughAGap) {
  const Drive drive = StraightDrive(14, 0.8);
  const Eigen::Vector3d centre = 14.0 * Forward(drive.rig) + Eigen::Vector3d(0.0, 3.0, 0.0);
  const Ellipsoid whole = Box(centre);
  Ellipsoid part = whole;
  part.center.y() += 0.3;
  part.semi_axes = Eigen::Vector3d(0.6, 0.1, 0.5);
  const std::set<int64_t> gaps = {2, 6, 10};
  std::vector<Sighting> sightings;
  for (int k = 0; k < 14; ++k) sightings.push_back({gaps.count(k) ? part : whole, 1, k, k});
  const auto outlier_keyframes = [](const ObjectLandmark& object) {
    std::set<int64_t> keyframes;
    for (const ObjectObservation& o : object.observations) {
      if (o.outlier) keyframes.insert(o.keyframe_id);
    }
    return keyframes;
  };
  std::optional<double> error_without;
  for (const double factor : {0.0, 3.0}) {
    ObjectMapperOptions options = SplitOptions(0.0);
    options.outlier_factor = factor;
    ObjectMapper mapper(options);
    Feed(drive, sightings, &mapper);
    mapper.Optimize();
    ASSERT_EQ(mapper.objects().size(), 1u) << factor;
    const ObjectLandmark& object = mapper.objects().begin()->second;
    EXPECT_EQ(object.observation_count(), 14) << factor;
    const std::set<int64_t> outliers = outlier_keyframes(object);
    const double error = (object.ellipsoid.center - centre).norm();
    if (factor == 0.0) {
      EXPECT_TRUE(outliers.empty());
      error_without = error;
      continue;
    }
    EXPECT_EQ(outliers, gaps);
    EXPECT_LT(error, 0.05);
    ASSERT_TRUE(error_without);
    EXPECT_LT(error, 0.5 * *error_without) << *error_without;
    // Optimize() again judges every outline afresh, from all of them: the
    // same three, the same place.
    mapper.Optimize();
    ASSERT_EQ(mapper.objects().size(), 1u);
    const ObjectLandmark& again = mapper.objects().begin()->second;
    EXPECT_EQ(outlier_keyframes(again), gaps);
    EXPECT_NEAR((again.ellipsoid.center - centre).norm(), error, 0.01);
    // The map writes the marks with the object's observations.
    SceneGraph graph;
    IdGenerator ids(7);
    std::map<int64_t, NodeId> keyframe_nodes;
    for (size_t k = 0; k < drive.world_from_body.size(); ++k) {
      KeyframeAttributes attributes;
      attributes.map_from_body = drive.world_from_body[k];
      const NodeId node = graph.NewNodeId(ids);
      graph.AddNode(Node(node, attributes));
      keyframe_nodes[static_cast<int64_t>(k)] = node;
    }
    ObjectNodeIds object_nodes;
    ASSERT_EQ(WriteObjectsToSceneGraph(mapper, keyframe_nodes, kInvalidNodeId, ids, &object_nodes,
                                       &graph),
              1u);
    std::set<int64_t> written;
    for (const auto& entry : graph.GetNode(object_nodes.begin()->second).metadata["observations"]) {
      if (entry["outlier"].get<bool>()) written.insert(entry["keyframe"].get<int64_t>());
    }
    EXPECT_EQ(written, gaps);
  }
  ObjectMapperOptions bad;
  bad.outlier_factor = -1.0;
  EXPECT_THROW(bad.Check(), InputError);
  bad.outlier_factor = std::nan("");
  EXPECT_THROW(bad.Check(), InputError);
  bad = ObjectMapperOptions{};
  bad.outlier_min_error = -0.1;
  EXPECT_THROW(bad.Check(), InputError);
  bad = ObjectMapperOptions{};
  bad.outlier_min_observations = 0;
  EXPECT_THROW(bad.Check(), InputError);
  bad = ObjectMapperOptions{};
  bad.gather_min_observations = 0;
  EXPECT_THROW(bad.Check(), InputError);
  bad = ObjectMapperOptions{};
  bad.gather_max_offset = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(bad.Check(), InputError);
  bad = ObjectMapperOptions{};
  bad.gather_max_size_ratio = std::numeric_limits<double>::infinity();
  EXPECT_THROW(bad.Check(), InputError);
  bad = ObjectMapperOptions{};
  bad.gather_min_parallax_deg = -1.0;
  EXPECT_THROW(bad.Check(), InputError);
}

// A box-shaped object: its detections are the silhouettes of a box (the
// convex hull of its projected corners), seen obliquely while driving past.
// The ground truth is the ellipsoid inscribed in the box. The ellipsoid's
// own outline model fits a too large ellipsoid; the box-silhouette passes
// recover the inscribed one.
TEST(ObjectAccuracyTest, BoxSilhouettesGiveTheInscribedEllipsoid) {
  const Drive drive = StraightDrive(12, 0.8);
  const RigCamera& rig_camera = drive.rig.camera(0);
  Ellipsoid truth = Box(14.0 * Forward(drive.rig) + Eigen::Vector3d(0.0, 3.5, 0.0));
  truth.semi_axes = Eigen::Vector3d(1.0, 0.5, 0.4);
  truth.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.6, Eigen::Vector3d::UnitZ()));
  auto run = [&](int box_passes) {
    ObjectMapperOptions options;
    options.observation.outline_offset_px = 0.0;  // exact silhouettes
    options.box_passes = box_passes;
    options.box_silhouette_weight = 1.0;       // a true box
    options.refine.shape_prior_weight = 0.02;  // exact silhouettes observe the shape
    options.min_parallax_span_deg = 0.0;
    ObjectMapper mapper(options);
    for (size_t k = 0; k < drive.world_from_body.size(); ++k) {
      const Rigid3d cam_from_world =
          (drive.world_from_body[k] * rig_camera.body_from_cam).Inverse();
      std::vector<cv::Point2f> corners;
      for (int c = 0; c < 8; ++c) {
        const Eigen::Vector3d local((c & 1) ? 1.0 : -1.0, (c & 2) ? 1.0 : -1.0,
                                    (c & 4) ? 1.0 : -1.0);
        const Eigen::Vector3d world =
            truth.center + truth.rotation * local.cwiseProduct(truth.semi_axes);
        const std::optional<Eigen::Vector2d> pixel =
            rig_camera.model->Project(cam_from_world * world);
        EXPECT_TRUE(pixel) << k;
        if (pixel) corners.emplace_back(pixel->x(), pixel->y());
      }
      std::vector<cv::Point2f> hull;
      cv::convexHull(corners, hull);
      std::vector<CameraPerception> cameras(1);
      cameras[0].camera_index = 0;
      Detection detection;
      detection.label = "car";
      detection.score = 0.9;
      detection.track_id = 1;
      for (const cv::Point2f& p : hull) detection.contour.emplace_back(p.x, p.y);
      cameras[0].detections.push_back(detection);
      mapper.AddKeyframe(static_cast<int64_t>(k), static_cast<int64_t>(k) * 100000000,
                         drive.world_from_body[k], drive.rig, cameras);
    }
    mapper.Optimize();
    mapper.Prune(true);
    EXPECT_EQ(mapper.objects().size(), 1u);
    return mapper.objects().empty() ? Ellipsoid{} : mapper.objects().begin()->second.ellipsoid;
  };
  const Ellipsoid outline_model = run(0);
  const Ellipsoid box_model = run(2);
  const double iou_outline = EllipsoidIoU(outline_model, truth, 20000);
  const double iou_box = EllipsoidIoU(box_model, truth, 20000);
  std::printf(
      "box silhouettes: IoU with the inscribed ellipsoid %.3f (outline model), %.3f (box)\n",
      iou_outline, iou_box);
  EXPECT_GT(outline_model.Volume(), 1.3 * truth.Volume());
  EXPECT_GT(iou_box, iou_outline + 0.1);
  EXPECT_GT(iou_box, 0.7);
  EXPECT_LT((box_model.center - truth.center).norm(), 0.2);
  ObjectMapperOptions bad;
  bad.box_silhouette_weight = 1.5;
  EXPECT_THROW(bad.Check(), InputError);
}

}  // namespace
}  // namespace mcoo::objects
