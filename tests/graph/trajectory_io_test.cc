#include "graph/trajectory/trajectory_io.h"

#include <cmath>
#include <functional>
#include <limits>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

#include "graph/util/error.h"
#include "test_util.h"

namespace mcoo {
namespace {

// Runs `action`, expects an InputError whose message contains `needle`.
void ExpectInputError(const std::function<void()>& action, const std::string& needle) {
  try {
    action();
    ADD_FAILURE() << "expected an InputError containing '" << needle << "'";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find(needle), std::string::npos)
        << "message: " << error.what() << "\nexpected to contain: " << needle;
  }
}

Trajectory Parse(const std::string& content, TrajectoryFormat format,
                 const std::string& source = "poses.txt") {
  return ParseTrajectory(content, format, source);
}

// A trajectory with varied rotations and positions and irregular times.
Trajectory MakeTrajectory(size_t count) {
  Trajectory trajectory;
  trajectory.source = "memory";
  for (size_t i = 0; i < count; ++i) {
    const double s = static_cast<double>(i);
    StampedPose pose;
    pose.timestamp_ns = 1403636579763555584 + static_cast<TimestampNs>(i) * 50'000'017;
    pose.world_from_body = Rigid3d(
        Eigen::Quaterniond(Eigen::AngleAxisd(0.3 * s, Eigen::Vector3d(1, 2, 3).normalized())),
        Eigen::Vector3d(std::sin(0.7 * s) * 3.1, 0.1 * s * s, -std::cos(0.2 * s) / 3.0));
    trajectory.poses.push_back(pose);
  }
  return trajectory;
}

void ExpectSamePoses(const Trajectory& a, const Trajectory& b, double tolerance) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a.poses[i].timestamp_ns, b.poses[i].timestamp_ns) << i;
    EXPECT_LE(
        (a.poses[i].world_from_body.translation - b.poses[i].world_from_body.translation).norm(),
        tolerance)
        << i;
    EXPECT_LE(
        a.poses[i].world_from_body.rotation.angularDistance(b.poses[i].world_from_body.rotation),
        tolerance)
        << i;
  }
}

