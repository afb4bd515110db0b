#include <filesystem>
#include <map>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "graph/trajectory/trajectory_io.h"
#include "graph/util/error.h"
#include "slam/rig/rig_io.h"
#include "slam/rig/rig_presets.h"
#include "slam/sequence/perception.h"
#include "slam/sequence/sequence.h"
#include "slam/synthetic/synthetic_sequence.h"
#include "test_util.h"

namespace mcoo::synthetic {
namespace {

namespace fs = std::filesystem;
using ::mcoo::testing::ReadFile;
using ::mcoo::testing::TempDir;
using ::mcoo::testing::WriteFile;
using nlohmann::json;

SynthOptions SmallSequence(const fs::path& out, int frames, int width, int height) {
  SynthOptions options;
  options.out_dir = out;
  options.drive.frames = frames;
  options.rig.width = width;
  options.rig.height = height;
  options.render.threads = 2;
  return options;
}

TEST(SyntheticSequenceTest, OpenSequenceReadsTheWrittenFolder) {
  TempDir dir;
  SynthOptions options = SmallSequence(dir / "seq", 6, 128, 96);
  int progress_calls = 0;
  const SynthSummary summary = WriteSyntheticSequence(options, [&](int done, int total) {
    ++progress_calls;
    EXPECT_EQ(total, 6);
    EXPECT_EQ(done, progress_calls);
  });
  EXPECT_EQ(progress_calls, 6);
  EXPECT_EQ(summary.frames, 6);
  EXPECT_EQ(summary.cameras, 4);
  EXPECT_GT(summary.objects, 100u);

  const std::unique_ptr<SequenceReader> reader = OpenSequence(dir / "seq");
  EXPECT_EQ(reader->format(), SequenceFormat::kNative);
  ASSERT_EQ(reader->size(), 6u);
  ASSERT_EQ(reader->rig().size(), 4u);
  EXPECT_EQ(reader->rig().camera(0).name, "front");
  ASSERT_TRUE(reader->ground_truth().has_value());
  int frames = 0;
  int64_t detections = 0;
  while (std::optional<MultiFrame> frame = reader->Next()) {
    EXPECT_EQ(frame->frame, frames);
    EXPECT_EQ(frame->timestamp_ns, frames * 100'000'000LL);
    ASSERT_TRUE(frame->complete());
    EXPECT_EQ(frame->images[0].cols, 128);
    EXPECT_EQ(frame->images[0].rows, 96);
    ASSERT_TRUE(frame->perception.has_value());
    ASSERT_EQ(frame->perception->cameras.size(), 4u);
    for (const CameraPerception& camera : frame->perception->cameras) {
      EXPECT_GE(camera.camera_index, 0);
      detections += static_cast<int64_t>(camera.detections.size());
    }
    ++frames;
  }
  EXPECT_EQ(frames, 6);
  EXPECT_GT(detections, 20);
  EXPECT_TRUE(reader->issues().empty()) << reader->issues().front().ToString();

  const Trajectory truth = ReadTrajectory((dir / "seq" / "groundtruth.tum").string());
  ASSERT_EQ(truth.size(), 6u);
  EXPECT_EQ(truth.poses[3].timestamp_ns, 300'000'000);
  EXPECT_NEAR(truth.poses[3].world_from_body.translation.z(), 1.6, 0.02);
}

// The acid test of frames and calibration: with perfect perception, every
// object's ground-truth centre, projected with the ground-truth pose through
// the rig read back from rig.yaml, falls inside its detection box.
TEST(SyntheticSequenceTest, ObjectCentresProjectIntoTheirDetectionBoxes) {
  TempDir dir;
  SynthOptions options = SmallSequence(dir / "seq", 4, 320, 240);
  options.perception.errors = PerceptionErrorOptions::None();
  WriteSyntheticSequence(options);
  const fs::path seq = dir / "seq";
  const Rig rig = ReadRigYaml(seq / "rig.yaml");
  const Trajectory truth = ReadTrajectory((seq / "groundtruth.tum").string());
  const json objects = json::parse(ReadFile(seq / "objects_gt.json"));
  struct Box3 {
    Eigen::Vector3d center;
    Eigen::Vector3d semi_axes;
    Eigen::Quaterniond rotation;
  };
  std::map<int64_t, Box3> boxes;
  for (const json& object : objects["objects"]) {
    const json& q = object["rotation"];
    boxes[object["id"].get<int64_t>()] = {
        Eigen::Vector3d(object["center"][0], object["center"][1], object["center"][2]),
        Eigen::Vector3d(object["semi_axes"][0], object["semi_axes"][1], object["semi_axes"][2]),
        Eigen::Quaterniond(q[3].get<double>(), q[0].get<double>(), q[1].get<double>(),
                           q[2].get<double>())};
  }
  int checked = 0;
  int inside = 0;
  int unoccluded = 0;
  for (int f = 0; f < 4; ++f) {
    const FramePerception perception =
        ReadPerceptionJson(seq / "perception" / PerceptionFileName(f));
    for (const CameraPerception& camera : perception.cameras) {
      const std::optional<size_t> index = rig.FindCamera(camera.camera);
      ASSERT_TRUE(index.has_value());
      const RigCamera& rig_camera = rig.camera(*index);
      const Rigid3d cam_from_world =
          (truth.poses[f].world_from_body * rig_camera.body_from_cam).Inverse();
      for (const Detection& d : camera.detections) {
        ASSERT_TRUE(d.gt && d.gt->instance_id);
        const double width = d.bbox[2] - d.bbox[0];
        const double height = d.bbox[3] - d.bbox[1];
        const bool at_border = d.bbox[0] < 1 || d.bbox[1] < 1 || d.bbox[2] > 318 || d.bbox[3] > 238;
        if (width < 8 || height < 8 || at_border) continue;
        const Box3& box = boxes.at(*d.gt->instance_id);
        const auto pixel = rig_camera.model->Project(cam_from_world * box.center);
        ASSERT_TRUE(pixel.has_value());
        ++checked;
        const bool in_box = pixel->x() >= d.bbox[0] - 1 && pixel->x() <= d.bbox[2] + 1 &&
                            pixel->y() >= d.bbox[1] - 1 && pixel->y() <= d.bbox[3] + 1;
        if (in_box) ++inside;
        // Where most of the object is visible (its detection box covers at
        // least half of the box of its projected 3D corners), always.
        double u0 = 1e9, v0 = 1e9, u1 = -1e9, v1 = -1e9;
        bool projectable = true;
        for (int corner = 0; corner < 8; ++corner) {
          const Eigen::Vector3d local((corner & 1 ? 1 : -1) * box.semi_axes.x(),
                                      (corner & 2 ? 1 : -1) * box.semi_axes.y(),
                                      (corner & 4 ? 1 : -1) * box.semi_axes.z());
          const auto p =
              rig_camera.model->Project(cam_from_world * (box.center + box.rotation * local));
          if (!p) {
            projectable = false;
            break;
          }
          u0 = std::min(u0, p->x());
          v0 = std::min(v0, p->y());
          u1 = std::max(u1, p->x());
          v1 = std::max(v1, p->y());
        }
        if (projectable && width * height >= 0.5 * (u1 - u0) * (v1 - v0)) {
          ++unoccluded;
          EXPECT_TRUE(in_box) << d.label << " " << *d.gt->instance_id << " frame " << f << " "
                              << camera.camera;
        }
      }
    }
  }
  ASSERT_GT(checked, 60);
  EXPECT_GT(unoccluded, 30);
  EXPECT_GE(inside, 0.9 * checked) << inside << " of " << checked;
}

TEST(SyntheticSequenceTest, SameSeedGivesByteIdenticalFiles) {
  TempDir dir;
  SynthOptions options = SmallSequence(dir / "a", 3, 96, 72);
  options.seed = 7;
  WriteSyntheticSequence(options);
  options.out_dir = dir / "b";
  options.render.threads = 1;  // thread count must not matter
  WriteSyntheticSequence(options);
  options.out_dir = dir / "c";
  options.seed = 8;
  WriteSyntheticSequence(options);
  int compared = 0;
  for (const auto& entry : fs::recursive_directory_iterator(dir / "a")) {
    if (!entry.is_regular_file()) continue;
    const fs::path relative = fs::relative(entry.path(), dir / "a");
    ASSERT_TRUE(fs::exists(dir / "b" / relative)) << relative;
    EXPECT_EQ(ReadFile(entry.path()), ReadFile(dir / "b" / relative)) << relative;
    ++compared;
  }
  EXPECT_GE(compared, 3 * 4 + 3 + 6);
  EXPECT_NE(ReadFile(dir / "a" / "images" / "front" / "000001.png"),
            ReadFile(dir / "c" / "images" / "front" / "000001.png"));
  EXPECT_NE(ReadFile(dir / "a" / "objects_gt.json"), ReadFile(dir / "c" / "objects_gt.json"));
}

TEST(SyntheticSequenceTest, RigPresetsRoundTripThroughRigYaml) {
  TempDir dir;
  for (const std::string& preset : RigPresetNames()) {
    for (const std::string model : {"mei", "kb", "ds", "eucm", "pinhole"}) {
      RigPresetOptions options;
      options.preset = preset;
      options.model = model;
      options.width = 320;
      options.height = 240;
      const Rig rig = MakeRigPreset(options);
      WriteRigYaml(rig, dir / "rig.yaml");
      const Rig read = ReadRigYaml(dir / "rig.yaml");
      ASSERT_EQ(read.size(), rig.size()) << preset << " " << model;
      for (size_t c = 0; c < rig.size(); ++c) {
        EXPECT_EQ(read.camera(c).name, rig.camera(c).name);
        EXPECT_EQ(read.camera(c).model->Name(), rig.camera(c).model->Name());
        ASSERT_EQ(read.camera(c).model->intrinsics().size(),
                  rig.camera(c).model->intrinsics().size());
        for (size_t k = 0; k < rig.camera(c).model->intrinsics().size(); ++k) {
          EXPECT_NEAR(read.camera(c).model->intrinsics()[k], rig.camera(c).model->intrinsics()[k],
                      1e-9);
        }
        EXPECT_NEAR(
            (read.camera(c).body_from_cam.ToMatrix() - rig.camera(c).body_from_cam.ToMatrix())
                .norm(),
            0.0, 1e-9);
      }
    }
  }
  // And the one a sequence carries is the preset it was made with.
  SynthOptions options = SmallSequence(dir / "seq", 1, 64, 48);
  options.rig.preset = "surround6";
  options.rig.model = "ds";
  WriteSyntheticSequence(options);
  const Rig written = ReadRigYaml(dir / "seq" / "rig.yaml");
  const Rig preset = MakeRigPreset(options.rig);
  ASSERT_EQ(written.size(), 6u);
  EXPECT_EQ(written.camera(2).model->Name(), preset.camera(2).model->Name());
  EXPECT_EQ(written.camera(5).name, preset.camera(5).name);
}

TEST(SyntheticSequenceTest, GroundTruthFiles) {
  TempDir dir;
  SynthOptions options = SmallSequence(dir / "seq", 2, 64, 48);
  options.write_instance_ids = true;
  WriteSyntheticSequence(options);
  const json objects = json::parse(ReadFile(dir / "seq" / "objects_gt.json"));
  ASSERT_GT(objects["objects"].size(), 100u);
  std::set<std::string> classes;
  for (const json& object : objects["objects"]) {
    EXPECT_TRUE(object["id"].is_number_integer());
    classes.insert(object["class"].get<std::string>());
    EXPECT_EQ(object["center"].size(), 3u);
    EXPECT_EQ(object["semi_axes"].size(), 3u);
    EXPECT_EQ(object["rotation"].size(), 4u);
    EXPECT_TRUE(object["road_segment"].is_number_integer());
    EXPECT_GT(object["semi_axes"][2].get<double>(), 0.0);
  }
  EXPECT_GE(classes.size(), 12u);
  const json roads = json::parse(ReadFile(dir / "seq" / "roads.json"));
  std::set<std::string> types;
  for (const json& node : roads["intersections"]) types.insert(node["type"].get<std::string>());
  EXPECT_TRUE(types.count("4-way"));
  EXPECT_TRUE(types.count("T"));
  for (const json& segment : roads["segments"]) {
    EXPECT_GE(segment["polyline"].size(), 2u);
    EXPECT_GT(segment["width_m"].get<double>(), 5.0);
  }
  const json meta = json::parse(ReadFile(dir / "seq" / "synth.json"));
  EXPECT_TRUE(meta["complete"].get<bool>());
  EXPECT_TRUE(fs::exists(dir / "seq" / "instances" / "front" / "000001.png"));
}

TEST(SyntheticSequenceTest, RefusesToOverwriteOtherFolders) {
  TempDir dir;
  WriteFile(dir / "notes" / "todo.txt", "keep me");
  SynthOptions options = SmallSequence(dir / "notes", 1, 32, 24);
  try {
    WriteSyntheticSequence(options);
    FAIL() << "overwrote a folder that is not a sequence";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("refusing"), std::string::npos) << e.what();
  }
  EXPECT_EQ(ReadFile(dir / "notes" / "todo.txt"), "keep me");

  // An earlier sequence is replaced, stale frames included.
  options = SmallSequence(dir / "seq", 3, 32, 24);
  WriteSyntheticSequence(options);
  ASSERT_TRUE(fs::exists(dir / "seq" / "images" / "front" / "000002.png"));
  WriteFile(dir / "seq" / "README.txt", "mine");
  options.drive.frames = 2;
  WriteSyntheticSequence(options);
  EXPECT_FALSE(fs::exists(dir / "seq" / "images" / "front" / "000002.png"));
  EXPECT_TRUE(fs::exists(dir / "seq" / "README.txt"));
  EXPECT_EQ(OpenSequence(dir / "seq")->size(), 2u);

  options.image_format = "bmp";
  EXPECT_THROW(WriteSyntheticSequence(options), InputError);
}

}  // namespace
}  // namespace mcoo::synthetic
