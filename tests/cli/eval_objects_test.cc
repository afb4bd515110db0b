// `mcoo eval objects`: a map built with the graph API (object nodes with
// observation metadata, in a map frame rotated away from the world), a
// hand-written sequence (rig, frames, perception with gt.instance_id,
// groundtruth.tum) and objects_gt.json; the ground-truth map of `mcoo synth
// --gt-map`; and bad input.

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "cli/cli_test_util.h"
#include "graph/store/map_store.h"
#include "graph/trajectory/trajectory_io.h"
#include "slam/eval/object_eval.h"
#include "test_util.h"

namespace mcoo::cli {
namespace {

namespace fs = std::filesystem;
using ::mcoo::testing::TempDir;
using ::mcoo::testing::WriteFile;
using nlohmann::json;

bool Contains(const std::string& text, const std::string& needle) {
  return text.find(needle) != std::string::npos;
}

constexpr int kFrames = 5;
int64_t Timestamp(int frame) { return 2'000'000'000 + frame * 100'000'000LL; }

std::string RigYaml() {
  return R"(cam0:
  name: front
  camera_model: pinhole
  intrinsics: [20.0, 20.0, 16.0, 12.0]
  distortion_model: radtan
  distortion_coeffs: [0.0, 0.0, 0.0, 0.0]
  resolution: [32, 24]
cam1:
  name: back
  camera_model: pinhole
  intrinsics: [20.0, 20.0, 16.0, 12.0]
  distortion_model: radtan
  distortion_coeffs: [0.0, 0.0, 0.0, 0.0]
  resolution: [32, 24]
  T_cn_cnm1:
  - [-1.0, 0.0, 0.0, 0.0]
  - [0.0, 1.0, 0.0, 0.0]
  - [0.0, 0.0, -1.0, 0.0]
  - [0.0, 0.0, 0.0, 1.0]
)";
}

struct GtSpec {
  int64_t id;
  std::string name;
  Eigen::Vector3d center;
  Eigen::Vector3d axes;
  double yaw;
};

const std::vector<GtSpec>& GtObjects() {
  static const std::vector<GtSpec> objects = {
      {1, "car", {10, 0, 0.8}, {2.2, 0.9, 0.75}, 0.5},
      {2, "car", {20, 5, 0.8}, {2.2, 0.9, 0.75}, -0.2},
      {3, "bench", {5, -4, 0.5}, {0.9, 0.3, 0.5}, 1.0},
      {4, "tree", {40, 0, 3}, {1.5, 1.5, 3.0}, 0.0},  // never detected
  };
  return objects;
}

Eigen::Quaterniond Yaw(double yaw) {
  return Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()));
}

objects::Ellipsoid GtEllipsoid(const GtSpec& spec) {
  objects::Ellipsoid e;
  e.center = spec.center;
  e.semi_axes = spec.axes;
  e.rotation = Yaw(spec.yaw);
  return e;
}

json Detection(const std::string& label, std::optional<int64_t> instance) {
  json detection = {{"label", label}, {"score", 0.8}, {"bbox", {1.0, 1.0, 10.0, 10.0}}};
  detection["gt"] = json::object();
  if (instance) detection["gt"]["instance_id"] = *instance;
  return detection;
}

