// `mcoo info`, `mcoo log` and `mcoo export` on maps written through the
// MapStore API, including their error messages and exit codes.

#include <sys/wait.h>

#include <algorithm>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "cli/app.h"
#include "cli/cli_test_util.h"
#include "graph/scene/example_scene.h"
#include "graph/store/map_store.h"
#include "graph/trajectory/trajectory_io.h"
#include "test_util.h"

namespace mcoo::cli {
namespace {

bool Contains(const std::string& text, const std::string& needle) {
  return text.find(needle) != std::string::npos;
}

class MapCommandsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    map_ = (dir_ / "map").string();
    ExampleSceneOptions options;
    options.sessions = 2;
    options.keyframes_per_session = 10;
    v1_ = MakeExampleScene(options);
    v2_ = v1_;
    v2_.RemoveNode(v2_.NodesOfType(NodeType::kObject).front());
    MapStoreOptions store_options = MapStore::WriteOptions();
    store_options.sync = false;
    auto store = MapStore::Create(map_, store_options);
    store->Commit(v1_, {"synth", "session-1", 1'700'000'000'000'000'000, "ground truth"});
    store->Commit(v2_, {"edit", "", 1'700'000'100'000'000'000, "drop an object"});
  }

  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

  testing::TempDir dir_;
  std::string map_;
  SceneGraph v1_;
  SceneGraph v2_;
};

TEST_F(MapCommandsTest, InfoDescribesTheLatestVersion) {
  const CliResult result = RunCli({"info", "--map", map_});
  ASSERT_EQ(result.code, 0) << result.err;
  EXPECT_TRUE(Contains(result.out, "version     2 of 2")) << result.out;
  EXPECT_TRUE(Contains(result.out, "example-clip (16-d)")) << result.out;
  EXPECT_TRUE(Contains(result.out, "nodes       " + std::to_string(v2_.num_nodes())));
  for (const char* text : {"root", "road", "object", "point", "session-1", "session-2", "bounds",
                           "map points  600", "hierarchy"}) {
    EXPECT_TRUE(Contains(result.out, text)) << text << "\n" << result.out;
  }
  EXPECT_TRUE(result.err.empty()) << result.err;
}

TEST_F(MapCommandsTest, InfoJsonAtAnOlderVersion) {
  const CliResult result = RunCli({"info", "--map", map_, "--version", "1", "--json"});
  ASSERT_EQ(result.code, 0) << result.err;
  const nlohmann::json json = nlohmann::json::parse(result.out);
  EXPECT_EQ(json["version"]["version"], 1);
  EXPECT_EQ(json["version"]["command"], "synth");
  EXPECT_EQ(json["latest_version"], 2);
  EXPECT_EQ(json["node_count"], v1_.num_nodes());
  EXPECT_EQ(json["edge_count"], v1_.num_edges());
  EXPECT_EQ(json["node_types"]["object"], v1_.CountOfType(NodeType::kObject));
  EXPECT_EQ(json["layers"]["road"]["types"]["intersection"],
            v1_.CountOfType(NodeType::kIntersection));
  EXPECT_EQ(json["sessions"].size(), 2u);
  EXPECT_EQ(json["embedding_model"]["name"], "example-clip");
  EXPECT_EQ(json["bounds"]["min"].size(), 3u);
  // The core extent lies within the whole one.
  ASSERT_EQ(json["core_bounds"]["min"].size(), 3u);
  for (int axis = 0; axis < 3; ++axis) {
    EXPECT_GE(json["core_bounds"]["min"][axis].get<double>(),
              json["bounds"]["min"][axis].get<double>());
    EXPECT_LE(json["core_bounds"]["max"][axis].get<double>(),
              json["bounds"]["max"][axis].get<double>());
  }
  EXPECT_GT(json["size_bytes"].get<uint64_t>(), 0u);
  const CliResult latest = RunCli({"info", "--map", map_, "--json"});
  EXPECT_EQ(nlohmann::json::parse(latest.out)["node_types"]["object"],
            v2_.CountOfType(NodeType::kObject));
}

