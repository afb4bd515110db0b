#include "slam/rig/rig_io.h"

#include <cmath>

#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>

#include "graph/util/error.h"
#include "slam/rig/rig_presets.h"
#include "test_util.h"

namespace mcoo {
namespace {

using ::mcoo::testing::TempDir;
using ::mcoo::testing::WriteFile;

// Three cameras: an MEI fisheye, a Kannala-Brandt fisheye chained with
// T_cn_cnm1, and a double-sphere camera rotated 90 degrees about y.
const char* kCamchain = R"(
cam0:
  camera_model: omni
  intrinsics: [1.2, 400.0, 401.0, 320.5, 240.5]
  distortion_model: radtan
  distortion_coeffs: [-0.1, 0.02, 0.001, -0.0005]
  resolution: [640, 480]
  rostopic: /cam0/image_raw
cam1:
  camera_model: pinhole
  intrinsics: [300.0, 300.0, 319.5, 239.5]
  distortion_model: equidistant
  distortion_coeffs: [0.01, -0.002, 0.0003, -0.00001]
  resolution: [640, 480]
  T_cn_cnm1:
  - [1.0, 0.0, 0.0, -0.5]
  - [0.0, 1.0, 0.0, 0.0]
  - [0.0, 0.0, 1.0, 0.0]
  - [0.0, 0.0, 0.0, 1.0]
cam2:
  camera_model: ds
  intrinsics: [-0.2, 0.6, 250.0, 250.0, 320.0, 240.0]
  distortion_model: none
  distortion_coeffs: []
  resolution: [640, 480]
  T_cn_cnm1:
  - [0.0, 0.0, -1.0, 0.1]
  - [0.0, 1.0, 0.0, 0.0]
  - [1.0, 0.0, 0.0, 0.2]
  - [0.0, 0.0, 0.0, 1.0]
)";

std::string ErrorOf(const std::string& yaml) {
  try {
    ParseRigYaml(yaml, "rig.yaml");
  } catch (const InputError& error) {
    return error.what();
  }
  return "";
}

TEST(RigIo, ReadsKalibrCamchainAndChainsExtrinsics) {
  const Rig rig = ParseRigYaml(kCamchain, "camchain.yaml");
  ASSERT_EQ(rig.size(), 3u);
  EXPECT_EQ(rig.camera(0).name, "cam0");
  EXPECT_EQ(rig.camera(0).model->Name(), "omni-radtan");
  EXPECT_EQ(rig.camera(1).model->Name(), "pinhole-equidistant");
  EXPECT_EQ(rig.camera(2).model->Name(), "ds-none");
  EXPECT_EQ(rig.camera(0).rostopic, "/cam0/image_raw");
  // Body = cam0.
  EXPECT_TRUE(rig.camera(0).body_from_cam.ToMatrix().isApprox(Eigen::Matrix4d::Identity()));
  // cam1_from_cam0 translates by -0.5 in x, so cam1 sits at +0.5 in the body.
  EXPECT_TRUE(rig.camera(1).body_from_cam.translation.isApprox(Eigen::Vector3d(0.5, 0, 0)));
  // cam2_from_body = T_c2_c1 * T_c1_c0.
  Eigen::Matrix4d c2_from_c1;
  c2_from_c1 << 0, 0, -1, 0.1, 0, 1, 0, 0, 1, 0, 0, 0.2, 0, 0, 0, 1;
  Eigen::Matrix4d c1_from_c0 = Eigen::Matrix4d::Identity();
  c1_from_c0(0, 3) = -0.5;
  const Eigen::Matrix4d expected_body_from_c2 = (c2_from_c1 * c1_from_c0).inverse();
  EXPECT_TRUE(rig.camera(2).body_from_cam.ToMatrix().isApprox(expected_body_from_c2, 1e-12))
      << rig.camera(2).body_from_cam.ToMatrix();
}

TEST(RigIo, ImuExtrinsicsMakeTheImuTheBody) {
  const std::string yaml = R"(
cam0:
  camera_model: pinhole
  intrinsics: [458.0, 457.0, 367.0, 248.0]
  distortion_model: radtan
  distortion_coeffs: [-0.28, 0.07, 0.0002, 0.00002]
  resolution: [752, 480]
  T_cam_imu:
  - [0.0, -1.0, 0.0, 0.05]
  - [1.0, 0.0, 0.0, -0.01]
  - [0.0, 0.0, 1.0, 0.02]
  - [0.0, 0.0, 0.0, 1.0]
cam1:
  camera_model: pinhole
  intrinsics: [457.0, 456.0, 379.0, 255.0]
  distortion_model: radtan
  distortion_coeffs: [-0.28, 0.07, -0.0001, -0.00001]
  resolution: [752, 480]
  T_cam_imu:
  - [0.0, -1.0, 0.0, -0.06]
  - [1.0, 0.0, 0.0, -0.01]
  - [0.0, 0.0, 1.0, 0.02]
  - [0.0, 0.0, 0.0, 1.0]
)";
  const Rig rig = ParseRigYaml(yaml, "imu.yaml");
  ASSERT_EQ(rig.size(), 2u);
  ASSERT_TRUE(rig.camera(0).cam_from_imu.has_value());
  const Eigen::Matrix4d product =
      rig.camera(0).body_from_cam.ToMatrix() * rig.camera(0).cam_from_imu->ToMatrix();
  EXPECT_TRUE(product.isApprox(Eigen::Matrix4d::Identity(), 1e-12));
  EXPECT_NEAR(
      (rig.camera(0).body_from_cam.translation - rig.camera(1).body_from_cam.translation).norm(),
      0.11, 1e-12);
}