// The world seen by the sequence: front camera sees car 1 in every frame
// (detection 0) and the bench in frames 0-2 (detection 1), plus a false
// positive in frame 2 (detection 2); the back camera sees car 2 in frames
// 1-3 (detection 0).
void WriteSequence(const fs::path& seq) {
  WriteFile(seq / "rig.yaml", RigYaml());
  std::string csv = "frame,timestamp_ns,front,back\n";
  Trajectory gt;
  for (int f = 0; f < kFrames; ++f) {
    char name[32];
    std::snprintf(name, sizeof(name), "%06d", f);
    csv += std::to_string(f) + "," + std::to_string(Timestamp(f)) + ",images/front/" + name +
           ".png,images/back/" + name + ".png\n";
    json front = json::array({Detection("car", 1)});
    if (f <= 2) front.push_back(Detection("bench", 3));
    if (f == 2) front.push_back(Detection("car", std::nullopt));
    json back = json::array();
    if (f >= 1 && f <= 3) back.push_back(Detection("car", 2));
    const json perception = {{"version", 1},
                             {"frame", f},
                             {"timestamp_ns", Timestamp(f)},
                             {"cameras",
                              {{{"camera", "front"}, {"detections", front}},
                               {{"camera", "back"}, {"detections", back}}}}};
    WriteFile(seq / "perception" / (std::string(name) + ".json"), perception.dump());
    gt.poses.push_back(
        {Timestamp(f), Rigid3d(Yaw(0.1 * f), Eigen::Vector3d(2.0 * f, 0.5 * f, 1.6))});
  }
  WriteFile(seq / "frames.csv", csv);
  WriteTrajectory((seq / "groundtruth.tum").string(), gt, TrajectoryFormat::kTum);
  json objects = json::array();
  for (const GtSpec& spec : GtObjects()) {
    const Eigen::Quaterniond q = Yaw(spec.yaw);
    objects.push_back({{"id", spec.id},
                       {"class", spec.name},
                       {"center", {spec.center.x(), spec.center.y(), spec.center.z()}},
                       {"semi_axes", {spec.axes.x(), spec.axes.y(), spec.axes.z()}},
                       {"rotation", {q.x(), q.y(), q.z(), q.w()}}});
  }
  WriteFile(seq / "objects_gt.json", json({{"frame", "world"}, {"objects", objects}}).dump(1));
}

// The map's frame: the SLAM starts somewhere else than the world origin.
Rigid3d MapFromWorld() {
  return Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(1.2, Eigen::Vector3d::UnitZ())),
                 Eigen::Vector3d(-3, 7, 0.2));
}

// One estimated object: the ground-truth ellipsoid of `gt_index` moved by
// `offset` (world frame), written in the map frame with its observations
// (frame, camera, detection).
Node ObjectNode(NodeId id, NodeId session, size_t gt_index, const std::string& label,
                const Eigen::Vector3d& offset,
                const std::vector<std::array<int, 3>>& observations) {
  const GtSpec& spec = GtObjects()[gt_index];
  const Rigid3d map_from_world = MapFromWorld();
  ObjectAttributes attributes;
  attributes.center = map_from_world * (spec.center + offset);
  attributes.semi_axes = spec.axes;
  attributes.rotation = map_from_world.rotation * Yaw(spec.yaw);
  attributes.label = label;
  attributes.label_score = 0.9;
  attributes.observation_count = static_cast<int64_t>(observations.size());
  attributes.session = session;
  Node node(id, attributes);
  json list = json::array();
  for (const auto& [frame, camera, detection] : observations) {
    list.push_back({{"keyframe", frame},
                    {"camera", camera},
                    {"detection", detection},
                    {"timestamp_ns", Timestamp(frame)},
                    {"label", label},
                    {"score", 0.8},
                    {"truncated", false}});
  }
  node.metadata = {{"mcoo_object_id", id}, {"observations", list}};
  return node;
}

// `node` with the centre covariance `world` (world frame) in its metadata,
// in the map frame as `mcoo run` writes it.
Node WithCovariance(Node node, const Eigen::Matrix3d& world) {
  const Eigen::Matrix3d r = MapFromWorld().rotation.toRotationMatrix();
  const Eigen::Matrix3d map = r * world * r.transpose();
  json rows = json::array();
  for (int k = 0; k < 3; ++k) rows.push_back({map(k, 0), map(k, 1), map(k, 2)});
  node.metadata["centre_covariance"] = rows;
  return node;
}

constexpr NodeId kDrive = 10;
constexpr NodeId kOther = 11;