TEST_F(MapCommandsTest, BadMapsAndVersionsAreOneLineErrors) {
  const auto expect_error = [](const std::vector<std::string>& args, const std::string& needle) {
    const CliResult result = RunCli(args);
    EXPECT_EQ(result.code, 1) << result.out;
    EXPECT_TRUE(Contains(result.err, needle)) << result.err;
    EXPECT_EQ(std::count(result.err.begin(), result.err.end(), '\n'), 1) << result.err;
    EXPECT_TRUE(result.out.empty()) << result.out;
  };
  const std::string missing = Path("missing");
  expect_error({"info", "--map", missing}, missing + ": no such map directory");
  std::filesystem::create_directories(Path("empty"));
  expect_error({"log", "--map", Path("empty")}, "not an mcoo map");
  testing::WriteFile(Path("junk/readme.txt"), "hi");
  expect_error({"export", "--map", Path("junk"), "--format", "json", "--out", Path("x.json")},
               "not an mcoo map");
  expect_error({"info", "--map", map_, "--version", "0"}, "no version 0");
  expect_error({"info", "--map", map_, "--version", "3"}, "versions are 1 to 2");
  expect_error({"info", "--map", map_, "--version", "latest"}, "'latest'");
  expect_error(
      {"export", "--map", map_, "--format", "json", "--out", Path("x.json"), "--version", "-1"},
      "no version -1");
  expect_error({"info", "--map", map_, "--version", "1.5"}, "--version");
  EXPECT_EQ(RunCli({"info"}).code, 2);  // --map is required
  EXPECT_EQ(RunCli({"export", "--map", map_}).code, 2);
}

TEST_F(MapCommandsTest, LogListsEveryVersion) {
  const CliResult human = RunCli({"log", "--map", map_});
  ASSERT_EQ(human.code, 0) << human.err;
  EXPECT_TRUE(Contains(human.out, "synth")) << human.out;
  EXPECT_TRUE(Contains(human.out, "drop an object")) << human.out;
  EXPECT_TRUE(Contains(human.out, "2023-11-14T22:13:20Z")) << human.out;
  EXPECT_EQ(std::count(human.out.begin(), human.out.end(), '\n'), 3) << human.out;

  const CliResult json = RunCli({"log", "--map", map_, "--json"});
  ASSERT_EQ(json.code, 0) << json.err;
  const nlohmann::json log = nlohmann::json::parse(json.out);
  ASSERT_EQ(log["versions"].size(), 2u);
  EXPECT_EQ(log["versions"][0]["version"], 1);
  EXPECT_EQ(log["versions"][0]["session"], "session-1");
  EXPECT_EQ(log["versions"][0]["node_count"], v1_.num_nodes());
  EXPECT_EQ(log["versions"][1]["command"], "edit");
  EXPECT_EQ(log["versions"][1]["nodes_removed"], 1);
  EXPECT_EQ(log["versions"][1]["edge_count"], v2_.num_edges());
}

TEST_F(MapCommandsTest, EmptyMaps) {
  const std::string empty = Path("new-map");
  MapStore::Create(empty).reset();
  const CliResult info = RunCli({"info", "--map", empty});
  EXPECT_EQ(info.code, 0) << info.err;
  EXPECT_TRUE(Contains(info.out, "nothing committed")) << info.out;
  const CliResult log = RunCli({"log", "--map", empty, "--json"});
  EXPECT_EQ(nlohmann::json::parse(log.out)["versions"].size(), 0u);
  const CliResult exported =
      RunCli({"export", "--map", empty, "--format", "json", "--out", Path("e.json")});
  EXPECT_EQ(exported.code, 1);
  EXPECT_TRUE(Contains(exported.err, "empty")) << exported.err;
  EXPECT_EQ(RunCli({"info", "--map", empty, "--version", "1"}).code, 1);
}

