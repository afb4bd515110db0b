// Objects from rendered views of the synthetic town: instance ids from the
// ray caster, detections (contours of the visible masks, occlusions,
// truncation, misses, false positives, label confusions, track switches)
// from the simulated Grounding DINO + SAM2 stage with its default error
// rates, ground-truth poses, and map points inside each detection's box
// (object and background, as the pipeline passes them). Checks that the whole object chain holds up
// on realistic outlines (box-like silhouettes, partial views), not only on exact ellipsoid
// outlines.

#include <cstdio>
#include <vector>

#include <gtest/gtest.h>

#include "objects/object_eval.h"
#include "objects/object_rendered_stream.h"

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

}  // namespace
}  // namespace mcoo::objects