// `other_keyframe`: the other session has a keyframe too (a merged map).
void WriteMap(const fs::path& dir, bool other_keyframe = false) {
  SceneGraph graph;
  SessionAttributes drive;
  drive.name = "drive";
  graph.UpsertNode(Node(kDrive, drive));
  SessionAttributes other;
  other.name = "other";
  graph.UpsertNode(Node(kOther, other));
  for (int f = 0; f < kFrames; ++f) {
    KeyframeAttributes keyframe;
    keyframe.timestamp_ns = Timestamp(f);
    keyframe.session = kDrive;
    keyframe.frame_index = f;
    keyframe.map_from_body =
        MapFromWorld() * Rigid3d(Yaw(0.1 * f), Eigen::Vector3d(2.0 * f, 0.5 * f, 1.6));
    graph.UpsertNode(Node(100 + f, keyframe));
  }
  // Car 1, 0.2 m off, from all five front detections.
  // Centre covariances (world frame): sigma 0.1 m along the error (0.2 m
  // in x, normalized 2), largest sigma 0.5 m.
  graph.UpsertNode(
      WithCovariance(ObjectNode(200, kDrive, 0, "car", {0.2, 0, 0},
                                {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}, {3, 0, 0}, {4, 0, 0}}),
                     Eigen::Vector3d(0.01, 0.25, 0.25).asDiagonal()));
  // Car 2, 0.3 m off, from frames 1-2 of the back camera; a duplicate of it
  // holds frame 3.
  graph.UpsertNode(  // 0.3 m in y, sigma 0.3 m: normalized 1, largest sigma 0.3 m
      WithCovariance(ObjectNode(201, kDrive, 1, "car", {0, 0.3, 0}, {{1, 1, 0}, {2, 1, 0}}),
                     Eigen::Vector3d(0.04, 0.09, 0.04).asDiagonal()));
  graph.UpsertNode(ObjectNode(202, kDrive, 1, "car", {0.5, 0, 0}, {{3, 1, 0}}));
  // The bench, 0.1 m off, with the false-positive detection too.
  graph.UpsertNode(  // 0.1 m in z, sigma 0.025 m: normalized 4
      WithCovariance(ObjectNode(203, kDrive, 2, "bench", {0, 0, 0.1},
                                {{0, 0, 1}, {1, 0, 1}, {2, 0, 1}, {2, 0, 2}}),
                     Eigen::Vector3d(0.0004, 0.0004, 0.000625).asDiagonal()));
  if (other_keyframe) {
    KeyframeAttributes keyframe;
    keyframe.timestamp_ns = Timestamp(0);
    keyframe.session = kOther;
    graph.UpsertNode(Node(150, keyframe));
  }
  // Another session's object, far from everything.
  graph.UpsertNode(ObjectNode(204, kOther, 3, "tree", {60, 60, 0}, {}));
  const auto store = MapStore::Create(dir.string());
  store->Commit(graph, {"run", "drive"});
}

class EvalObjectsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    WriteSequence(seq_);
    WriteMap(map_);
  }

  CliResult Eval(std::vector<std::string> extra) {
    std::vector<std::string> args = {"eval",        "objects", "--map",
                                     map_.string(), "--gt",    (seq_ / "objects_gt.json").string()};
    args.insert(args.end(), extra.begin(), extra.end());
    return RunCli(args);
  }

  json EvalJson(std::vector<std::string> extra) {
    extra.push_back("--json");
    const CliResult result = Eval(extra);
    EXPECT_EQ(result.code, 0) << result.err;
    return result.code == 0 ? json::parse(result.out) : json();
  }

  TempDir dir_;
  fs::path seq_ = dir_ / "seq";
  fs::path map_ = dir_ / "map";
};

