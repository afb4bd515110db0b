#include <algorithm>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "cli/app.h"
#include "cli/cli_test_util.h"
#include "test_util.h"

namespace mcoo::cli {
namespace {

namespace fs = std::filesystem;
using ::mcoo::testing::TempDir;
using ::mcoo::testing::WriteFile;
using nlohmann::json;

std::vector<std::string> Small(const fs::path& out) {
  return {"synth", "--out", out.string(), "--frames", "3", "--width", "80", "--height", "60"};
}

TEST(SynthCommandTest, WritesASequenceAndReportsJson) {
  TempDir dir;
  std::vector<std::string> args = Small(dir / "seq");
  args.push_back("--json");
  const CliResult result = RunCli(args);
  ASSERT_EQ(result.code, 0) << result.err;
  const json summary = json::parse(result.out);
  EXPECT_EQ(summary["frames"], 3);
  EXPECT_EQ(summary["cameras"], 4);
  EXPECT_EQ(summary["width"], 80);
  EXPECT_GT(summary["objects"].get<int>(), 100);
  EXPECT_GE(summary["object_classes"].get<int>(), 12);
  EXPECT_GT(summary["path_length_m"].get<double>(), 1.0);
  EXPECT_TRUE(summary.contains("loop_count"));
  EXPECT_GE(summary["seconds"].get<double>(), 0.0);
  for (const char* name : {"rig.yaml", "frames.csv", "groundtruth.tum", "objects_gt.json",
                           "roads.json", "perception/000002.json", "images/right/000002.png"}) {
    EXPECT_TRUE(fs::exists(dir / "seq" / name)) << name;
  }
  // Not a terminal: no progress bar on stderr.
  EXPECT_EQ(result.err, "");
}

TEST(SynthCommandTest, ProgressBarOnATerminal) {
  TempDir dir;
  std::ostringstream out;
  std::ostringstream err;
  const int code = RunMcoo(Small(dir / "seq"), out, err, /*stderr_is_terminal=*/true);
  ASSERT_EQ(code, 0) << err.str();
  EXPECT_NE(err.str().find("synth ["), std::string::npos) << err.str();
  EXPECT_NE(err.str().find("3/3"), std::string::npos) << err.str();
  EXPECT_EQ(out.str().find('\r'), std::string::npos);  // the bar stays on stderr
}

TEST(SynthCommandTest, HumanSummaryAndOptions) {
  TempDir dir;
  std::vector<std::string> args = Small(dir / "seq");
  for (const char* extra : {"--rig", "stereo", "--model", "eucm", "--perfect", "--speed", "6",
                            "--seed", "3", "--format", "jpg", "--motion-blur"}) {
    args.push_back(extra);
  }
  const CliResult result = RunCli(args);
  ASSERT_EQ(result.code, 0) << result.err;
  EXPECT_NE(result.out.find("3 frames x 2 cameras"), std::string::npos) << result.out;
  EXPECT_NE(result.out.find("stereo"), std::string::npos);
  EXPECT_NE(result.out.find("missed 0.0%"), std::string::npos) << result.out;
  EXPECT_TRUE(fs::exists(dir / "seq" / "images" / "left" / "000000.jpg"));
}

TEST(SynthCommandTest, ErrorsFile) {
  TempDir dir;
  WriteFile(dir / "errors.yaml", "miss_rate: 1.0\n");
  std::vector<std::string> args = Small(dir / "seq");
  args.insert(args.end(), {"--errors", (dir / "errors.yaml").string(), "--json"});
  CliResult result = RunCli(args);
  ASSERT_EQ(result.code, 0) << result.err;
  const json summary = json::parse(result.out);
  EXPECT_EQ(summary["perception"]["detections"], 0);  // everything missed, nothing else wrong
  EXPECT_GT(summary["perception"]["missed"].get<int>(), 0);

  WriteFile(dir / "bad.json", R"({"miss": 0.1})");
  args = Small(dir / "seq2");
  args.insert(args.end(), {"--errors", (dir / "bad.json").string()});
  result = RunCli(args);
  EXPECT_EQ(result.code, 1);
  EXPECT_NE(result.err.find("bad.json: miss: unknown"), std::string::npos) << result.err;
  EXPECT_EQ(std::count(result.err.begin(), result.err.end(), '\n'), 1) << result.err;
}

TEST(SynthCommandTest, BadOptionsNameTheOption) {
  TempDir dir;
  auto expect_error = [&](std::vector<std::string> extra, const std::string& needle) {
    std::vector<std::string> args = Small(dir / "seq");
    args.insert(args.end(), extra.begin(), extra.end());
    const CliResult result = RunCli(args);
    EXPECT_NE(result.code, 0) << needle;
    EXPECT_NE(result.err.find(needle), std::string::npos) << result.err;
  };
  expect_error({"--rig", "octopus"}, "--rig");
  expect_error({"--model", "fisheye"}, "--model");
  expect_error({"--frames", "0"}, "--frames");
  expect_error({"--width", "4"}, "--width");
  expect_error({"--speed", "90"}, "--speed");
  expect_error({"--errors", (dir / "nope.yaml").string()}, "--errors");
  WriteFile(dir / "e.yaml", "miss_rate: 0.1\n");
  expect_error({"--perfect", "--errors", (dir / "e.yaml").string()}, "--perfect");
  expect_error({"--detection-embeddings", "--no-perception"}, "--detection-embeddings");
  expect_error({"--detection-embeddings", "--no-images"}, "--detection-embeddings");
  expect_error({"--detection-embeddings", "--embedding-dim", "0"}, "--embedding-dim");

  // Missing --out.
  const CliResult missing = RunCli({"synth", "--frames", "2"});
  EXPECT_NE(missing.code, 0);
  EXPECT_NE(missing.err.find("--out"), std::string::npos) << missing.err;
}

TEST(SynthCommandTest, RefusesANonSequenceFolder) {
  TempDir dir;
  WriteFile(dir / "photos" / "cat.jpg", "meow");
  const CliResult result = RunCli(Small(dir / "photos"));
  EXPECT_EQ(result.code, 1);
  EXPECT_NE(result.err.find("refusing to overwrite"), std::string::npos) << result.err;
  EXPECT_TRUE(fs::exists(dir / "photos" / "cat.jpg"));
}

}  // namespace
}  // namespace mcoo::cli
