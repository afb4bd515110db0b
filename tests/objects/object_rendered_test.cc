// Objects from rendered views of the synthetic town: instance ids from the
// ray caster, detections (contours of the visible masks, occlusions,
// truncation, misses, false positives, label confusions, track switches)
// from the simulated Grounding DINO + SAM2 stage with its default error
// rates, ground-truth poses. Checks that the whole object chain holds up on
// realistic outlines (box-like silhouettes, partial views), not only on
// exact ellipsoid outlines.

#include <cstdio>
#include <vector>

#include <gtest/gtest.h>

#include "objects/object_eval.h"
#include "slam/rig/rig_presets.h"
#include "slam/synthetic/drive.h"
#include "slam/synthetic/perception_sim.h"
#include "slam/synthetic/renderer.h"
#include "slam/synthetic/world.h"

namespace mcoo::objects {
namespace {

testing::Stream MakeRenderedStream(int frames, int keyframe_every) {
  testing::Stream stream;
  const synthetic::SyntheticWorld world{synthetic::WorldOptions{}};
  synthetic::DriveOptions drive_options;
  drive_options.frames = frames;
  const synthetic::Drive drive(world.roads(), drive_options);
  stream.rig = MakeRigPreset(RigPresetOptions{});
  stream.objects = world.objects();
  synthetic::RenderOptions render;
  render.antialias = false;  // only the instance ids are used
  const synthetic::Renderer renderer(world, stream.rig, render, 1);
  std::vector<std::string> labels;
  for (const synthetic::WorldObject& object : world.objects()) labels.push_back(object.class_name);
  synthetic::PerceptionSimulator simulator(stream.rig, labels, synthetic::PerceptionSimOptions{});
  std::vector<synthetic::CameraImage> images;
  for (int k = 0; k < frames; ++k) {
    const synthetic::DriveFrame& frame = drive.frames()[static_cast<size_t>(k)];
    renderer.Render(k, k / drive_options.rate_hz, {frame.world_from_body}, &images);
    std::vector<cv::Mat> ids;
    for (const synthetic::CameraImage& image : images) ids.push_back(image.instance_ids);
    FramePerception perception = simulator.Process(k, frame.timestamp_ns, ids);
    if (k % keyframe_every != 0) continue;
    testing::StreamKeyframe keyframe;
    keyframe.id = k;
    keyframe.timestamp_ns = frame.timestamp_ns;
    keyframe.world_from_body = frame.world_from_body;
    keyframe.cameras = std::move(perception.cameras);
    for (const CameraPerception& camera : keyframe.cameras) {
      stream.detections += static_cast<int>(camera.detections.size());
    }
    stream.keyframes.push_back(std::move(keyframe));
  }
  const synthetic::PerceptionStats& stats = simulator.stats();
  stream.track_switches = static_cast<int>(stats.track_switches);
  stream.label_confusions = static_cast<int>(stats.label_confusions);
  return stream;
}

TEST(ObjectRenderedTest, DefaultDetectorErrors) {
  const testing::Stream stream = MakeRenderedStream(80, 2);
  std::printf(
      "rendered stream: %zu keyframes, %d detections, %d track switches, %d label "
      "confusions (all frames)\n",
      stream.keyframes.size(), stream.detections, stream.track_switches, stream.label_confusions);
  ASSERT_GT(stream.detections, 300);
  for (const AssociationScore score :
       {AssociationScore::kWeighted, AssociationScore::kIoU, AssociationScore::kWasserstein}) {
    ObjectMapperOptions options;
    options.association.score = score;
    const testing::Evaluation ev = testing::Evaluate(stream, testing::RunMapper(stream, options));
    testing::Print(AssociationScoreName(score).c_str(), ev);
    if (score != AssociationScore::kWeighted) continue;
    // A regression guard at the level reached so far (see docs/objects.md,
    // "Known limits"): association stays clean, estimation on masks of
    // occluded and box-shaped objects is far from the exact-outline case.
    EXPECT_GE(ev.pair_precision, 0.95);
    EXPECT_GE(ev.pair_f1, 0.6);
    EXPECT_GE(ev.object_recall, 0.55);
    EXPECT_GE(ev.object_precision, 0.6);
    EXPECT_LT(ev.median_centre_error_m, 2.0);
  }
}

}  // namespace
}  // namespace mcoo::objects
