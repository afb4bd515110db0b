#include "slam/rig/rig_presets.h"

#include <gtest/gtest.h>

#include "graph/util/error.h"
#include "slam/rig/rig_io.h"
#include "slam/rig/rig_report.h"
#include "test_util.h"

namespace mcoo {
namespace {

TEST(RigPresets, Surround4IsAFisheyeRingForEveryModel) {
  for (const char* model : {"mei", "kb", "ds", "eucm"}) {
    RigPresetOptions options;
    options.model = model;
    const Rig rig = MakeRigPreset(options);
    ASSERT_EQ(rig.size(), 4u) << model;
    RigReportOptions report_options;
    report_options.sphere_samples = 5000;
    const RigReport report = ComputeRigReport(rig, report_options);
    for (const CameraReport& camera : report.cameras) {
      // Asked for 200 degrees; lens distortion moves it by a few.
      EXPECT_NEAR(camera.horizontal_fov_deg, 200.0, 8.0) << model << " " << camera.name;
      EXPECT_GT(camera.max_fov_deg, 180.0) << model;
    }
    EXPECT_TRUE(report.has_metric_pair) << model;
    EXPECT_GT(report.sphere_coverage, 0.9) << model;
    // front, left, back, right: axes 90 degrees apart in yaw.
    EXPECT_GT(report.cameras[1].optical_axis_in_body.y(), 0.9);
    EXPECT_LT(report.cameras[2].optical_axis_in_body.x(), -0.9);
  }
}

TEST(RigPresets, Surround6StereoAndMonoHaveTheirLayouts) {
  RigPresetOptions options;
  options.preset = "surround6";
  const Rig six = MakeRigPreset(options);
  ASSERT_EQ(six.size(), 6u);
  const Eigen::Vector3d front_left =
      six.camera(1).body_from_cam.rotation * Eigen::Vector3d::UnitZ();
  EXPECT_NEAR(std::atan2(front_left.y(), front_left.x()) * 180 / M_PI, 70.0, 1e-9);

  options.preset = "stereo";
  const Rig stereo = MakeRigPreset(options);
  ASSERT_EQ(stereo.size(), 2u);
  EXPECT_EQ(stereo.camera(0).model->Name(), "pinhole-radtan");
  EXPECT_NEAR(
      (stereo.camera(0).body_from_cam.translation - stereo.camera(1).body_from_cam.translation)
          .norm(),
      0.5, 1e-12);
  const RigReport report = ComputeRigReport(stereo);
  EXPECT_NEAR(report.cameras[0].horizontal_fov_deg, 90.0, 3.0);
  EXPECT_TRUE(report.pairs[0].metric_triangulation);

  options.preset = "mono";
  EXPECT_EQ(MakeRigPreset(options).size(), 1u);

  options.preset = "surround4";
  options.camera_count = 5;
  EXPECT_EQ(MakeRigPreset(options).size(), 5u);
}

TEST(RigPresets, RoundTripThroughRigYaml) {
  testing::TempDir dir;
  for (const std::string& name : RigPresetNames()) {
    RigPresetOptions options;
    options.preset = name;
    const Rig rig = MakeRigPreset(options);
    WriteRigYaml(rig, dir / (name + ".yaml"));
    const Rig again = ReadRigYaml(dir / (name + ".yaml"));
    ASSERT_EQ(again.size(), rig.size()) << name;
    EXPECT_EQ(again.body_up(), Eigen::Vector3d::UnitZ()) << name;  // x forward, y left, z up
    for (size_t i = 0; i < rig.size(); ++i) {
      EXPECT_EQ(again.camera(i).name, rig.camera(i).name);
      EXPECT_EQ(again.camera(i).model->intrinsics(), rig.camera(i).model->intrinsics());
      EXPECT_TRUE(again.camera(i).body_from_cam.ToMatrix().isApprox(
          rig.camera(i).body_from_cam.ToMatrix(), 1e-14));
    }
  }
}

TEST(RigPresets, RejectsBadOptions) {
  RigPresetOptions options;
  options.preset = "octopus";
  EXPECT_THROW(MakeRigPreset(options), InputError);
  options = {};
  options.model = "lens";
  EXPECT_THROW(MakeRigPreset(options), InputError);
  options = {};
  options.width = -5;
  EXPECT_THROW(MakeRigPreset(options), InputError);
  options = {};
  options.horizontal_fov_deg = std::nan("");
  EXPECT_THROW(MakeRigPreset(options), InputError);
}

}  // namespace
}  // namespace mcoo