TEST(RigIo, ExplicitBodyFromCamWins) {
  std::string yaml = kCamchain;
  yaml += R"(  T_body_cam:
  - [1.0, 0.0, 0.0, 7.0]
  - [0.0, 1.0, 0.0, 8.0]
  - [0.0, 0.0, 1.0, 9.0]
  - [0.0, 0.0, 0.0, 1.0]
  name: rear
  mask: masks/rear.png
)";
  const Rig rig = ParseRigYaml(yaml, "rig.yaml", "/data/seq");
  EXPECT_EQ(rig.camera(2).name, "rear");
  EXPECT_TRUE(rig.camera(2).body_from_cam.translation.isApprox(Eigen::Vector3d(7, 8, 9)));
  EXPECT_EQ(rig.camera(2).mask_path, std::filesystem::path("/data/seq/masks/rear.png"));
  EXPECT_EQ(rig.FindCamera("rear"), std::optional<size_t>(2));
  EXPECT_EQ(rig.FindCamera("1"), std::optional<size_t>(1));
  EXPECT_EQ(rig.FindCamera("front"), std::nullopt);
}

TEST(RigIo, WriteThenReadIsLossless) {
  const Rig rig = ParseRigYaml(kCamchain, "camchain.yaml");
  TempDir dir;
  WriteRigYaml(rig, dir / "rig.yaml");
  const Rig again = ReadRigYaml(dir / "rig.yaml");
  ASSERT_EQ(again.size(), rig.size());
  for (size_t i = 0; i < rig.size(); ++i) {
    const RigCamera& a = rig.camera(i);
    const RigCamera& b = again.camera(i);
    EXPECT_EQ(a.name, b.name);
    EXPECT_EQ(a.model->Name(), b.model->Name());
    EXPECT_EQ(a.model->intrinsics(), b.model->intrinsics());
    EXPECT_EQ(a.model->distortion_coeffs(), b.model->distortion_coeffs());
    EXPECT_EQ(a.model->width(), b.model->width());
    EXPECT_EQ(a.model->height(), b.model->height());
    EXPECT_TRUE(a.body_from_cam.ToMatrix().isApprox(b.body_from_cam.ToMatrix(), 1e-14));
    EXPECT_EQ(a.rostopic, b.rostopic);
  }
  // The written T_cn_cnm1 chain alone reproduces the extrinsics (Kalibr readers).
  std::string text = testing::ReadFile(dir / "rig.yaml");
  EXPECT_NE(text.find("T_cn_cnm1"), std::string::npos);
}

