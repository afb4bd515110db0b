// `mcoo synth --gt-map`: the ground-truth map is written through the map
// store and read back by `mcoo info`, `mcoo log` and `mcoo export`.

#include <algorithm>
#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "cli/cli_test_util.h"
#include "graph/store/map_store.h"
#include "graph/trajectory/trajectory_io.h"
#include "slam/synthetic/gt_scene_graph.h"
#include "test_util.h"

namespace mcoo::cli {
namespace {

namespace fs = std::filesystem;
using ::mcoo::testing::ReadFile;
using ::mcoo::testing::TempDir;
using ::mcoo::testing::WriteFile;
using nlohmann::json;

bool Contains(const std::string& text, const std::string& needle) {
  return text.find(needle) != std::string::npos;
}

// A short drive without images, with its ground-truth map.
std::vector<std::string> GtArgs(const fs::path& out, const fs::path& map) {
  return {"synth",
          "--out",
          out.string(),
          "--no-images",
          "--frames",
          "30",
          "--gt-map",
          map.string(),
          "--keyframe-every",
          "3",
          "--gt-points-per-keyframe",
          "100",
          "--embedding-dim",
          "32"};
}

TEST(SynthGtMapTest, WritesAMapTheOtherCommandsRead) {
  TempDir dir;
  const fs::path seq = dir / "seq";
  const std::string map = (dir / "map").string();
  std::vector<std::string> args = GtArgs(seq, map);
  args.push_back("--json");
  const CliResult result = RunCli(args);
  ASSERT_EQ(result.code, 0) << result.err;
  const json summary = json::parse(result.out);
  EXPECT_EQ(summary["images"], false);
  const json& gt = summary["gt_map"];
  EXPECT_EQ(gt["map"], map);
  EXPECT_EQ(gt["version"], 1);
  EXPECT_EQ(gt["keyframes"], 10);
  EXPECT_EQ(gt["objects"], summary["objects"]);
  EXPECT_GT(gt["observations"].get<int>(), 0);
  EXPECT_GT(gt["points"].get<int>(), 500);
  EXPECT_LE(gt["points"].get<int>(), 1000);

  // Ground truth files, but no images, listing or perception.
  for (const char* name :
       {"synth.json", "rig.yaml", "groundtruth.tum", "objects_gt.json", "roads.json"}) {
    EXPECT_TRUE(fs::exists(seq / name)) << name;
  }
  for (const char* name : {"images", "perception", "frames.csv"}) {
    EXPECT_FALSE(fs::exists(seq / name)) << name;
  }

  // The store holds what the summary says; keyframes sit on groundtruth.tum.
  {
    const auto store = MapStore::Open(map);
    ASSERT_EQ(store->latest_version(), 1u);
    const VersionInfo info = store->GetVersionInfo(1);
    EXPECT_EQ(info.command, "synth");
    EXPECT_EQ(info.session, "synth-seed1");
    const SceneGraph graph = store->LoadLatest();
    EXPECT_EQ(graph.num_nodes(), gt["nodes"].get<size_t>());
    EXPECT_EQ(graph.num_edges(), gt["edges"].get<size_t>());
    ASSERT_TRUE(graph.embedding_model());
    EXPECT_EQ(graph.embedding_model()->ToString(), "mcoo-synthetic-class-v1 (32-d)");
    const json objects = json::parse(ReadFile(seq / "objects_gt.json"));
    EXPECT_EQ(graph.CountOfType(NodeType::kObject), objects["objects"].size());
    const Trajectory truth = ReadTrajectory((seq / "groundtruth.tum").string());
    ASSERT_EQ(truth.size(), 30u);
    const auto keyframes = graph.NodesOfType(NodeType::kKeyframe);
    ASSERT_EQ(keyframes.size(), 10u);
    for (const NodeId id : keyframes) {
      const auto& keyframe = graph.GetNode(id).As<KeyframeAttributes>();
      ASSERT_EQ(keyframe.frame_index % 3, 0);
      const StampedPose& pose = truth.poses.at(static_cast<size_t>(keyframe.frame_index));
      EXPECT_EQ(keyframe.timestamp_ns, pose.timestamp_ns);
      EXPECT_LT((keyframe.map_from_body.translation - pose.world_from_body.translation).norm(),
                1e-9);
    }
  }

  // info, log and export read it back.
  const CliResult info = RunCli({"info", "--map", map, "--json"});
  ASSERT_EQ(info.code, 0) << info.err;
  const json info_json = json::parse(info.out);
  EXPECT_EQ(info_json.dump().find("synth-seed1") != std::string::npos, true) << info.out;
  const CliResult human = RunCli({"info", "--map", map});
  ASSERT_EQ(human.code, 0) << human.err;
  EXPECT_TRUE(Contains(human.out, "mcoo-synthetic-class-v1 (32-d)")) << human.out;
  EXPECT_TRUE(Contains(human.out, "nodes       " + std::to_string(gt["nodes"].get<size_t>())))
      << human.out;
  const CliResult log = RunCli({"log", "--map", map});
  ASSERT_EQ(log.code, 0) << log.err;
  EXPECT_TRUE(Contains(log.out, "synth")) << log.out;
  for (const std::string format : {"json", "glb", "ply"}) {
    const std::string file = (dir / ("map." + format)).string();
    const CliResult exported =
        RunCli({"export", "--map", map, "--format", format, "--out", file, "--json"});
    ASSERT_EQ(exported.code, 0) << format << ": " << exported.err;
    const json exported_json = json::parse(exported.out);
    EXPECT_EQ(exported_json["version"], 1);
    EXPECT_GT(fs::file_size(file), 1000u) << format;
    if (format == "ply") {
      EXPECT_EQ(exported_json["points"], gt["points"]);
    }
  }
  const json graph_json = json::parse(ReadFile(dir / "map.json"));
  EXPECT_EQ(graph_json["nodes"].size(), gt["nodes"].get<size_t>());
  const CliResult tum =
      RunCli({"export", "--map", map, "--format", "tum", "--out", (dir / "kf.tum").string()});
  ASSERT_EQ(tum.code, 0) << tum.err;
  EXPECT_EQ(ReadTrajectory((dir / "kf.tum").string()).size(), 10u);
}

TEST(SynthGtMapTest, ASecondRunAddsAVersionAndKeepsTheFirst) {
  TempDir dir;
  const std::string map = (dir / "map").string();
  std::vector<std::string> first = GtArgs(dir / "seq1", map);
  first.push_back("--json");
  const CliResult one = RunCli(first);
  ASSERT_EQ(one.code, 0) << one.err;
  const json v1 = json::parse(one.out)["gt_map"];

  // The same seed again: version 2, identical graph (ids are deterministic),
  // so the commit writes nothing.
  std::vector<std::string> again = GtArgs(dir / "seq1", map);
  again.push_back("--json");
  const CliResult two = RunCli(again);
  ASSERT_EQ(two.code, 0) << two.err;
  EXPECT_EQ(json::parse(two.out)["gt_map"]["version"], 2);

  // Another seed: version 3 replaces the graph.
  std::vector<std::string> other = GtArgs(dir / "seq2", map);
  other.insert(other.end(), {"--seed", "5"});
  const CliResult three = RunCli(other);
  ASSERT_EQ(three.code, 0) << three.err;
  EXPECT_TRUE(Contains(three.out, "gt-map: " + map + " version 3")) << three.out;

  const auto store = MapStore::Open(map);
  ASSERT_EQ(store->latest_version(), 3u);
  const VersionInfo info2 = store->GetVersionInfo(2);
  EXPECT_EQ(info2.nodes_written, 0u);
  EXPECT_EQ(info2.edges_written, 0u);
  EXPECT_EQ(store->GetVersionInfo(3).session, "synth-seed5");
  const SceneGraph old = store->Load(1);
  EXPECT_EQ(old.num_nodes(), v1["nodes"].get<size_t>());
  EXPECT_EQ(old.num_edges(), v1["edges"].get<size_t>());
  const SceneGraph latest = store->LoadLatest();
  EXPECT_NE(latest.nodes().begin()->first, old.nodes().begin()->first);

  // Version 1 stays readable through the CLI.
  const CliResult info = RunCli({"info", "--map", map, "--version", "1"});
  ASSERT_EQ(info.code, 0) << info.err;
  EXPECT_TRUE(Contains(info.out, "version     1 of 3")) << info.out;
  EXPECT_TRUE(Contains(info.out, "synth-seed1")) << info.out;
  const CliResult log = RunCli({"log", "--map", map, "--json"});
  ASSERT_EQ(log.code, 0) << log.err;
  EXPECT_TRUE(Contains(log.out, "synth-seed5")) << log.out;
}

TEST(SynthGtMapTest, WithImagesAndHumanOutput) {
  TempDir dir;
  const std::string map = (dir / "map").string();
  const CliResult result =
      RunCli({"synth", "--out", (dir / "seq").string(), "--frames", "3", "--width", "80",
              "--height", "60", "--gt-map", map, "--keyframe-every", "2"});
  ASSERT_EQ(result.code, 0) << result.err;
  EXPECT_TRUE(Contains(result.out, "gt-map: " + map + " version 1: ")) << result.out;
  EXPECT_TRUE(Contains(result.out, "2 keyframes")) << result.out;
  EXPECT_TRUE(fs::exists(dir / "seq" / "frames.csv"));
  EXPECT_TRUE(fs::exists(dir / "seq" / "images" / "front" / "000002.png"));
  EXPECT_TRUE(fs::exists(dir / "seq" / "perception" / "000002.json"));
  const auto store = MapStore::Open(map);
  const SceneGraph graph = store->LoadLatest();
  EXPECT_EQ(graph.embedding_model()->dimension, 512);  // the default
  EXPECT_EQ(graph.CountOfType(NodeType::kKeyframe), 2u);
  // 400 points per keyframe by default, nearly all of them hit something.
  size_t points = 0;
  for (const NodeId id : graph.NodesOfType(NodeType::kPointChunk)) {
    points += graph.GetNode(id).As<PointChunkAttributes>().points.size();
  }
  EXPECT_LE(points, 800u);
  EXPECT_GE(points, 700u);
}

TEST(SynthGtMapTest, ClassEmbeddingWritesTheQueryVector) {
  TempDir dir;
  const std::string file = (dir / "car.json").string();
  const CliResult result = RunCli(
      {"synth", "--class-embedding", "car", "--embedding-dim", "64", "--out", file, "--json"});
  ASSERT_EQ(result.code, 0) << result.err;
  const json summary = json::parse(result.out);
  EXPECT_EQ(summary["model"], "mcoo-synthetic-class-v1");
  EXPECT_EQ(summary["dimension"], 64);
  EXPECT_EQ(summary["known_class"], true);
  const json vector = json::parse(ReadFile(file));
  const std::vector<float> expected = synthetic::SyntheticClassEmbedding("car", 64);
  ASSERT_EQ(vector.size(), expected.size());
  for (size_t i = 0; i < expected.size(); ++i) EXPECT_EQ(vector[i].get<float>(), expected[i]);
  EXPECT_FALSE(fs::exists(dir / "car.json" / "synth.json"));  // nothing rendered

  // It is the direction the objects of that class in a gt-map cluster around.
  const std::string map = (dir / "map").string();
  std::vector<std::string> args = GtArgs(dir / "seq", map);
  args.back() = "64";  // --embedding-dim
  ASSERT_EQ(RunCli(args).code, 0);
  const SceneGraph graph = MapStore::Open(map)->LoadLatest();
  int cars = 0;
  for (const NodeId id : graph.NodesOfType(NodeType::kObject)) {
    const Node& node = graph.GetNode(id);
    double cosine = 0.0;
    for (size_t i = 0; i < expected.size(); ++i) cosine += node.embedding[i] * expected[i];
    if (node.As<ObjectAttributes>().label == "car") {
      EXPECT_GT(cosine, 0.8);
      ++cars;
    } else {
      EXPECT_LT(cosine, 0.7) << node.As<ObjectAttributes>().label;
    }
  }
  EXPECT_GT(cars, 10);

  const CliResult unknown =
      RunCli({"synth", "--class-embedding", "zebra", "--out", (dir / "z.json").string()});
  ASSERT_EQ(unknown.code, 0) << unknown.err;
  EXPECT_TRUE(Contains(unknown.out, "512-d")) << unknown.out;
  EXPECT_TRUE(Contains(unknown.out, "not a class")) << unknown.out;
  EXPECT_EQ(json::parse(ReadFile(dir / "z.json")).size(), 512u);
}

TEST(SynthGtMapTest, BadOptionsAreOneLineErrors) {
  TempDir dir;
  const auto expect_error = [&](std::vector<std::string> args, int code,
                                const std::string& needle) {
    const CliResult result = RunCli(args);
    EXPECT_EQ(result.code, code) << needle << ": " << result.err;
    EXPECT_TRUE(Contains(result.err, needle)) << result.err;
    // Bad input: one line; bad usage adds a "Run with --help" hint.
    EXPECT_EQ(std::count(result.err.begin(), result.err.end(), '\n'), code == 1 ? 1 : 2)
        << result.err;
    EXPECT_TRUE(Contains(result.err.substr(0, result.err.find('\n')), needle)) << result.err;
  };
  const std::string map = (dir / "map").string();
  const auto with = [&](std::vector<std::string> extra) {
    std::vector<std::string> args = {"synth",       "--out",    (dir / "seq").string(),
                                     "--no-images", "--frames", "4"};
    args.insert(args.end(), extra.begin(), extra.end());
    return args;
  };
  expect_error(with({"--gt-map", map, "--keyframe-every", "0"}), 2, "--keyframe-every");
  expect_error(with({"--gt-map", map, "--gt-points-per-keyframe", "-1"}), 2,
               "--gt-points-per-keyframe");
  expect_error(with({"--gt-map", map, "--embedding-dim", "0"}), 2, "--embedding-dim");
  expect_error(with({"--keyframe-every", "2"}), 2, "--gt-map");  // needs --gt-map
  expect_error(with({"--instance-ids"}), 2, "--no-images");
  expect_error(with({"--embedding-dim", "8"}), 2, "--embedding-dim");  // needs a user
  expect_error({"synth", "--class-embedding", "car", "--gt-map", map, "--out", "x.json"}, 2,
               "--gt-map");
  expect_error({"synth", "--class-embedding", "car", "--out", dir.path().string()}, 1,
               "is a folder");
  EXPECT_FALSE(fs::exists(map));

  // A folder that is neither a map nor empty is refused before any work.
  WriteFile(dir / "notamap" / "file.txt", "hello");
  expect_error(with({"--gt-map", (dir / "notamap").string()}), 1, "not an mcoo map");
  EXPECT_FALSE(fs::exists(dir / "seq" / "synth.json"));
  EXPECT_EQ(ReadFile(dir / "notamap" / "file.txt"), "hello");

  // A map whose embedding model differs is refused (and keeps its version).
  ASSERT_EQ(RunCli(with({"--gt-map", map, "--embedding-dim", "16"})).code, 0);
  expect_error(with({"--gt-map", map, "--embedding-dim", "24"}), 1, "embedding model");
  EXPECT_EQ(MapStore::Open(map)->latest_version(), 1u);
}

}  // namespace
}  // namespace mcoo::cli