TEST_F(EvalObjectsTest, MeasuresTheMapInTheGroundTruthFrame) {
  const json j = EvalJson({"--session", "drive"});
  ASSERT_FALSE(j.is_null());
  EXPECT_EQ(j["version"], 1);
  EXPECT_EQ(j["session"], "drive");
  EXPECT_EQ(j["sequence"], seq_.string());  // found beside objects_gt.json

  // The map frame was recovered from the keyframes and groundtruth.tum.
  EXPECT_EQ(j["alignment"]["mode"], "se3");
  EXPECT_EQ(j["alignment"]["pairs"], kFrames);
  EXPECT_LT(j["alignment"]["position_rmse_m"].get<double>(), 1e-9);

  EXPECT_EQ(j["gt_objects"], 4);
  EXPECT_EQ(j["estimated_objects"], 4);
  EXPECT_EQ(j["matched"], 3);
  EXPECT_EQ(j["duplicates"], 1);
  EXPECT_EQ(j["false_positives"], 0);
  EXPECT_EQ(j["missed"], 1);
  EXPECT_EQ(j["duplicate_objects"], json::array({202}));
  EXPECT_EQ(j["missed_gt_ids"], json::array({4}));
  EXPECT_NEAR(j["precision"].get<double>(), 0.75, 1e-12);
  EXPECT_NEAR(j["recall"].get<double>(), 0.75, 1e-12);
  EXPECT_EQ(j["visible"]["gt_objects"], 3);
  EXPECT_EQ(j["visible"]["matched"], 3);
  EXPECT_NEAR(j["visible"]["recall"].get<double>(), 1.0, 1e-12);
  // Detected in at least one observed frame: the visible objects.
  ASSERT_GE(j["visible"]["by_min_frames"].size(), 3u);
  EXPECT_EQ(j["visible"]["by_min_frames"][0]["min_frames"], 1);
  EXPECT_EQ(j["visible"]["by_min_frames"][0]["gt_objects"], 3);
  EXPECT_EQ(j["visible"]["by_min_frames"][0]["matched"], 3);
  EXPECT_NEAR(j["visible"]["by_min_frames"][0]["recall"].get<double>(), 1.0, 1e-12);
  EXPECT_NEAR(j["centre_error_m"]["median"].get<double>(), 0.2, 1e-6);
  EXPECT_NEAR(j["centre_error_m"]["rmse"].get<double>(), std::sqrt((0.04 + 0.09 + 0.01) / 3), 1e-6);

  // IoU of each match, against the library on the ground-truth-frame shapes.
  const std::vector<Eigen::Vector3d> offsets = {{0.2, 0, 0}, {0, 0.3, 0}, {0, 0, 0.1}};
  ASSERT_EQ(j["matches"].size(), 3u);
  for (size_t k = 0; k < 3; ++k) {
    const json& match = j["matches"][k];
    EXPECT_EQ(match["gt_id"], GtObjects()[k].id);
    objects::Ellipsoid moved = GtEllipsoid(GtObjects()[k]);
    moved.center += offsets[k];
    EXPECT_NEAR(match["iou"].get<double>(),
                objects::EllipsoidIoU(GtEllipsoid(GtObjects()[k]), moved), 1e-6);
    EXPECT_GT(match["iou"].get<double>(), 0.5);
  }
  EXPECT_EQ(j["matches"][0]["object_id"], 200);
  // The covariances, turned into the ground-truth frame by the alignment,
  // against the errors: normalized 2, 1 and 4; sigmas 0.5, 0.3, 0.025
  // against errors 0.2, 0.3, 0.1 (ranks 2 1 0 and 1 2 0: correlation 0.5).
  EXPECT_NEAR(j["matches"][0]["centre_sigma_m"].get<double>(), 0.5, 1e-9);
  const json& u = j["uncertainty"];
  EXPECT_EQ(u["matched_objects"], 3);
  EXPECT_NEAR(u["normalized_error_median"].get<double>(), 2.0, 1e-6);
  EXPECT_NEAR(u["within_3_sigma"].get<double>(), 2.0 / 3.0, 1e-12);
  EXPECT_EQ(u["ranked_objects"], 3);
  EXPECT_NEAR(u["rank_correlation"].get<double>(), 0.5, 1e-12);

  // Association over the 5 observed frames: instance 1 has 5 detections
  // (10 pairs), instance 2 has 3 (3), the bench 3 (3): 16 same-instance
  // pairs; the objects hold 10 + 1 + 0 + 3 of them, all correct.
  const json& a = j["association"];
  EXPECT_EQ(a["frames"], kFrames);
  EXPECT_EQ(a["detections"], 12);
  EXPECT_EQ(a["true_detections"], 11);
  EXPECT_EQ(a["assigned_detections"], 11);
  EXPECT_EQ(a["observations"], 12);
  EXPECT_EQ(a["unresolved_observations"], 0);
  EXPECT_EQ(a["pairs_same_instance"], 16.0);
  EXPECT_EQ(a["pairs_same_object"], 14.0);
  EXPECT_EQ(a["pairs_both"], 14.0);
  EXPECT_NEAR(a["precision"].get<double>(), 1.0, 1e-12);
  EXPECT_NEAR(a["recall"].get<double>(), 0.875, 1e-12);
  EXPECT_NEAR(a["f1"].get<double>(), 2 * 0.875 / 1.875, 1e-12);
  EXPECT_EQ(j["perception"]["frames_read"], kFrames);

  // Per class, sorted by name.
  ASSERT_EQ(j["classes"].size(), 3u);
  EXPECT_EQ(j["classes"][0]["class"], "bench");
  EXPECT_EQ(j["classes"][1]["class"], "car");
  EXPECT_EQ(j["classes"][1]["gt_objects"], 2);
  EXPECT_EQ(j["classes"][1]["estimated_objects"], 3);
  EXPECT_EQ(j["classes"][1]["duplicates"], 1);
  EXPECT_EQ(j["classes"][1]["visible_gt"], 2);
  EXPECT_EQ(j["classes"][2]["class"], "tree");
  EXPECT_EQ(j["classes"][2]["visible_gt"], 0);

  // By the closest approach to the keyframes (2.0 m apart from (0, 0) to
  // (8, 2)): car 1 2.9 m, the bench 5.2 m, car 2 12.4 m, the tree 32.1 m.
  ASSERT_EQ(j["by_range"].size(), 5u);
  const std::vector<int> gt_per_bin = {2, 1, 0, 1, 0};
  const std::vector<int> visible_per_bin = {2, 1, 0, 0, 0};
  for (size_t k = 0; k < 5; ++k) {
    EXPECT_EQ(j["by_range"][k]["gt_objects"], gt_per_bin[k]) << k;
    EXPECT_EQ(j["by_range"][k]["visible_gt"], visible_per_bin[k]) << k;
    EXPECT_EQ(j["by_range"][k]["matched_visible_gt"], visible_per_bin[k]) << k;
  }
  EXPECT_EQ(j["by_range"][3]["from_m"], 30.0);
  EXPECT_EQ(j["by_range"][3]["to_m"], 50.0);
  EXPECT_EQ(j["options"]["range_bins_m"], json::array({10.0, 20.0, 30.0, 50.0}));
}

