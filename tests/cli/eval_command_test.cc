#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "cli/app.h"
#include "cli/cli_test_util.h"
#include "graph/trajectory/trajectory_io.h"
#include "test_util.h"

namespace mcoo::cli {
namespace {

bool Contains(const std::string& text, const std::string& needle) {
  return text.find(needle) != std::string::npos;
}

Trajectory MakeGroundTruth() {
  Trajectory trajectory;
  for (int i = 0; i < 50; ++i) {
    const double s = 0.2 * i;
    StampedPose pose;
    pose.timestamp_ns = 1'000'000'000'000 + static_cast<TimestampNs>(i) * 100'000'000;
    pose.world_from_body =
        Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.3 * s, Eigen::Vector3d::UnitZ())),
                Eigen::Vector3d(5 * std::cos(0.4 * s), 3 * std::sin(0.6 * s), 0.3 * s));
    trajectory.poses.push_back(pose);
  }
  return trajectory;
}

// Files for one evaluation: gt (TUM) and est = (1/2) R^-1 (gt - t) (TUM).
class EvalCommandTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const Trajectory gt = MakeGroundTruth();
    gt_from_est_.scale = 2.0;
    gt_from_est_.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitY()));
    gt_from_est_.translation = Eigen::Vector3d(1, -2, 3);
    const Sim3d est_from_gt = gt_from_est_.Inverse();
    Trajectory est = gt;
    for (StampedPose& pose : est.poses) pose.world_from_body = est_from_gt * pose.world_from_body;
    gt_path_ = (dir_ / "gt.txt").string();
    est_path_ = (dir_ / "est.txt").string();
    WriteTrajectory(gt_path_, gt, TrajectoryFormat::kTum);
    WriteTrajectory(est_path_, est, TrajectoryFormat::kTum);
  }

  CliResult Eval(std::vector<std::string> extra) {
    std::vector<std::string> args = {"eval", "traj", "--gt", gt_path_, "--est", est_path_};
    args.insert(args.end(), extra.begin(), extra.end());
    return RunCli(args);
  }

  testing::TempDir dir_;
  Sim3d gt_from_est_;
  std::string gt_path_;
  std::string est_path_;
};

TEST_F(EvalCommandTest, Sim3JsonReportsTheRecoveredSimilarity) {
  const CliResult result = Eval({"--align", "sim3", "--rpe-distance", "2", "--json"});
  ASSERT_EQ(result.code, 0) << result.err;
  const nlohmann::json json = nlohmann::json::parse(result.out);
  for (const char* key : {"rmse", "mean", "median", "std", "min", "max", "pairs"}) {
    ASSERT_TRUE(json["ate"].contains(key)) << key;
  }
  EXPECT_EQ(json["ate"]["pairs"], 50);
  EXPECT_LT(json["ate"]["rmse"].get<double>(), 1e-9);
  EXPECT_NEAR(json["alignment"]["scale"].get<double>(), 2.0, 1e-9);
  EXPECT_EQ(json["alignment"]["mode"], "sim3");
  const std::vector<double> q = json["alignment"]["rotation"].get<std::vector<double>>();
  ASSERT_EQ(q.size(), 4u);
  EXPECT_NEAR(q[1], std::sin(0.25), 1e-9);  // qy
  EXPECT_NEAR(q[3], std::cos(0.25), 1e-9);  // qw
  const std::vector<double> t = json["alignment"]["translation"].get<std::vector<double>>();
  EXPECT_NEAR(t[0], 1.0, 1e-9);
  EXPECT_NEAR(t[1], -2.0, 1e-9);
  EXPECT_NEAR(t[2], 3.0, 1e-9);
  EXPECT_EQ(json["association"]["method"], "timestamp");
  EXPECT_EQ(json["association"]["pairs"], 50);
  EXPECT_EQ(json["gt"]["format"], "tum");
  EXPECT_EQ(json["rpe"]["frames"]["translation_m"]["count"], 49);
  EXPECT_EQ(json["rpe"]["distance"]["delta_m"], 2.0);
  EXPECT_GT(json["path_length_m"].get<double>(), 10.0);
  EXPECT_TRUE(json["ate_percent_of_path"].is_number());
}

TEST_F(EvalCommandTest, HumanOutputIsATable) {
  const CliResult result = Eval({"--align", "se3"});
  ASSERT_EQ(result.code, 0) << result.err;
  EXPECT_TRUE(Contains(result.out, "ATE (m)")) << result.out;
  EXPECT_TRUE(Contains(result.out, "RPE 1 frame (deg)")) << result.out;
  EXPECT_TRUE(Contains(result.out, "rmse")) << result.out;
  EXPECT_TRUE(Contains(result.out, "50 pairs")) << result.out;
}

