// `mcoo run` end to end: outputs, the map version it commits, the summary,
// and its errors for bad input.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "cli/cli_test_util.h"
#include "graph/store/map_store.h"
#include "graph/trajectory/trajectory_io.h"
#include "pipeline/pipeline_test_util.h"
#include "slam/objects/object_embedding.h"
#include "slam/synthetic/gt_scene_graph.h"
#include "slam/synthetic/object_catalog.h"
#include "test_util.h"

namespace mcoo::cli {
namespace {

using ::mcoo::objects::EmbeddingCosine;

using ::mcoo::testing::TempDir;
using ::mcoo::testing::WriteFile;

bool Contains(const std::string& text, const std::string& needle) {
  return text.find(needle) != std::string::npos;
}

TEST(RunCommand, WritesTrajectoriesConfigAndOneMapVersion) {
  const std::filesystem::path sequence = ::mcoo::testing::Surround4Sequence(40);
  TempDir dir;
  const std::string map = (dir / "map").string();
  const std::string trajectory = (dir / "out" / "frames.tum").string();
  const std::string keyframes = (dir / "out" / "keyframes.tum").string();
  const CliResult result =
      RunCli({"run", "--sequence", sequence.string(), "--map", map, "--trajectory", trajectory,
              "--keyframes", keyframes, "--sync", "--max-frames", "30", "--session", "drive-a",
              "--json"});
  ASSERT_EQ(result.code, 0) << result.err;
  const nlohmann::json summary = nlohmann::json::parse(result.out);
  for (const char* key : {"frames", "keyframes", "map_points", "lost_intervals", "stages",
                          "seconds", "frames_per_second"}) {
    EXPECT_TRUE(summary.contains(key)) << key;
  }
  EXPECT_EQ(summary["frames"], 30);
  EXPECT_EQ(summary["tracked_frames"], 30);
  EXPECT_TRUE(summary["lost_intervals"].empty());
  EXPECT_TRUE(summary["stages"].contains("features"));
  EXPECT_GT(summary["stages"]["features"]["median_ms"].get<double>(), 0.0);
  EXPECT_LE(summary["accuracy"]["ate_percent_of_path"].get<double>(), 0.5);

  const Trajectory frames = ReadTrajectory(trajectory);
  EXPECT_EQ(frames.size(), 30u);
  const Trajectory keys = ReadTrajectory(keyframes);
  EXPECT_EQ(keys.size(), summary["keyframes"].get<size_t>());
  // The effective configuration sits next to the trajectory and reads back.
  const std::filesystem::path config = dir / "out" / "frames.config.yaml";
  ASSERT_TRUE(std::filesystem::exists(config));
  EXPECT_EQ(RunCli({"run", "--sequence", sequence.string(), "--config", config.string(),
                    "--max-frames", "3", "--sync", "--no-eval"})
                .code,
            0);

  // One version with the session, its keyframes and points.
  const auto store = MapStore::Open(map);
  ASSERT_EQ(store->latest_version(), 1u);
  EXPECT_EQ(store->Log().front().command, "run");
  EXPECT_EQ(store->Log().front().session, "drive-a");
  const SceneGraph graph = store->LoadLatest();
  EXPECT_EQ(graph.CountOfType(NodeType::kSession), 1u);
  // No perception, no objects: no body up recorded for them.
  EXPECT_FALSE(
      graph.GetNode(graph.NodesOfType(NodeType::kSession).front()).metadata.contains("body_up"));
  EXPECT_EQ(graph.CountOfType(NodeType::kKeyframe), keys.size());
  EXPECT_GE(graph.CountOfType(NodeType::kPointChunk), 1u);
  EXPECT_EQ(graph.CountOfEdgeType(EdgeType::kOdometry), keys.size() - 1);
  EXPECT_GE(graph.CountOfEdgeType(EdgeType::kCovisibility), 1u);
  size_t points = 0;
  for (const NodeId id : graph.NodesOfType(NodeType::kPointChunk)) {
    points += graph.GetNode(id).As<PointChunkAttributes>().points.size();
  }
  EXPECT_EQ(points, summary["map_points"].get<size_t>());

  // A second run adds a second session as version 2; version 1 stays.
  const CliResult second = RunCli({"run", "--sequence", sequence.string(), "--map", map,
                                   "--max-frames", "10", "--sync"});
  ASSERT_EQ(second.code, 0) << second.err;
  EXPECT_TRUE(Contains(second.out, "version 2")) << second.out;
  const auto reopened = MapStore::Open(map);
  EXPECT_EQ(reopened->Load(2).CountOfType(NodeType::kSession), 2u);
  EXPECT_EQ(reopened->Load(1).CountOfType(NodeType::kSession), 1u);
  // The same session name twice is refused, and the map keeps its versions.
  const CliResult clash = RunCli({"run", "--sequence", sequence.string(), "--map", map,
                                  "--max-frames", "5", "--sync", "--session", "drive-a"});
  EXPECT_EQ(clash.code, 1);
  EXPECT_TRUE(Contains(clash.err, "drive-a")) << clash.err;
  EXPECT_EQ(MapStore::Open(map)->latest_version(), 2u);
}

// Detections are read for the keyframes only, after tracking, and become
// object nodes of the committed version.
TEST(RunCommand, MapsObjectsFromTheKeyframesDetections) {
  const std::filesystem::path sequence = ::mcoo::testing::Surround4PerceptionSequence(40);
  TempDir dir;
  const std::string map = (dir / "map").string();
  const CliResult result = RunCli(
      {"run", "--sequence", sequence.string(), "--map", map, "--sync", "--no-eval", "--json"});
  ASSERT_EQ(result.code, 0) << result.err;
  const nlohmann::json summary = nlohmann::json::parse(result.out);
  ASSERT_TRUE(summary.contains("objects")) << result.out;
  // Every frame of this sequence has a perception file, so every keyframe.
  EXPECT_EQ(summary["objects"]["keyframes_with_detections"], summary["keyframes"]);
  const size_t landmarks = summary["objects"]["landmarks"].get<size_t>();
  EXPECT_GE(landmarks, 10u);
  // The stage's parts are timed: one association per keyframe, one final
  // optimization, their sum within the stage's own time.
  const nlohmann::json& stages = summary["stages"];
  for (const char* stage : {"objects_read", "objects_ground", "objects_points", "objects_keyframe",
                            "objects_optimize"}) {
    ASSERT_TRUE(stages.contains(stage)) << stage;
  }
  EXPECT_EQ(stages["objects_keyframe"]["count"], summary["keyframes"]);
  EXPECT_EQ(stages["objects_optimize"]["count"], 1);
  const double parts_ms = stages["objects_ground"]["total_ms"].get<double>() +
                          stages["objects_points"]["total_ms"].get<double>() +
                          stages["objects_keyframe"]["total_ms"].get<double>() +
                          stages["objects_optimize"]["total_ms"].get<double>();
  EXPECT_GT(stages["objects_keyframe"]["total_ms"].get<double>(), 0.0);
  EXPECT_LE(parts_ms, 1e3 * summary["objects"]["seconds"].get<double>() + 1.0);
  MapStoreOptions options;
  options.mode = MapOpenMode::kReadOnly;
  const SceneGraph graph = MapStore::Open(map, options)->LoadLatest();
  EXPECT_GE(graph.NodesOfType(NodeType::kObject).size(), 5u);
  EXPECT_LE(graph.NodesOfType(NodeType::kObject).size(), landmarks);
  // The session records the body up the objects used (the synthetic
  // rig.yaml's +z).
  EXPECT_EQ(graph.GetNode(graph.NodesOfType(NodeType::kSession).front()).metadata["body_up"],
            nlohmann::json::array({0.0, 0.0, 1.0}));

  const CliResult none = RunCli({"run", "--sequence", sequence.string(), "--max-frames", "10",
                                 "--sync", "--no-eval", "--no-objects", "--json"});
  ASSERT_EQ(none.code, 0) << none.err;
  EXPECT_FALSE(nlohmann::json::parse(none.out).contains("objects"));
}

// Object-aided matching reads the keyframes' detections in the mapping
// thread (async here, beside the frame reader) and tags their keypoints;
// the object landmarks then reuse those detections.
TEST(RunCommand, ObjectAidedMatchingTagsKeyframesFromTheMappingThread) {
  const std::filesystem::path sequence = ::mcoo::testing::Surround4PerceptionSequence(40);
  TempDir dir;
  WriteFile(dir / "slam.yaml", "mapping:\n  object_aided_matching: true\n");
  const CliResult result =
      RunCli({"run", "--sequence", sequence.string(), "--map", (dir / "map").string(), "--config",
              (dir / "slam.yaml").string(), "--no-eval", "--json"});
  ASSERT_EQ(result.code, 0) << result.err;
  const nlohmann::json summary = nlohmann::json::parse(result.out);
  EXPECT_TRUE(summary["lost_intervals"].empty()) << result.out;
  ASSERT_TRUE(summary.contains("object_aided_matching")) << result.out;
  const int keyframes = summary["keyframes"].get<int>();
  const int tagged = summary["object_aided_matching"]["keyframes_tagged"].get<int>();
  // Every keyframe mapped after initialization is tagged.
  EXPECT_GE(tagged, keyframes - 2);
  EXPECT_LE(tagged, keyframes);
  EXPECT_EQ(summary["objects"]["keyframes_with_detections"], summary["keyframes"]);
  EXPECT_GE(summary["objects"]["landmarks"].get<int>(), 10);
  // Off by default: no such block.
  const CliResult plain = RunCli({"run", "--sequence", sequence.string(), "--max-frames", "10",
                                  "--sync", "--no-eval", "--no-objects", "--json"});
  ASSERT_EQ(plain.code, 0) << plain.err;
  EXPECT_FALSE(nlohmann::json::parse(plain.out).contains("object_aided_matching"));
}

TEST(RunCommand, HumanSummaryAndProfile) {
  const std::filesystem::path sequence = ::mcoo::testing::Surround4Sequence(40);
  const CliResult result = RunCli(
      {"run", "--sequence", sequence.string(), "--max-frames", "12", "--sync", "--profile"});
  ASSERT_EQ(result.code, 0) << result.err;
  EXPECT_TRUE(Contains(result.out, "12 frames, 12 tracked")) << result.out;
  EXPECT_TRUE(Contains(result.out, "never lost")) << result.out;
  EXPECT_TRUE(Contains(result.out, "ATE RMSE")) << result.out;
  EXPECT_TRUE(Contains(result.out, "track_local_map")) << result.out;
}

// --live releases each multi-frame at its timestamp (10 Hz here) after
// decoding them all, and reports the latency from release to pose.
TEST(RunCommand, LiveReplayIsPacedAndReportsLatency) {
  const std::filesystem::path sequence = ::mcoo::testing::Surround4Sequence(40);
  const CliResult result = RunCli({"run", "--sequence", sequence.string(), "--max-frames", "12",
                                   "--live", "--no-eval", "--no-objects", "--json"});
  ASSERT_EQ(result.code, 0) << result.err;
  const nlohmann::json summary = nlohmann::json::parse(result.out);
  EXPECT_TRUE(summary["live"].get<bool>());
  EXPECT_GT(summary["decode_seconds"].get<double>(), 0.0);
  // 12 frames 0.1 s apart: the replay cannot end before 1.1 s.
  EXPECT_GE(summary["seconds"].get<double>(), 1.1);
  EXPECT_LE(summary["frames_per_second"].get<double>(), 12.0 / 1.1);
  const nlohmann::json& latency = summary["stages"]["live_latency"];
  EXPECT_EQ(latency["count"], 12);
  EXPECT_GT(latency["median_ms"].get<double>(), 0.0);
  EXPECT_GE(latency["median_ms"].get<double>(),
            summary["stages"]["live_queued"]["median_ms"].get<double>());
  EXPECT_TRUE(summary["lost_intervals"].empty());
}

// Detections that carry embeddings give every object the embedding fused
// from its own: it lies near the object's ground-truth instance embedding
// (the world's, which the run never sees), names its class among the
// class prototypes, and a class's prototype finds that class's objects.
TEST(RunCommand, FusesDetectionEmbeddingsIntoObjectEmbeddings) {
  constexpr int kDimension = 32;
  const std::filesystem::path sequence =
      ::mcoo::testing::Surround4EmbeddingSequence(40, kDimension);
  TempDir dir;
  const std::string map = (dir / "map").string();
  const CliResult result =
      RunCli({"run", "--sequence", sequence.string(), "--map", map, "--sync", "--json"});
  ASSERT_EQ(result.code, 0) << result.err;
  const nlohmann::json summary = nlohmann::json::parse(result.out);
  const size_t objects = summary["map"]["objects"].get<size_t>();
  ASSERT_GE(objects, 10u);
  EXPECT_EQ(summary["map"]["object_embeddings"].get<size_t>(), objects);
  EXPECT_EQ(summary["objects"]["embedding_dimension"], kDimension);
  EXPECT_EQ(summary["objects"]["embedding_mismatches"], 0);

  MapStoreOptions read_only;
  read_only.mode = MapOpenMode::kReadOnly;
  const SceneGraph graph = MapStore::Open(map, read_only)->LoadLatest();
  ASSERT_TRUE(graph.embedding_model().has_value());
  EXPECT_EQ(*graph.embedding_model(),
            (EmbeddingModel{synthetic::kSyntheticEmbeddingModelName, kDimension}));

  const CliResult eval = RunCli(
      {"eval", "objects", "--map", map, "--gt", (sequence / "objects_gt.json").string(), "--json"});
  ASSERT_EQ(eval.code, 0) << eval.err;
  const nlohmann::json evaluation = nlohmann::json::parse(eval.out);
  const nlohmann::json& matches = evaluation["matches"];
  ASSERT_GE(matches.size(), 10u);
  // objects_gt.json carries the instance embeddings: the evaluation's figures.
  const nlohmann::json& figures = evaluation["embeddings"];
  ASSERT_TRUE(figures.is_object()) << eval.out;
  EXPECT_EQ(figures["matched_objects"], matches.size());
  EXPECT_GT(figures["cosine"]["median"].get<double>(), 0.97);
  EXPECT_GE(figures["nearest_is_own"].get<double>(), 0.95);
  EXPECT_GE(figures["nearest_has_class"].get<double>(), 0.95);
  std::vector<double> cosines;
  size_t class_right = 0;
  for (const nlohmann::json& match : matches) {
    const Node& node = graph.GetNode(match["object_id"].get<NodeId>());
    ASSERT_EQ(node.embedding.size(), static_cast<size_t>(kDimension));
    EXPECT_GE(node.metadata["embedding_observations"].get<int>(), 1);
    EXPECT_GT(node.metadata["embedding_consistency"].get<double>(), 0.7);
    const std::string truth = match["class"].get<std::string>();
    cosines.push_back(EmbeddingCosine(
        node.embedding, synthetic::SyntheticInstanceEmbedding(truth, match["gt_id"].get<int64_t>(),
                                                              1, kDimension, 0.35)));
    std::string nearest;
    double best = -2.0;
    for (const synthetic::ObjectClass& object_class : synthetic::ObjectClasses()) {
      const double c = EmbeddingCosine(
          node.embedding, synthetic::SyntheticClassEmbedding(object_class.name, kDimension));
      if (c > best) {
        best = c;
        nearest = object_class.name;
      }
    }
    class_right += nearest == truth ? 1 : 0;
  }
  // A single view lies at cosine ~0.85-0.97 from its instance; fused views nearer.
  std::sort(cosines.begin(), cosines.end());
  EXPECT_GT(cosines[cosines.size() / 2], 0.97);
  EXPECT_GT(cosines[cosines.size() / 10], 0.9);
  EXPECT_GE(class_right, matches.size() * 9 / 10);

  // The class prototype is the query vector that finds the cars.
  const std::string car = (dir / "car.json").string();
  ASSERT_EQ(RunCli({"synth", "--class-embedding", "car", "--embedding-dim",
                    std::to_string(kDimension), "--out", car})
                .code,
            0);
  const CliResult query = RunCli({"query", "--map", map, "--embedding", car, "--model",
                                  synthetic::kSyntheticEmbeddingModelName, "--k", "3", "--json"});
  ASSERT_EQ(query.code, 0) << query.err;
  const nlohmann::json results = nlohmann::json::parse(query.out)["results"];
  ASSERT_EQ(results.size(), 3u);
  for (const nlohmann::json& hit : results) EXPECT_EQ(hit["label"], "car") << hit.dump();

  // A map that holds another model's vectors keeps them: the run's objects
  // are written without embeddings, with a warning that says why.
  const std::string other = (dir / "other").string();
  ASSERT_EQ(RunCli({"synth", "--out", (dir / "gt").string(), "--no-images", "--frames", "10",
                    "--gt-map", other, "--embedding-dim", "16"})
                .code,
            0);
  const CliResult mixed = RunCli({"run", "--sequence", sequence.string(), "--map", other, "--sync",
                                  "--no-eval", "--max-frames", "20", "--json"});
  ASSERT_EQ(mixed.code, 0) << mixed.err;
  EXPECT_TRUE(Contains(mixed.err, "without embeddings")) << mixed.err;
  EXPECT_TRUE(Contains(mixed.err, "16-d")) << mixed.err;
  const nlohmann::json mixed_summary = nlohmann::json::parse(mixed.out);
  EXPECT_GE(mixed_summary["map"]["objects"].get<size_t>(), 1u);
  EXPECT_EQ(mixed_summary["map"]["object_embeddings"], 0);
  const SceneGraph kept = MapStore::Open(other, read_only)->LoadLatest();
  EXPECT_EQ(kept.embedding_model()->dimension, 16);
}

TEST(RunCommand, BadInputGetsAClearError) {
  TempDir dir;
  const CliResult missing = RunCli({"run", "--sequence", (dir / "absent").string()});
  EXPECT_EQ(missing.code, 1);
  EXPECT_TRUE(Contains(missing.err, "absent")) << missing.err;

  const std::filesystem::path sequence = ::mcoo::testing::Surround4Sequence(40);
  const std::string config = (dir / "slam.yaml").string();
  WriteFile(config, "tracking: {min_inliers: -3}\n");
  const CliResult bad_config = RunCli({"run", "--sequence", sequence.string(), "--config", config});
  EXPECT_EQ(bad_config.code, 1);
  EXPECT_TRUE(Contains(bad_config.err, "tracking.min_inliers")) << bad_config.err;

  WriteFile(config, "tracking: {typo: 1}\n");
  const CliResult unknown = RunCli({"run", "--sequence", sequence.string(), "--config", config});
  EXPECT_EQ(unknown.code, 1);
  EXPECT_TRUE(Contains(unknown.err, "tracking.typo")) << unknown.err;

  const CliResult policy = RunCli(
      {"run", "--sequence", sequence.string(), "--missing-image", "maybe", "--max-frames", "2"});
  EXPECT_EQ(policy.code, 1);
  EXPECT_TRUE(Contains(policy.err, "--missing-image")) << policy.err;

  // A directory that is not a map is refused before anything is written.
  const std::filesystem::path not_a_map = dir / "notes";
  std::filesystem::create_directories(not_a_map);
  WriteFile(not_a_map / "readme.txt", "hello");
  const CliResult refused = RunCli({"run", "--sequence", sequence.string(), "--map",
                                    not_a_map.string(), "--max-frames", "3", "--sync"});
  EXPECT_EQ(refused.code, 1);
  EXPECT_TRUE(std::filesystem::exists(not_a_map / "readme.txt"));
}

}  // namespace
}  // namespace mcoo::cli
