#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "cli/app.h"
#include "cli/cli_test_util.h"
#include "test_util.h"

namespace mcoo::cli {
namespace {

using ::mcoo::testing::TempDir;
using ::mcoo::testing::WriteFile;
using nlohmann::json;

const char* kRig = R"(
cam0:
  name: front
  camera_model: omni
  intrinsics: [1.5, 500.0, 500.0, 319.5, 239.5]
  distortion_model: radtan
  distortion_coeffs: [-0.05, 0.01, 0.0, 0.0]
  resolution: [640, 480]
cam1:
  name: back
  camera_model: eucm
  intrinsics: [0.6, 1.1, 250.0, 250.0, 319.5, 239.5]
  distortion_model: none
  resolution: [640, 480]
  T_body_cam:
  - [-1.0, 0.0, 0.0, -1.0]
  - [0.0, 1.0, 0.0, 0.0]
  - [0.0, 0.0, -1.0, 0.0]
  - [0.0, 0.0, 0.0, 1.0]
)";

class RigCommandTest : public ::testing::Test {
 protected:
  void SetUp() override { WriteFile(dir_ / "rig.yaml", kRig); }
  std::string rig() const { return (dir_ / "rig.yaml").string(); }
  TempDir dir_;
};

TEST_F(RigCommandTest, CheckReportsCamerasAndPairs) {
  const CliResult result = RunCli({"rig", "check", "--rig", rig(), "--json"});
  ASSERT_EQ(result.code, 0) << result.err;
  const json report = json::parse(result.out);
  ASSERT_EQ(report["cameras"].size(), 2u);
  EXPECT_EQ(report["cameras"][0]["name"], "front");
  EXPECT_EQ(report["cameras"][0]["model"], "omni-radtan");
  EXPECT_GT(report["cameras"][0]["max_fov_deg"].get<double>(), 180.0);
  EXPECT_NEAR(report["cameras"][1]["optical_axis_in_body"][2].get<double>(), -1.0, 1e-12);
  ASSERT_EQ(report["pairs"].size(), 1u);
  EXPECT_NEAR(report["pairs"][0]["baseline_m"].get<double>(), 1.0, 1e-12);
  EXPECT_TRUE(report["pairs"][0]["overlapping"].get<bool>());
  EXPECT_TRUE(report["body_up"].is_null());  // this rig does not say

  const CliResult human = RunCli({"rig", "check", "--rig", rig()});
  ASSERT_EQ(human.code, 0) << human.err;
  EXPECT_NE(human.out.find("front - back"), std::string::npos) << human.out;
  EXPECT_NE(human.out.find("Body up: not given"), std::string::npos) << human.out;
  EXPECT_NE(human.out.find("Sphere coverage"), std::string::npos);
}

TEST_F(RigCommandTest, ProjectAndUnprojectRoundTrip) {
  // A point behind and to the side: only a >180 degree fisheye sees it.
  CliResult result = RunCli(
      {"rig", "project", "--rig", rig(), "--camera", "front", "--point=-1,0.5,-0.2", "--json"});
  ASSERT_EQ(result.code, 0) << result.err;
  json projected = json::parse(result.out);
  ASSERT_TRUE(projected["valid"].get<bool>()) << result.out;
  const double u = projected["pixel"][0];
  const double v = projected["pixel"][1];
  result = RunCli({"rig", "unproject", "--rig", rig(), "--camera", "0", "--pixel",
                   std::to_string(u) + "," + std::to_string(v), "--json"});
  ASSERT_EQ(result.code, 0) << result.err;
  const json bearing = json::parse(result.out)["bearing"];
  const Eigen::Vector3d expected = Eigen::Vector3d(-1, 0.5, -0.2).normalized();
  EXPECT_NEAR(bearing[0].get<double>(), expected.x(), 1e-5);
  EXPECT_NEAR(bearing[1].get<double>(), expected.y(), 1e-5);
  EXPECT_NEAR(bearing[2].get<double>(), expected.z(), 1e-5);

  // A negative value given as a separate argument works too.
  result = RunCli(
      {"rig", "project", "--rig", rig(), "--camera", "front", "--point", "-1,0.5,2", "--json"});
  ASSERT_EQ(result.code, 0) << result.err;
  EXPECT_TRUE(json::parse(result.out)["valid"].get<bool>());
}

TEST_F(RigCommandTest, InvalidProjectionSaysSo) {
  const CliResult result =
      RunCli({"rig", "project", "--rig", rig(), "--camera", "front", "--point=0,0,-1", "--json"});
  ASSERT_EQ(result.code, 0) << result.err;
  EXPECT_FALSE(json::parse(result.out)["valid"].get<bool>()) << result.out;
}

TEST_F(RigCommandTest, BadInputIsAOneLineError) {
  CliResult result = RunCli({"rig", "project", "--rig", rig(), "--camera", "side", "--point=1,2,3"});
  EXPECT_NE(result.code, 0);
  EXPECT_NE(result.err.find("no camera 'side'"), std::string::npos) << result.err;
  EXPECT_EQ(std::count(result.err.begin(), result.err.end(), '\n'), 1) << result.err;

  result = RunCli({"rig", "project", "--rig", rig(), "--camera", "0", "--point=1,2"});
  EXPECT_NE(result.code, 0);
  EXPECT_NE(result.err.find("--point"), std::string::npos) << result.err;

  result = RunCli({"rig", "unproject", "--rig", rig(), "--camera", "0", "--pixel=a,b"});
  EXPECT_NE(result.code, 0);
  EXPECT_NE(result.err.find("--pixel"), std::string::npos) << result.err;

  result = RunCli({"rig", "check", "--rig", (dir_ / "missing.yaml").string()});
  EXPECT_EQ(result.code, 1);
  EXPECT_NE(result.err.find("missing.yaml"), std::string::npos) << result.err;

  WriteFile(dir_ / "bad.yaml", "cam0: {camera_model: pinhole}\n");
  result = RunCli({"rig", "check", "--rig", (dir_ / "bad.yaml").string()});
  EXPECT_EQ(result.code, 1);
  EXPECT_NE(result.err.find("cam0.intrinsics"), std::string::npos) << result.err;
}

TEST_F(RigCommandTest, ConvertWritesAReadableRig) {
  const std::string out = (dir_ / "converted.yaml").string();
  CliResult result = RunCli({"rig", "convert", "--rig", rig(), "--out", out});
  ASSERT_EQ(result.code, 0) << result.err;
  result = RunCli({"rig", "check", "--rig", out, "--json"});
  ASSERT_EQ(result.code, 0) << result.err;
  EXPECT_EQ(json::parse(result.out)["cameras"][1]["name"], "back");

  // A preset says which way is up, and the written rig keeps it.
  result = RunCli({"rig", "preset", "surround4", "--out", out});
  ASSERT_EQ(result.code, 0) << result.err;
  result = RunCli({"rig", "check", "--rig", out, "--json"});
  ASSERT_EQ(result.code, 0) << result.err;
  EXPECT_EQ(json::parse(result.out)["body_up"], json::array({0.0, 0.0, 1.0}));
}

TEST(RigCommandRealData, ChecksTheKittiSequenceRig) {
  MCOO_REQUIRE_SHARED_DATA("kitti07_mono");
  const CliResult result = RunCli(
      {"rig", "check", "--rig", (testing::SharedDataDir() / "kitti07_mono").string(), "--json"});
  ASSERT_EQ(result.code, 0) << result.err;
  const json report = json::parse(result.out);
  ASSERT_EQ(report["cameras"].size(), 1u);
  EXPECT_EQ(report["cameras"][0]["resolution"], json::array({1226, 370}));
  EXPECT_EQ(report["body_up"], json::array({0.0, -1.0, 0.0}));  // cam0's frame: y down
  const CliResult human =
      RunCli({"rig", "check", "--rig", (testing::SharedDataDir() / "kitti07_mono").string()});
  ASSERT_EQ(human.code, 0) << human.err;
  EXPECT_NE(human.out.find("Body up: [+0.000 -1.000 +0.000]"), std::string::npos) << human.out;
  EXPECT_NE(human.out.find("[+0.000 +0.000 +0.000]"), std::string::npos) << human.out;  // cam0
  // Pinhole, fx = 707.0912, cx = 601.8873: hfov = atan(cx'/fx) + atan((w - cx')/fx).
  const double fx = 707.0912;
  const double cx = 601.8873;
  const double expected =
      (std::atan((cx + 0.5) / fx) + std::atan((1226 - 0.5 - cx) / fx)) * 180 / M_PI;
  EXPECT_NEAR(report["cameras"][0]["horizontal_fov_deg"].get<double>(), expected, 0.05);
}

}  // namespace
}  // namespace mcoo::cli