TEST(RigIo, BodyUpIsReadNormalizedAndWrittenBack) {
  // Absent or null: the rig does not say (the object layer then takes z).
  EXPECT_FALSE(ParseRigYaml(kCamchain, "camchain.yaml").body_up().has_value());
  EXPECT_FALSE(ParseRigYaml(std::string(kCamchain) + "body_up: ~\n", "rig.yaml").body_up());
  EXPECT_FALSE(ParseRigYaml(std::string(kCamchain) + "body_up: null\n", "rig.yaml").body_up());

  const Rig rig = ParseRigYaml(std::string(kCamchain) + "body_up: [0, -2, 0]\n", "rig.yaml");
  ASSERT_TRUE(rig.body_up().has_value());
  EXPECT_EQ(*rig.body_up(), Eigen::Vector3d(0.0, -1.0, 0.0));

  // An oblique up survives the round trip through the writer bit-exactly.
  Rig oblique = rig;
  oblique.set_body_up(Eigen::Vector3d(0.1, -0.3, 1.0 / 3.0));
  TempDir dir;
  WriteRigYaml(oblique, dir / "rig.yaml");
  const Rig again = ReadRigYaml(dir / "rig.yaml");
  ASSERT_TRUE(again.body_up().has_value());
  EXPECT_EQ(*again.body_up(), *oblique.body_up());
  EXPECT_NEAR(again.body_up()->norm(), 1.0, 1e-15);

  // Cleared, it is not written.
  oblique.set_body_up(std::nullopt);
  EXPECT_EQ(RigToYaml(oblique).find("body_up"), std::string::npos);

  // The presets' body frame is x forward, y left, z up.
  EXPECT_EQ(MakeRigPreset({}).body_up(), Eigen::Vector3d::UnitZ());
}

TEST(RigIo, BodyUpErrorsNameTheField) {
  for (const char* bad :
       {"body_up: [0, 1]", "body_up: [0, 0, 1, 0]", "body_up: up", "body_up: {x: 1}",
        "body_up: [0, x, 1]", "body_up: [0, .nan, 1]", "body_up: [0, 0, 0]",
        "body_up: [0, 0, 1e200]", "body_up: [0, 0, 1e-200]"}) {
    const std::string error = ErrorOf(std::string(kCamchain) + bad + "\n");
    EXPECT_NE(error.find("rig.yaml"), std::string::npos) << bad << ": " << error;
    EXPECT_NE(error.find("body_up"), std::string::npos) << bad << ": " << error;
  }
  Rig rig = ParseRigYaml(kCamchain, "camchain.yaml");
  EXPECT_THROW(rig.set_body_up(Eigen::Vector3d::Zero()), InputError);
  EXPECT_THROW(rig.set_body_up(Eigen::Vector3d(0.0, std::nan(""), 1.0)), InputError);
  EXPECT_FALSE(rig.body_up().has_value());  // a refused up leaves the rig as it was
}

