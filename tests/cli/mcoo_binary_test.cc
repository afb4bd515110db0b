// Runs the real `mcoo` executable as a user would, checking exit codes and
// that stdout/stderr are kept apart.
#include <sys/wait.h>

#include <cstdio>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "test_util.h"

namespace mcoo {
namespace {

struct Process {
  int exit_code = -1;
  std::string out;
  std::string err;
};

Process RunBinary(const std::string& arguments) {
  testing::TempDir dir;
  const std::string command = "'" + testing::McooBinary().string() + "' " + arguments + " >'" +
                              (dir / "out").string() + "' 2>'" + (dir / "err").string() + "'";
  const int status = std::system(command.c_str());
  Process process;
  process.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  process.out = testing::ReadFile(dir / "out");
  process.err = testing::ReadFile(dir / "err");
  return process;
}

TEST(McooBinary, HelpAndVersion) {
  Process help = RunBinary("--help");
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_NE(help.out.find("rig"), std::string::npos);
  Process version = RunBinary("--version");
  EXPECT_EQ(version.exit_code, 0);
  EXPECT_EQ(version.out.rfind("mcoo ", 0), 0u) << version.out;
}

TEST(McooBinary, ErrorsGoToStderrAsOneLine) {
  Process missing = RunBinary("rig check --rig /nonexistent/rig.yaml --json");
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_TRUE(missing.out.empty()) << missing.out;
  EXPECT_NE(missing.err.find("/nonexistent/rig.yaml"), std::string::npos) << missing.err;
  EXPECT_EQ(std::count(missing.err.begin(), missing.err.end(), '\n'), 1) << missing.err;

  Process usage = RunBinary("rig check");
  EXPECT_EQ(usage.exit_code, 2);
  EXPECT_NE(usage.err.find("--rig"), std::string::npos) << usage.err;

  Process planned = RunBinary("merge --map maps/x");
  EXPECT_EQ(planned.exit_code, 3);
  EXPECT_NE(planned.err.find("not implemented"), std::string::npos) << planned.err;
}

TEST(McooBinary, PresetThenCheckEndToEnd) {
  testing::TempDir dir;
  const std::string rig = (dir / "rig.yaml").string();
  Process preset = RunBinary("rig preset surround6 --model kb --out '" + rig + "' --json");
  ASSERT_EQ(preset.exit_code, 0) << preset.err;
  EXPECT_EQ(nlohmann::json::parse(preset.out)["cameras"], 6);
  Process check = RunBinary("rig check --rig '" + rig + "' --json");
  ASSERT_EQ(check.exit_code, 0) << check.err;
  const nlohmann::json report = nlohmann::json::parse(check.out);
  EXPECT_EQ(report["cameras"].size(), 6u);
  EXPECT_EQ(report["cameras"][0]["model"], "pinhole-equidistant");
  EXPECT_TRUE(report["has_metric_pair"].get<bool>());
}

}  // namespace
}  // namespace mcoo