TEST_F(EvalObjectsTest, OptionsChangeTheResult) {
  // All sessions: the other session's far object is a false positive.
  const json all = EvalJson({});
  EXPECT_EQ(all["estimated_objects"], 5);
  EXPECT_EQ(all["false_positives"], 1);
  EXPECT_EQ(all["false_positive_objects"], json::array({204}));
  EXPECT_TRUE(all["session"].is_null());

  // A tight gate drops the 0.3 m match: the duplicate (0.5 m) is too far too.
  const json tight = EvalJson({"--session", "drive", "--max-distance", "0.25"});
  EXPECT_EQ(tight["matched"], 2);
  EXPECT_EQ(tight["options"]["max_distance_m"], 0.25);
  // ... and it is missed as misplaced: the estimate holding its detections
  // is 0.3 m off.
  EXPECT_EQ(tight["visible"]["missed_causes"],
            json({{"unmapped", 0}, {"merged", 0}, {"misplaced", 1}, {"mislabelled", 0}}));
  ASSERT_EQ(tight["visible"]["missed"].size(), 1u);
  EXPECT_NEAR(tight["visible"]["missed"][0]["distance_m"].get<double>(), 0.3, 1e-6);

  // Other range bins: edges at 3 and 30 m, and fractional ones in the text.
  const CliResult fractional = Eval({"--session", "drive", "--range-bins", "2.5,12.25"});
  ASSERT_EQ(fractional.code, 0) << fractional.err;
  EXPECT_TRUE(Contains(fractional.out, "by range      0-2.5 m 0/0, 2.5-12.25 m 2/2, 12.25+ m 1/1"))
      << fractional.out;
  const json bins = EvalJson({"--session", "drive", "--range-bins", "3, 30"});
  ASSERT_EQ(bins["by_range"].size(), 3u);
  EXPECT_EQ(bins["by_range"][0]["gt_objects"], 1);  // car 1
  EXPECT_EQ(bins["by_range"][1]["gt_objects"], 2);  // the bench and car 2
  EXPECT_EQ(bins["by_range"][2]["gt_objects"], 1);  // the tree
  EXPECT_TRUE(bins["by_range"][2]["to_m"].is_null());

  // Visible in at least 4 frames: car 1 (5 frames) only.
  const json seen = EvalJson({"--session", "drive", "--min-visible-frames", "4"});
  EXPECT_EQ(seen["visible"]["gt_objects"], 1);
  EXPECT_EQ(seen["options"]["min_visible_frames"], 4);

  // Without alignment the map frame is far from the world: nothing matches.
  const json unaligned = EvalJson({"--session", "drive", "--align", "none"});
  EXPECT_EQ(unaligned["alignment"]["mode"], "none");
  EXPECT_EQ(unaligned["matched"], 0);

  // Without the sequence: no association figures.
  fs::rename(seq_ / "perception", dir_ / "perception-moved");
  const json blind = EvalJson({"--session", "drive"});
  EXPECT_TRUE(blind["association"].is_null());
  EXPECT_TRUE(blind["visible"].is_null());
  EXPECT_TRUE(blind["sequence"].is_null());
  EXPECT_EQ(blind["matched"], 3);
}