TEST(RigIo, ErrorsNameFileCameraAndField) {
  auto replace = [](std::string text, const std::string& from, const std::string& to) {
    const size_t pos = text.find(from);
    EXPECT_NE(pos, std::string::npos) << from;
    return text.replace(pos, from.size(), to);
  };
  std::string error = ErrorOf(replace(kCamchain, "camera_model: ds", "camera_model: fancy"));
  EXPECT_NE(error.find("rig.yaml"), std::string::npos) << error;
  EXPECT_NE(error.find("cam2.camera_model"), std::string::npos) << error;
  EXPECT_NE(error.find("fancy"), std::string::npos) << error;

  error = ErrorOf(
      replace(kCamchain, "[1.2, 400.0, 401.0, 320.5, 240.5]", "[400.0, 401.0, 320.5, 240.5]"));
  EXPECT_NE(error.find("cam0"), std::string::npos) << error;
  EXPECT_NE(error.find("intrinsics"), std::string::npos) << error;

  error = ErrorOf(replace(kCamchain, "[0.0, 0.0, -1.0, 0.1]", "[0.0, 0.5, -1.0, 0.1]"));
  EXPECT_NE(error.find("cam2.T_cn_cnm1"), std::string::npos) << error;
  EXPECT_NE(error.find("orthonormal"), std::string::npos) << error;

  error = ErrorOf(replace(kCamchain, "resolution: [640, 480]\n  rostopic",
                          "resolution: [-640, 480]\n  rostopic"));
  EXPECT_NE(error.find("cam0.resolution"), std::string::npos) << error;

  error = ErrorOf(replace(kCamchain, "distortion_model: none", "distortion_model: radtan"));
  EXPECT_NE(error.find("cam2.distortion_model"), std::string::npos) << error;

  error = ErrorOf(replace(kCamchain, "intrinsics: [300.0, 300.0", "intrinsics: [300.0, nan"));
  EXPECT_NE(error.find("cam1.intrinsics[1]"), std::string::npos) << error;

  error = ErrorOf(replace(kCamchain, "cam2:", "cam3:"));
  EXPECT_NE(error.find("without gaps"), std::string::npos) << error;

  error = ErrorOf(std::string(kCamchain) + "  name: cam0\n");
  EXPECT_NE(error.find("duplicate camera name"), std::string::npos) << error;

  error = ErrorOf("cam0: [unclosed");
  EXPECT_NE(error.find("malformed YAML"), std::string::npos) << error;

  error = ErrorOf("just a string");
  EXPECT_NE(error.find("rig.yaml"), std::string::npos) << error;

  error = ErrorOf(replace(kCamchain,
                          "  T_cn_cnm1:\n  - [1.0, 0.0, 0.0, -0.5]\n  - [0.0, 1.0, 0.0, 0.0]\n  - "
                          "[0.0, 0.0, 1.0, 0.0]\n  - [0.0, 0.0, 0.0, 1.0]\n",
                          ""));
  EXPECT_NE(error.find("cam1: no extrinsics"), std::string::npos) << error;

  try {
    ReadRigYaml("/nonexistent/rig.yaml");
    ADD_FAILURE() << "expected an error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/rig.yaml"), std::string::npos);
  }
}

TEST(RigIo, ReadsEurocSensorYaml) {
  TempDir dir;
  WriteFile(dir / "mav0/cam0/sensor.yaml", R"(%YAML:1.0
sensor_type: camera
comment: test camera 0
T_BS:
  cols: 4
  rows: 4
  data: [0.0, -1.0, 0.0, -0.02,
         1.0, 0.0, 0.0, -0.06,
         0.0, 0.0, 1.0, 0.01,
         0.0, 0.0, 0.0, 1.0]
rate_hz: 20
resolution: [752, 480]
camera_model: pinhole
intrinsics: [450.0, 451.0, 370.0, 250.0] #fu, fv, cu, cv
distortion_model: radial-tangential
distortion_coefficients: [-0.28, 0.07, 0.0002, 0.00002]
)");
  WriteFile(dir / "mav0/cam1/sensor.yaml", R"(sensor_type: camera
T_BS:
  cols: 4
  rows: 4
  data: [0.0, -1.0, 0.0, -0.02,
         1.0, 0.0, 0.0, 0.05,
         0.0, 0.0, 1.0, 0.01,
         0.0, 0.0, 0.0, 1.0]
resolution: [752, 480]
camera_model: pinhole
intrinsics: [452.0, 453.0, 371.0, 251.0]
distortion_model: radial-tangential
distortion_coefficients: [-0.27, 0.06, 0.0001, 0.00001]
)");
  const RigCamera camera = ReadEurocSensorYaml(dir / "mav0/cam0/sensor.yaml", "cam0");
  EXPECT_EQ(camera.model->Name(), "pinhole-radtan");
  EXPECT_EQ(camera.model->intrinsics(), (std::vector<double>{450.0, 451.0, 370.0, 250.0}));
  EXPECT_TRUE(camera.body_from_cam.translation.isApprox(Eigen::Vector3d(-0.02, -0.06, 0.01)));
  // A folder loads as a 2-camera rig with an 11 cm baseline.
  const Rig rig = LoadRig(dir.path());
  ASSERT_EQ(rig.size(), 2u);
  EXPECT_NEAR(
      (rig.camera(0).body_from_cam.translation - rig.camera(1).body_from_cam.translation).norm(),
      0.11, 1e-12);
  // A single sensor.yaml loads as a one-camera rig.
  EXPECT_EQ(LoadRig(dir / "mav0/cam1/sensor.yaml").size(), 1u);
}