TEST(ParseSecondsToNs, IsExactForNanosecondTimes) {
  EXPECT_EQ(ParseSecondsToNs("1403636579.763555584"), TimestampNs{1403636579763555584});
  // A double cannot tell these apart; nanoseconds can.
  EXPECT_EQ(*ParseSecondsToNs("1403636579.763555585") - *ParseSecondsToNs("1403636579.763555584"),
            1);
  EXPECT_EQ(ParseSecondsToNs("1.038752e-01"), TimestampNs{103875200});
  EXPECT_EQ(ParseSecondsToNs("1.6533760e+01"), TimestampNs{16533760000});
  EXPECT_EQ(ParseSecondsToNs("0"), TimestampNs{0});
  EXPECT_EQ(ParseSecondsToNs("0.000000e+00"), TimestampNs{0});
  EXPECT_EQ(ParseSecondsToNs(" 12 "), TimestampNs{12'000'000'000});
  EXPECT_EQ(ParseSecondsToNs("-1.5"), TimestampNs{-1'500'000'000});
  EXPECT_EQ(ParseSecondsToNs("+.5"), TimestampNs{500'000'000});
  EXPECT_EQ(ParseSecondsToNs("7."), TimestampNs{7'000'000'000});
  EXPECT_EQ(ParseSecondsToNs("1403636579763555584e-9"), TimestampNs{1403636579763555584});
  EXPECT_EQ(ParseSecondsToNs("9223372036.854775807"), std::numeric_limits<TimestampNs>::max());
}

TEST(ParseSecondsToNs, RoundsPastTheNinthDecimal) {
  EXPECT_EQ(ParseSecondsToNs("1.0000000004"), TimestampNs{1'000'000'000});
  EXPECT_EQ(ParseSecondsToNs("1.0000000005"), TimestampNs{1'000'000'001});
  EXPECT_EQ(ParseSecondsToNs("5e-10"), TimestampNs{1});
  EXPECT_EQ(ParseSecondsToNs("4e-10"), TimestampNs{0});
  EXPECT_EQ(ParseSecondsToNs("1e-30"), TimestampNs{0});
  EXPECT_EQ(ParseSecondsToNs("-1.0000000005"), TimestampNs{-1'000'000'001});
}

TEST(ParseSecondsToNs, RejectsGarbageAndOverflow) {
  for (const char* text : {"", " ", "abc", "1.2.3", "1e", "1e+", "--1", "nan", "inf", "1,5", "0x10",
                           "1 2", "9223372036.854775808", "1e20", "1e99999999"}) {
    EXPECT_FALSE(ParseSecondsToNs(text).has_value()) << text;
  }
}

TEST(FormatNsAsSeconds, WritesNineDecimalsAndRoundTrips) {
  EXPECT_EQ(FormatNsAsSeconds(1403636579763555584), "1403636579.763555584");
  EXPECT_EQ(FormatNsAsSeconds(0), "0.000000000");
  EXPECT_EQ(FormatNsAsSeconds(-1'500'000'000), "-1.500000000");
  EXPECT_EQ(FormatNsAsSeconds(-5), "-0.000000005");
  for (TimestampNs ns :
       {TimestampNs{1}, TimestampNs{-999999999}, TimestampNs{123456789012345},
        std::numeric_limits<TimestampNs>::max(), std::numeric_limits<TimestampNs>::min() + 1}) {
    EXPECT_EQ(ParseSecondsToNs(FormatNsAsSeconds(ns)), ns) << ns;
  }
}

TEST(TrajectoryFormat, NamesParseBack) {
  for (TrajectoryFormat format : {TrajectoryFormat::kAuto, TrajectoryFormat::kTum,
                                  TrajectoryFormat::kKitti, TrajectoryFormat::kEuroc}) {
    EXPECT_EQ(ParseTrajectoryFormat(TrajectoryFormatName(format), "--format"), format);
  }
  EXPECT_EQ(ParseTrajectoryFormat("TUM", "--format"), TrajectoryFormat::kTum);
  ExpectInputError([] { ParseTrajectoryFormat("csv", "--format"); },
                   "--format: unknown trajectory format 'csv'");
}

TEST(DetectTrajectoryFormat, UsesFieldCountsSeparatorsAndTimeSize) {
  EXPECT_EQ(DetectTrajectoryFormat("# tum\n\n1.0 0 0 0 0 0 0 1\n", "a"), TrajectoryFormat::kTum);
  EXPECT_EQ(DetectTrajectoryFormat("1.0,0,0,0,0,0,0,1\n", "a"), TrajectoryFormat::kTum);
  EXPECT_EQ(DetectTrajectoryFormat("1 0 0 0 0 1 0 0 0 0 1 0\n", "a"), TrajectoryFormat::kKitti);
  EXPECT_EQ(DetectTrajectoryFormat("1403636579763555584,0,0,0,1,0,0,0\n", "a"),
            TrajectoryFormat::kEuroc);
  EXPECT_EQ(DetectTrajectoryFormat(
                "#timestamp [ns], p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w []\n"
                "1,0,0,0,1,0,0,0\n",
                "a"),
            TrajectoryFormat::kEuroc);
  EXPECT_EQ(DetectTrajectoryFormat("1,0,0,0,1,0,0,0,0,0,0,0,0,0,0,0,0\n", "a"),
            TrajectoryFormat::kEuroc);
  EXPECT_EQ(DetectTrajectoryFormat("timestamp,x,y,z,qw,qx,qy,qz\n1,0,0,0,1,0,0,0\n", "a"),
            TrajectoryFormat::kEuroc);
  // Whitespace-separated with nanosecond times: TUM layout with ns stamps.
  EXPECT_EQ(DetectTrajectoryFormat("1403636579763555584 0 0 0 0 0 0 1\n", "a"),
            TrajectoryFormat::kTum);
  ExpectInputError([] { DetectTrajectoryFormat("# only\n\n", "empty.txt"); },
                   "empty.txt: no poses");
  ExpectInputError([] { DetectTrajectoryFormat("\n1 2 3 4 5\n", "odd.txt"); },
                   "odd.txt:2: cannot detect the trajectory format from a line with 5 fields");
}

TEST(ParseTrajectory, ReadsTumWithCommentsBlankLinesCommasAndCrlf) {
  const double half = std::sqrt(0.5);
  std::ostringstream text;
  text << "# timestamp tx ty tz qx qy qz qw\r\n\r\n"
       << "1305031102.175304 1 2 3 0 0 " << half << " " << half << "\r\n"
       << "   \n"
       << "1305031102.211214, 4, 5, 6, 0, 0, 0, 1\n"
       << "1305031102.243211\t7\t8\t9\t0\t0\t0\t-1";
  const Trajectory trajectory = Parse(text.str(), TrajectoryFormat::kTum);
  ASSERT_EQ(trajectory.size(), 3u);
  EXPECT_TRUE(trajectory.has_timestamps);
  EXPECT_EQ(trajectory.format, TrajectoryFormat::kTum);
  EXPECT_EQ(trajectory.poses[0].timestamp_ns, 1305031102175304000);
  EXPECT_EQ(trajectory.poses[1].timestamp_ns, 1305031102211214000);
  EXPECT_EQ(trajectory.poses[0].world_from_body.translation, Eigen::Vector3d(1, 2, 3));
  // qx qy qz qw order: a 90 degree turn about z.
  const Eigen::Vector3d turned =
      trajectory.poses[0].world_from_body.rotation * Eigen::Vector3d::UnitX();
  EXPECT_NEAR((turned - Eigen::Vector3d::UnitY()).norm(), 0.0, 1e-12);
  EXPECT_EQ(trajectory.poses[2].world_from_body.translation, Eigen::Vector3d(7, 8, 9));
}

TEST(ParseTrajectory, ReadsTumWithNanosecondTimes) {
  const Trajectory trajectory =
      Parse("1403636579763555584 0 0 0 0 0 0 1\n1403636579813555584 1 0 0 0 0 0 1\n",
            TrajectoryFormat::kTum);
  ASSERT_EQ(trajectory.size(), 2u);
  EXPECT_EQ(trajectory.poses[1].timestamp_ns, 1403636579813555584);
  ExpectInputError(
      [] {
        Parse("1403636579763555584 0 0 0 0 0 0 1\n1403636579.8 1 0 0 0 0 0 1\n",
              TrajectoryFormat::kTum);
      },
      "poses.txt:2: timestamp '1403636579.8' is not an integer number of nanoseconds");
}

TEST(ParseTrajectory, ReadsEurocWithQuaternionWFirst) {
  const double half = std::sqrt(0.5);
  std::ostringstream text;
  text << "#timestamp [ns], p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], "
          "q_RS_y [], q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], "
          "b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], b_w_RS_S_z [rad s^-1], "
          "b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]\n"
       << "1403636579763555584,4.688319,-1.786938,0.783338," << half << ",0,0," << half
       << ",-0.027876,0.033207,0.800006,-0.003172,0.021267,0.078502,-0.025266,0.136696,"
          "0.075593\n"
       << "1403636579768555520,4.688177,-1.786770,0.787350,1,0,0,0,0,0,0,0,0,0,0,0,0\n";
  const Trajectory trajectory = Parse(text.str(), TrajectoryFormat::kEuroc, "data.csv");
  ASSERT_EQ(trajectory.size(), 2u);
  EXPECT_EQ(trajectory.poses[0].timestamp_ns, 1403636579763555584);
  EXPECT_EQ(trajectory.poses[1].timestamp_ns, 1403636579768555520);
  EXPECT_NEAR((trajectory.poses[0].world_from_body.translation -
               Eigen::Vector3d(4.688319, -1.786938, 0.783338))
                  .norm(),
              0.0, 1e-15);
  const Eigen::Quaterniond& q = trajectory.poses[0].world_from_body.rotation;
  EXPECT_NEAR(q.w(), half, 1e-12);
  EXPECT_NEAR(q.z(), half, 1e-12);
  EXPECT_NEAR(q.x(), 0.0, 1e-12);
  // A header without '#' is skipped too.
  EXPECT_EQ(Parse("timestamp,x,y,z,qw,qx,qy,qz\n5,0,0,0,1,0,0,0\n", TrajectoryFormat::kEuroc)
                .poses.front()
                .timestamp_ns,
            5);
  ExpectInputError([] { Parse("1.5,0,0,0,1,0,0,0\n", TrajectoryFormat::kEuroc, "gt.csv"); },
                   "gt.csv:1: timestamp '1.5' is not an integer number of nanoseconds");
}

TEST(ParseTrajectory, ReadsKittiMatricesWithoutTimestamps) {
  const Trajectory trajectory =
      Parse("1 0 0 1.5 0 1 0 -2 0 0 1 3\n0 -1 0 0 1 0 0 0 0 0 1 10\n", TrajectoryFormat::kKitti);
  ASSERT_EQ(trajectory.size(), 2u);
  EXPECT_FALSE(trajectory.has_timestamps);
  EXPECT_EQ(trajectory.poses[0].world_from_body.translation, Eigen::Vector3d(1.5, -2, 3));
  EXPECT_EQ(trajectory.poses[1].timestamp_ns, kNanosecondsPerSecond);
  const Eigen::Vector3d mapped = trajectory.poses[1].world_from_body * Eigen::Vector3d(1, 0, 0);
  EXPECT_NEAR((mapped - Eigen::Vector3d(0, 1, 10)).norm(), 0.0, 1e-12);
}

TEST(ParseTrajectory, RejectsMalformedLinesNamingFileAndLine) {
  ExpectInputError(
      [] { Parse("1 0 0 0 0 1 0 0 0 0 1 0\n\n1 0 0 0 0 1 0 0 0 0 1\n", TrajectoryFormat::kKitti); },
      "poses.txt:3: expected 12 numbers, got 11");
  ExpectInputError([] { Parse("1 2 3 0 0 0 1\n", TrajectoryFormat::kTum, "est.txt"); },
                   "est.txt:1: expected 8 numbers, got 7");
  ExpectInputError([] { Parse("1 2 3 nan 0 0 0 1\n", TrajectoryFormat::kTum); },
                   "poses.txt:1: field 4 ('nan') is not finite");
  ExpectInputError([] { Parse("1 2 3 inf 0 0 0 1\n", TrajectoryFormat::kTum); },
                   "poses.txt:1: field 4 ('inf') is not finite");
  ExpectInputError([] { Parse("1 2 x 4 0 0 0 1\n", TrajectoryFormat::kTum); },
                   "poses.txt:1: field 3 ('x') is not a number");
  ExpectInputError([] { Parse("abc 2 3 4 0 0 0 1\n", TrajectoryFormat::kTum); },
                   "poses.txt:1: timestamp 'abc' is not a number");
  ExpectInputError([] { Parse("1,2,,4,0,0,0,1\n", TrajectoryFormat::kTum); },
                   "poses.txt:1: field 3 is empty");
  ExpectInputError([] { Parse("# c\n1 2 3 4 0 0 0 0\n", TrajectoryFormat::kTum); },
                   "poses.txt:2: quaternion norm 0 is not close to 1");
  ExpectInputError([] { Parse("1 2 3 4 1 1 0 0\n", TrajectoryFormat::kTum); },
                   "poses.txt:1: quaternion norm 1.41421");
  ExpectInputError(
      [] { Parse("1 0 0 0 0 1 0 0 0 0 1 0\n2 0 0 0 0 1 0 0 0 0 1 0\n", TrajectoryFormat::kKitti); },
      "poses.txt:2: rotation block is not orthonormal");
  ExpectInputError([] { Parse("-1 0 0 0 0 1 0 0 0 0 1 0\n", TrajectoryFormat::kKitti); },
                   "poses.txt:1: rotation block has determinant -1");
  ExpectInputError([] { Parse("# nothing\n\n", TrajectoryFormat::kTum); }, "poses.txt: no poses");
  ExpectInputError([] { Parse("", TrajectoryFormat::kKitti); }, "poses.txt: no poses");
  ExpectInputError(
      [] { Parse("2 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n", TrajectoryFormat::kTum); },
      "poses.txt:2: timestamp 1.000000000 s is not after the previous one (2.000000000 s at "
      "line 1)");
  ExpectInputError([] { Parse("1 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n", TrajectoryFormat::kTum); },
                   "timestamps must strictly increase");
}

TEST(ParseTrajectory, AcceptsSlightlyUnnormalizedQuaternions) {
  const Trajectory trajectory = Parse("1 0 0 0 0 0 0 1.004\n", TrajectoryFormat::kTum);
  EXPECT_NEAR(trajectory.poses[0].world_from_body.rotation.norm(), 1.0, 1e-15);
}

TEST(ParseTimestamps, ReadsSecondsAndChecksThem) {
  const std::vector<TimestampNs> times =
      ParseTimestamps("0.000000e+00\n1.038752e-01\n# x\n\n2.078941e-01\n", "times.txt");
  EXPECT_EQ(times, (std::vector<TimestampNs>{0, 103875200, 207894100}));
  ExpectInputError([] { ParseTimestamps("1\n0.5\n", "times.txt"); }, "times.txt:2: timestamp");
  ExpectInputError([] { ParseTimestamps("1 2\n", "times.txt"); },
                   "times.txt:1: expected one time in seconds, got 2 fields");
  ExpectInputError([] { ParseTimestamps("\n", "times.txt"); }, "times.txt: no times");
}

TEST(AttachTimestamps, RequiresOneTimePerPose) {
  Trajectory trajectory =
      Parse("1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 1 0 1 0 0 0 0 1 0\n", TrajectoryFormat::kKitti);
  ExpectInputError(
      [&] {
        AttachTimestamps({1, 2, 3}, "times.txt", &trajectory);
      },
      "times.txt: has 3 times but poses.txt has 2 poses");
  AttachTimestamps({10, 20}, "times.txt", &trajectory);
  EXPECT_TRUE(trajectory.has_timestamps);
  EXPECT_EQ(trajectory.poses[1].timestamp_ns, 20);
}

TEST(TrajectoryIo, TumRoundTripIsExact) {
  const Trajectory original = MakeTrajectory(40);
  std::ostringstream text;
  WriteTum(text, original);
  EXPECT_EQ(DetectTrajectoryFormat(text.str(), "x"), TrajectoryFormat::kTum);
  const Trajectory read = Parse(text.str(), TrajectoryFormat::kTum);
  ExpectSamePoses(original, read, 1e-15);
  for (size_t i = 0; i < read.size(); ++i) {
    EXPECT_EQ(read.poses[i].world_from_body.translation,
              original.poses[i].world_from_body.translation);
  }
}

TEST(TrajectoryIo, EurocRoundTripIsExact) {
  const Trajectory original = MakeTrajectory(25);
  std::ostringstream text;
  WriteEuroc(text, original);
  EXPECT_EQ(DetectTrajectoryFormat(text.str(), "x"), TrajectoryFormat::kEuroc);
  ExpectSamePoses(original, Parse(text.str(), TrajectoryFormat::kEuroc), 1e-15);
}

TEST(TrajectoryIo, KittiRoundTripWithTimesFile) {
  testing::TempDir dir;
  const Trajectory original = MakeTrajectory(30);
  const std::string poses_path = (dir / "poses.txt").string();
  const std::string times_path = (dir / "times.txt").string();
  WriteTrajectory(poses_path, original, TrajectoryFormat::kKitti);
  std::ostringstream times;
  WriteTimestamps(times, original);
  testing::WriteFile(times_path, times.str());

  TrajectoryReadOptions options;
  options.times_path = times_path;
  const Trajectory read = ReadTrajectory(poses_path, options);
  EXPECT_EQ(read.format, TrajectoryFormat::kKitti);
  EXPECT_TRUE(read.has_timestamps);
  EXPECT_EQ(read.source, poses_path);
  ExpectSamePoses(original, read, 1e-12);

  const Trajectory without_times = ReadTrajectory(poses_path);
  EXPECT_FALSE(without_times.has_timestamps);
}

TEST(ReadTrajectory, ErrorsNameTheFile) {
  testing::TempDir dir;
  const std::string missing = (dir / "missing.txt").string();
  ExpectInputError([&] { ReadTrajectory(missing); }, missing + ": cannot open file");
  ExpectInputError([&] { ReadTrajectory(dir.path().string()); }, "is a directory");

  const std::string bad = (dir / "poses.txt").string();
  testing::WriteFile(bad, "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1\n");
  ExpectInputError([&] { ReadTrajectory(bad); }, bad + ":2: expected 12 numbers, got 11");

  const std::string tum = (dir / "tum.txt").string();
  testing::WriteFile(tum, "1 0 0 0 0 0 0 1\n");
  TrajectoryReadOptions options;
  options.times_path = (dir / "times.txt").string();
  ExpectInputError([&] { ReadTrajectory(tum, options); }, "times files are for KITTI");

  TrajectoryReadOptions forced;
  forced.format = TrajectoryFormat::kKitti;
  ExpectInputError([&] { ReadTrajectory(tum, forced); }, tum + ":1: expected 12 numbers, got 8");

  TrajectoryReadOptions bad_options;
  bad_options.quaternion_norm_tolerance = -1;
  ExpectInputError([&] { ReadTrajectory(tum, bad_options); }, "quaternion_norm_tolerance");
}

}  // namespace
}  // namespace mcoo