TEST_F(EvalCommandTest, KittiGroundTruthWithTimesAndForcedFormats) {
  const Trajectory gt = ReadTrajectory(gt_path_);
  const std::string kitti_path = (dir_ / "gt_kitti.txt").string();
  const std::string times_path = (dir_ / "times.txt").string();
  WriteTrajectory(kitti_path, gt, TrajectoryFormat::kKitti);
  std::ostringstream times;
  WriteTimestamps(times, gt);
  testing::WriteFile(times_path, times.str());

  const CliResult timed =
      RunCli({"eval", "traj", "--gt", kitti_path, "--gt-times", times_path, "--est", est_path_,
              "--align", "sim3", "--gt-format", "kitti", "--est-format", "tum", "--json"});
  ASSERT_EQ(timed.code, 0) << timed.err;
  const nlohmann::json json = nlohmann::json::parse(timed.out);
  EXPECT_EQ(json["gt"]["format"], "kitti");
  EXPECT_EQ(json["association"]["method"], "timestamp");
  EXPECT_LT(json["ate"]["rmse"].get<double>(), 1e-9);

  // Without times the poses are matched by index.
  const CliResult untimed =
      RunCli({"eval", "traj", "--gt", kitti_path, "--est", est_path_, "--align", "sim3", "--json"});
  ASSERT_EQ(untimed.code, 0) << untimed.err;
  EXPECT_EQ(nlohmann::json::parse(untimed.out)["association"]["method"], "index");
}

TEST_F(EvalCommandTest, MissingAndMalformedFilesAreOneLineErrors) {
  const std::string missing = (dir_ / "nope.txt").string();
  const CliResult no_file = RunCli({"eval", "traj", "--gt", missing, "--est", est_path_});
  EXPECT_EQ(no_file.code, 1);
  EXPECT_TRUE(Contains(no_file.err, "mcoo eval traj: error: " + missing + ": cannot open file"))
      << no_file.err;

  const std::string bad = (dir_ / "bad.txt").string();
  testing::WriteFile(bad, "# header\n1 0 0 0 0 0 0 1\n2 0 0 0 0 0 1\n");
  const CliResult malformed = RunCli({"eval", "traj", "--gt", gt_path_, "--est", bad});
  EXPECT_EQ(malformed.code, 1);
  EXPECT_TRUE(Contains(malformed.err, bad + ":3: expected 8 numbers, got 7")) << malformed.err;

  const std::string empty = (dir_ / "empty.txt").string();
  testing::WriteFile(empty, "");
  const CliResult nothing = RunCli({"eval", "traj", "--gt", empty, "--est", est_path_});
  EXPECT_EQ(nothing.code, 1);
  EXPECT_TRUE(Contains(nothing.err, empty + ": no poses")) << nothing.err;
}

TEST_F(EvalCommandTest, RejectsNonsenseOptions) {
  struct Case {
    std::vector<std::string> args;
    std::string message;
  };
  const std::vector<Case> cases = {
      {{"--max-dt", "-1"}, "--max-dt: must be a finite number of seconds > 0, got '-1'"},
      {{"--max-dt=0"}, "--max-dt: must be"},
      {{"--max-dt", "nan"}, "--max-dt: must be"},
      {{"--max-dt", "inf"}, "--max-dt: must be"},
      {{"--max-dt", "abc"}, "--max-dt: must be"},
      {{"--rpe-delta", "0"}, "--rpe-delta: must be an integer >= 1, got '0'"},
      {{"--rpe-delta=-3"}, "--rpe-delta: must be an integer >= 1"},
      {{"--rpe-delta", "1.5"}, "--rpe-delta: must be an integer >= 1"},
      {{"--rpe-distance=-2"}, "--rpe-distance: must be a finite number of metres >= 0"},
      {{"--align-first", "2"}, "--align-first: must be 0 (all poses) or an integer >= 3"},
      {{"--align", "affine"}, "--align: unknown alignment 'affine'"},
      {{"--format", "csv"}, "--format: unknown trajectory format 'csv'"},
      {{"--est-format", "xyz"}, "--est-format: unknown trajectory format 'xyz'"},
      {{"--rpe-delta", "50"}, "RPE with a delta of 50 frames needs more than 50"},
      {{"--est-times", "t.txt"}, "times files are for KITTI"},
  };
  for (const Case& c : cases) {
    const CliResult result = Eval(c.args);
    const std::string context = c.args.front() + " -> " + result.err;
    EXPECT_EQ(result.code, 1) << context;
    EXPECT_TRUE(Contains(result.err, c.message)) << context;
    EXPECT_TRUE(Contains(result.err, "mcoo eval traj: error:")) << context;
    EXPECT_TRUE(result.out.empty()) << context;
  }
}

TEST(EvalCommand, RequiresASubcommandAndItsFiles) {
  const CliResult bare = RunCli({"eval"});
  EXPECT_EQ(bare.code, 2);
  EXPECT_TRUE(Contains(bare.err, "mcoo eval: error:")) << bare.err;

  const CliResult no_est = RunCli({"eval", "traj", "--gt", "gt.txt"});
  EXPECT_EQ(no_est.code, 2);
  EXPECT_TRUE(Contains(no_est.err, "--est")) << no_est.err;

  const CliResult help = RunCli({"eval", "--help"});
  EXPECT_EQ(help.code, 0);
  EXPECT_TRUE(Contains(help.out, "traj")) << help.out;

  const CliResult traj_help = RunCli({"eval", "traj", "--help"});
  EXPECT_EQ(traj_help.code, 0);
  for (const char* flag : {"--gt", "--est", "--align", "--max-dt", "--format", "--gt-times",
                           "--rpe-delta", "--rpe-distance", "--json"}) {
    EXPECT_TRUE(Contains(traj_help.out, flag)) << flag;
  }
}

}  // namespace
}  // namespace mcoo::cli