TEST(RigIo, LoadRigFindsRigYamlInAFolder) {
  TempDir dir;
  WriteFile(dir / "rig.yaml", kCamchain);
  EXPECT_EQ(LoadRig(dir.path()).size(), 3u);
  TempDir empty;
  EXPECT_THROW(LoadRig(empty.path()), InputError);
  EXPECT_THROW(LoadRig(empty / "missing.yaml"), InputError);
}

// Real calibration of a surround-view fisheye camera written by OpenCV.
TEST(RigIo, ReadsRealOpenCvFisheyeCalibration) {
  MCOO_REQUIRE_SHARED_DATA("surround_view_fisheye/yaml/front.yaml");
  const auto path = testing::SharedDataDir() / "surround_view_fisheye/yaml/front.yaml";
  const Rig rig = LoadRig(path);
  ASSERT_EQ(rig.size(), 1u);
  const CameraModel& model = *rig.camera(0).model;
  EXPECT_EQ(rig.camera(0).name, "front");
  EXPECT_EQ(model.Name(), "pinhole-equidistant");
  EXPECT_EQ(model.width(), 960);
  EXPECT_EQ(model.height(), 640);

  cv::FileStorage storage(path.string(), cv::FileStorage::READ);
  cv::Mat K;
  cv::Mat D;
  storage["camera_matrix"] >> K;
  storage["dist_coeffs"] >> D;
  EXPECT_DOUBLE_EQ(model.intrinsics()[0], K.at<double>(0, 0));
  EXPECT_DOUBLE_EQ(model.intrinsics()[3], K.at<double>(1, 2));
  // Our unprojection agrees with cv::fisheye::undistortPoints on the real lens.
  std::vector<cv::Point2d> pixels;
  for (int v = 40; v < 640; v += 80) {
    for (int u = 60; u < 960; u += 100) pixels.emplace_back(u, v);
  }
  std::vector<cv::Point2d> normalized;
  cv::fisheye::undistortPoints(pixels, normalized, K, D);
  int compared = 0;
  for (size_t i = 0; i < pixels.size(); ++i) {
    const auto bearing = model.Unproject(Eigen::Vector2d(pixels[i].x, pixels[i].y));
    ASSERT_TRUE(bearing.has_value()) << pixels[i];
    if ((*bearing).z() < 0.2) continue;  // cv::fisheye normalizes by z; skip near 90 degrees
    EXPECT_NEAR(bearing->x() / bearing->z(), normalized[i].x, 1e-5) << pixels[i];
    EXPECT_NEAR(bearing->y() / bearing->z(), normalized[i].y, 1e-5) << pixels[i];
    ++compared;
  }
  EXPECT_GT(compared, 30);
}

}  // namespace
}  // namespace mcoo
