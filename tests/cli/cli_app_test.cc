#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "cli/app.h"
#include "cli/cli_test_util.h"

namespace mcoo::cli {
namespace {

TEST(CliApp, HelpListsEverySubcommand) {
  const CliResult result = RunCli({"--help"});
  EXPECT_EQ(result.code, 0);
  for (const char* name :
       {"synth", "run", "eval", "info", "log", "export", "merge", "query", "serve", "rig"}) {
    EXPECT_NE(result.out.find(name), std::string::npos) << name;
  }
}

TEST(CliApp, VersionPrintsProjectVersion) {
  const CliResult result = RunCli({"--version"});
  EXPECT_EQ(result.code, 0);
  EXPECT_NE(result.out.find("mcoo 0."), std::string::npos) << result.out;
}

TEST(CliApp, NoSubcommandIsAnError) {
  const CliResult result = RunCli({});
  EXPECT_NE(result.code, 0);
  EXPECT_FALSE(result.err.empty());
}

TEST(CliApp, UnknownSubcommandIsAOneLineError) {
  const CliResult result = RunCli({"frobnicate"});
  EXPECT_NE(result.code, 0);
  EXPECT_NE(result.err.find("error"), std::string::npos) << result.err;
}

TEST(CliApp, SubcommandHelpWorks) {
  for (const char* name :
       {"synth", "run", "eval", "info", "log", "export", "merge", "query", "serve", "rig"}) {
    const CliResult result = RunCli({name, "--help"});
    EXPECT_EQ(result.code, 0) << name << ": " << result.err;
    EXPECT_NE(result.out.find("--json"), std::string::npos) << name;
  }
}

}  // namespace
}  // namespace mcoo::cli