TEST_F(MapCommandsTest, ExportEveryFormat) {
  struct Case {
    std::string format;
    std::string file;
    std::vector<std::string> extra;
  };
  const std::vector<Case> cases = {
      {"ply", "map.ply", {"--ellipsoids"}},
      {"glb", "map.glb", {}},
      {"octomap", "map.bt", {"--resolution", "0.2"}},
      {"octomap", "map.ot", {"--max-range", "30"}},
      {"tum", "traj.tum", {"--session", "session-1"}},
      {"kitti", "traj.kitti", {"--session", "session-2", "--times", Path("times.txt")}},
      {"json", "graph.json", {"--layer", "road,object"}},
  };
  for (const Case& c : cases) {
    std::vector<std::string> args = {"export", "--map", map_,         "--format",
                                     c.format, "--out", Path(c.file), "--json"};
    args.insert(args.end(), c.extra.begin(), c.extra.end());
    const CliResult result = RunCli(args);
    ASSERT_EQ(result.code, 0) << c.format << ": " << result.err;
    const nlohmann::json summary = nlohmann::json::parse(result.out);
    EXPECT_EQ(summary["version"], 2);
    EXPECT_EQ(summary["format"], c.format);
    EXPECT_GT(std::filesystem::file_size(Path(c.file)), 0u) << c.file;
  }
  EXPECT_EQ(ReadTrajectory(Path("traj.tum")).size(), 10u);
  EXPECT_EQ(testing::ReadFile(Path("graph.json")).find("\"point_chunk\""), std::string::npos);

  // An older version, human output.
  const CliResult old = RunCli(
      {"export", "--map", map_, "--format", "json", "--out", Path("v1.json"), "--version", "1"});
  ASSERT_EQ(old.code, 0) << old.err;
  EXPECT_TRUE(Contains(old.out, "version 1")) << old.out;
  const nlohmann::json v1 = nlohmann::json::parse(testing::ReadFile(Path("v1.json")));
  EXPECT_EQ(v1["nodes"].size(), v1_.num_nodes());
  EXPECT_EQ(v1["graph"]["version"], 1);
}

TEST_F(MapCommandsTest, ExportErrors) {
  const auto expect_error = [](const std::vector<std::string>& args, const std::string& needle) {
    const CliResult result = RunCli(args);
    EXPECT_EQ(result.code, 1) << result.out;
    EXPECT_TRUE(Contains(result.err, needle)) << result.err;
  };
  expect_error({"export", "--map", map_, "--format", "obj", "--out", Path("x.obj")},
               "unknown export format 'obj'");
  expect_error(
      {"export", "--map", map_, "--format", "json", "--out", Path("x.json"), "--layer", "roads"},
      "unknown layer 'roads'");
  expect_error({"export", "--map", map_, "--format", "tum", "--out", Path("x.tum")},
               "choose one with --session");
  expect_error({"export", "--map", map_, "--format", "octomap", "--out", Path("x.txt")}, ".bt");
  expect_error(
      {"export", "--map", map_, "--format", "octomap", "--out", Path("x.bt"), "--resolution", "0"},
      "--resolution");
  expect_error({"export", "--map", map_, "--format", "ply", "--out", Path("no/such/dir/x.ply")},
               "cannot write");
}

TEST_F(MapCommandsTest, TheBinaryReportsExitCodes) {
  const std::string command = "'" + testing::McooBinary().string() + "' info --map '" + map_ +
                              "' --json >'" + Path("out") + "' 2>'" + Path("err") + "'";
  int status = std::system(command.c_str());
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << testing::ReadFile(Path("err"));
  EXPECT_EQ(nlohmann::json::parse(testing::ReadFile(Path("out")))["latest_version"], 2);
  const std::string bad = "'" + testing::McooBinary().string() + "' log --map '" + Path("nope") +
                          "' 2>'" + Path("err") + "'";
  status = std::system(bad.c_str());
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 1);
  EXPECT_TRUE(Contains(testing::ReadFile(Path("err")), "mcoo log: error: "))
      << testing::ReadFile(Path("err"));
}

}  // namespace
}  // namespace mcoo::cli