TEST_F(EvalObjectsTest, PrintsAReadableTable) {
  const CliResult result = Eval({"--session", "drive"});
  ASSERT_EQ(result.code, 0) << result.err;
  EXPECT_TRUE(Contains(result.out, "precision 0.750 (3/4)")) << result.out;
  EXPECT_TRUE(Contains(result.out, "recall 0.750 (3/4)")) << result.out;
  EXPECT_TRUE(Contains(result.out, "visible recall 1.000 (3/3)")) << result.out;
  EXPECT_TRUE(Contains(result.out, "missed visible 0: 0 unmapped")) << result.out;
  EXPECT_TRUE(Contains(result.out, "by frames     >= 1 3/3 (1.000), >= 2 ")) << result.out;
  const CliResult tight = Eval({"--session", "drive", "--max-distance", "0.25"});
  ASSERT_EQ(tight.code, 0) << tight.err;
  EXPECT_TRUE(Contains(tight.out,
                       "missed visible 1: 0 unmapped (0 seen in fewer than 3 observed frames), 0 "
                       "merged into another object's estimate, 1 misplaced (median 0.3 m off), 0 "
                       "mislabelled"))
      << tight.out;
  EXPECT_TRUE(Contains(result.out,
                       "by range      0-10 m 2/2, 10-20 m 1/1, 20-30 m 0/0, 30-50 m "
                       "0/0, 50+ m 0/0 visible objects matched"))
      << result.out;
  EXPECT_TRUE(Contains(result.out, "duplicates 1")) << result.out;
  EXPECT_TRUE(Contains(result.out, "alignment     se3")) << result.out;
  EXPECT_TRUE(Contains(result.out, "F1 0.9333")) << result.out;
  EXPECT_TRUE(Contains(result.out,
                       "uncertainty   sigma-error rank correlation 0.500 over 3 objects; "
                       "normalized error median 2.00, 66.7% within 3 sigma (3 matches)"))
      << result.out;
  EXPECT_TRUE(Contains(result.out, "bench")) << result.out;
}

TEST_F(EvalObjectsTest, BadInputGetsAClearError) {
  const auto fails_with = [&](std::vector<std::string> args, const std::string& needle) {
    const CliResult result = RunCli(args);
    EXPECT_NE(result.code, 0) << needle;
    EXPECT_TRUE(Contains(result.err, needle)) << result.err;
  };
  const std::string gt = (seq_ / "objects_gt.json").string();
  const std::string missing = (dir_ / "nope.json").string();
  fails_with({"eval", "objects", "--map", map_.string(), "--gt", missing},
             missing + ": no such file");
  WriteFile(dir_ / "bad.json", "{\"objects\": [");
  fails_with({"eval", "objects", "--map", map_.string(), "--gt", (dir_ / "bad.json").string()},
             "malformed JSON");
  fails_with({"eval", "objects", "--map", (dir_ / "nomap").string(), "--gt", gt},
             (dir_ / "nomap").string());
  fails_with({"eval", "objects", "--map", map_.string(), "--gt", gt, "--session", "nobody"},
             "no session 'nobody'");
  fails_with({"eval", "objects", "--map", map_.string(), "--gt", gt, "--max-distance", "0"},
             "--max-distance");
  fails_with({"eval", "objects", "--map", map_.string(), "--gt", gt, "--sequence",
              (dir_ / "nowhere").string()},
             (dir_ / "nowhere").string());
  fails_with({"eval", "objects", "--map", map_.string(), "--gt", gt, "--align", "sideways"},
             "--align");
  fails_with({"eval", "objects", "--map", map_.string(), "--gt", gt, "--range-bins", "20,10"},
             "--range-bins: edges must increase: edge 2 (10) after 20");
  fails_with({"eval", "objects", "--map", map_.string(), "--gt", gt, "--range-bins", "10,-5"},
             "--range-bins: must be a finite number of metres > 0, got '-5'");
  std::string many;
  for (int k = 1; k <= 1001; ++k) many += (k > 1 ? "," : "") + std::to_string(k);
  fails_with({"eval", "objects", "--map", map_.string(), "--gt", gt, "--range-bins", many},
             "--range-bins: at most 1000 edges, got 1001");
  // An explicit alignment needs a trajectory.
  WriteFile(dir_ / "alone" / "objects_gt.json", testing::ReadFile(gt));
  fails_with({"eval", "objects", "--map", map_.string(), "--gt",
              (dir_ / "alone" / "objects_gt.json").string(), "--align", "se3"},
             "needs a ground-truth trajectory");
  // A sequence that is not the one the map was made from.
  const fs::path elsewhere = dir_ / "elsewhere";
  WriteFile(elsewhere / "rig.yaml", RigYaml());
  WriteFile(elsewhere / "frames.csv", "frame,timestamp_ns,front,back\n0,5,a.png,b.png\n");
  fs::create_directories(elsewhere / "perception");
  fails_with(
      {"eval", "objects", "--map", map_.string(), "--gt", gt, "--sequence", elsewhere.string()},
      "a different sequence?");

  // Keyframes of two sessions: the alignment needs the session.
  const fs::path merged = dir_ / "merged";
  WriteMap(merged, /*other_keyframe=*/true);
  fails_with({"eval", "objects", "--map", merged.string(), "--gt", gt},
             "keyframes belong to 2 sessions");
  EXPECT_EQ(
      RunCli({"eval", "objects", "--map", merged.string(), "--gt", gt, "--session", "drive"}).code,
      0);

  // A map without objects.
  const fs::path empty = dir_ / "empty";
  {
    SceneGraph graph;
    SessionAttributes session;
    session.name = "s";
    graph.UpsertNode(Node(5, session));
    MapStore::Create(empty.string())->Commit(graph, {"run", "s"});
  }
  fails_with({"eval", "objects", "--map", empty.string(), "--gt", gt}, "has no objects");
}

TEST(EvalObjectsGtMapTest, TheGroundTruthMapScoresPerfectly) {
  TempDir dir;
  const fs::path seq = dir / "seq";
  const fs::path map = dir / "map";
  const CliResult synth = RunCli({"synth", "--out", seq.string(), "--no-images", "--frames", "30",
                                  "--gt-map", map.string(), "--keyframe-every", "3",
                                  "--gt-points-per-keyframe", "50", "--embedding-dim", "16"});
  ASSERT_EQ(synth.code, 0) << synth.err;
  const CliResult result = RunCli({"eval", "objects", "--map", map.string(), "--gt",
                                   (seq / "objects_gt.json").string(), "--json"});
  ASSERT_EQ(result.code, 0) << result.err;
  const json j = json::parse(result.out);
  EXPECT_GT(j["gt_objects"].get<int>(), 10);
  EXPECT_EQ(j["estimated_objects"], j["gt_objects"]);
  EXPECT_EQ(j["matched"], j["gt_objects"]);
  EXPECT_EQ(j["precision"], 1.0);
  EXPECT_EQ(j["recall"], 1.0);
  EXPECT_EQ(j["duplicates"], 0);
  EXPECT_LT(j["centre_error_m"]["max"].get<double>(), 1e-6);
  EXPECT_GT(j["iou"]["min"].get<double>(), 0.999);
  EXPECT_EQ(j["alignment"]["mode"], "se3");  // keyframes on groundtruth.tum
  EXPECT_LT(j["alignment"]["position_rmse_m"].get<double>(), 1e-6);
  EXPECT_TRUE(j["association"].is_null());  // no perception without images
  for (const json& match : j["matches"]) EXPECT_EQ(match["label"], match["class"]);
}

}  // namespace
}  // namespace mcoo::cli
