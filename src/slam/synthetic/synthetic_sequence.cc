#include "slam/synthetic/synthetic_sequence.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <set>
#include <system_error>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "graph/trajectory/trajectory_io.h"
#include "graph/util/error.h"
#include "slam/rig/rig_io.h"
#include "slam/sequence/native_sequence.h"
#include "slam/sequence/perception.h"
#include "slam/synthetic/gt_scene_graph.h"
#include "slam/synthetic/object_catalog.h"
#include "slam/synthetic/parallel.h"
#include "slam/synthetic/synthetic_math.h"

namespace mcoo::synthetic {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;

// Files and folders a synthetic sequence consists of; only these are removed
// when an earlier sequence is overwritten.
const char* const kGeneratedFiles[] = {"rig.yaml",        "frames.csv", "groundtruth.tum",
                                       "objects_gt.json", "roads.json", "synth.json"};
const char* const kGeneratedFolders[] = {"images", "perception", "instances"};

Json Vec(const Eigen::Vector3d& v) { return Json::array({v.x(), v.y(), v.z()}); }
Json Vec(const Eigen::Vector2d& v) { return Json::array({v.x(), v.y()}); }

void WriteText(const fs::path& path, const std::string& text) {
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  if (!file) ThrowInputError(path.string(), "cannot open for writing");
  file << text;
  if (!file.flush()) ThrowInputError(path.string(), "write failed");
}

bool IsFile(const fs::path& path) {
  std::error_code error;
  return fs::is_regular_file(path, error);
}

// Makes `dir` ready: creates it, or clears an earlier sequence; refuses a
// folder with other content.
void PrepareOutputFolder(const fs::path& dir) {
  std::error_code error;
  if (fs::exists(dir, error)) {
    if (!fs::is_directory(dir, error)) {
      ThrowInputError(dir.string(), "exists and is not a folder");
    }
    const bool empty = fs::is_empty(dir, error);
    const bool sequence =
        (IsFile(dir / "rig.yaml") && IsFile(dir / "frames.csv")) || IsFile(dir / "synth.json");
    if (!empty && !sequence) {
      ThrowInputError(dir.string(),
                      "exists, is not empty and is not a sequence folder (no rig.yaml + frames.csv "
                      "or synth.json); refusing to overwrite it");
    }
    if (sequence) {
      for (const char* name : kGeneratedFolders) {
        fs::remove_all(dir / name, error);
        if (error) ThrowInputError((dir / name).string(), "cannot remove: " + error.message());
      }
      for (const char* name : kGeneratedFiles) {
        fs::remove(dir / name, error);
        if (error) ThrowInputError((dir / name).string(), "cannot remove: " + error.message());
      }
    }
  }
  fs::create_directories(dir, error);
  if (error) ThrowInputError(dir.string(), "cannot create folder: " + error.message());
}

Json ErrorsJson(const PerceptionErrorOptions& errors) {
  return {{"miss_rate", errors.miss_rate},
          {"false_positive_rate", errors.false_positive_rate},
          {"label_confusion_rate", errors.label_confusion_rate},
          {"track_switch_rate", errors.track_switch_rate},
          {"track_swap_rate", errors.track_swap_rate},
          {"contour_noise_px", errors.contour_noise_px},
          {"bbox_noise_px", errors.bbox_noise_px},
          {"truncation_rate", errors.truncation_rate}};
}

Json StatsJson(const PerceptionStats& stats) {
  auto rate = [](int64_t count, int64_t total) {
    return total > 0 ? static_cast<double>(count) / static_cast<double>(total) : 0.0;
  };
  return {{"images", stats.images},
          {"detectable", stats.detectable},
          {"detections", stats.detections},
          {"missed", stats.missed},
          {"false_positives", stats.false_positives},
          {"label_confusions", stats.label_confusions},
          {"track_continuations", stats.track_continuations},
          {"track_switches", stats.track_switches},
          {"swap_candidates", stats.swap_candidates},
          {"track_swaps", stats.track_swaps},
          {"border_touching", stats.border_touching},
          {"truncated", stats.truncated},
          {"embeddings", stats.embeddings},
          {"miss_rate", rate(stats.missed, stats.detectable)},
          {"false_positive_rate", rate(stats.false_positives, stats.images)},
          {"label_confusion_rate", rate(stats.label_confusions, stats.detectable - stats.missed)},
          {"track_switch_rate", rate(stats.track_switches, stats.track_continuations)},
          {"track_swap_rate", rate(stats.track_swaps, stats.swap_candidates)},
          {"truncation_rate", rate(stats.truncated, stats.border_touching)}};
}

// synth.json: how the folder was made (no wall times, so reruns are identical).
std::string MetadataJson(const SynthOptions& options, const Rig& rig, const SyntheticWorld& world,
                         bool complete, const SynthSummary* summary) {
  Json cameras = Json::array();
  for (const RigCamera& camera : rig.cameras()) cameras.push_back(camera.name);
  Json document = {
      {"generator", "mcoo synth"},
      {"format_version", 1},
      {"complete", complete},
      {"seed", options.seed},
      {"rig",
       {{"preset", options.rig.preset},
        {"model", rig.camera(0).model->Name()},
        {"width", options.rig.width},
        {"height", options.rig.height},
        {"cameras", cameras}}},
      {"frames", options.drive.frames},
      {"rate_hz", options.drive.rate_hz},
      {"speed_mps", options.drive.speed_mps},
      {"images", options.write_images},
      {"image_format", options.image_format},
      {"motion_blur", options.render.motion_blur},
      {"world_frame", "x east, y north, z up, metres; road surface at z = 0"},
      {"body_frame", "x forward, y left, z up; origin above the road surface"},
      {"body_height_m", options.drive.body_height_m},
      {"objects", world.objects().size()},
      {"perception",
       {{"written", options.write_perception},
        {"min_area_px", options.perception.min_area_px},
        {"errors", ErrorsJson(options.perception.errors)}}},
  };
  if (options.perception.embeddings.dimension > 0) {
    const DetectionEmbeddingOptions& embeddings = options.perception.embeddings;
    document["perception"]["embeddings"] = {{"model", kSyntheticEmbeddingModelName},
                                            {"dimension", embeddings.dimension},
                                            {"instance_spread", embeddings.instance_spread},
                                            {"view_spread", embeddings.view_spread}};
  }
  if (summary != nullptr) {
    document["trajectory"] = {
        {"path_length_m", summary->trajectory.path_length_m},
        {"loop_count", summary->trajectory.loop_count},
        {"same_direction_revisits", summary->trajectory.same_direction_revisits},
        {"opposite_direction_revisits", summary->trajectory.opposite_direction_revisits}};
    document["perception"]["produced"] = StatsJson(summary->perception);
  }
  return document.dump(2) + "\n";
}

}  // namespace

void SynthOptions::Check() const {
  if (out_dir.empty()) ThrowInputError("out_dir", "no output folder given");
  if (image_format != "png" && image_format != "jpg") {
    ThrowInputError("image_format", "must be png or jpg, got '" + image_format + "'");
  }
  if (jpeg_quality < 1 || jpeg_quality > 100) {
    ThrowInputError("jpeg_quality", "must be in [1, 100]");
  }
  rig.Check();
  world.Check();
  drive.Check();
  render.Check();
  perception.Check();
}

std::string ObjectsGroundTruthJson(const SyntheticWorld& world,
                                   const DetectionEmbeddingOptions& embeddings) {
  Json objects = Json::array();
  for (const WorldObject& object : world.objects()) {
    const Eigen::Quaterniond& q = object.rotation;
    Json entry = {{"id", object.id},
                  {"class", object.class_name},
                  {"center", Vec(object.center)},
                  {"semi_axes", Vec(object.semi_axes)},
                  {"rotation", {q.x(), q.y(), q.z(), q.w()}},
                  {"road_segment", object.road_segment},
                  {"on_road", object.on_road}};
    if (embeddings.dimension > 0) {
      Json vector = Json::array();
      for (const float value :
           SyntheticInstanceEmbedding(object.class_name, object.id, embeddings.world_seed,
                                      embeddings.dimension, embeddings.instance_spread)) {
        vector.push_back(std::round(static_cast<double>(value) * 1e5) / 1e5);
      }
      entry["embedding"] = std::move(vector);
    }
    objects.push_back(std::move(entry));
  }
  Json classes = Json::array();
  for (const ObjectClass& object_class : ObjectClasses()) classes.push_back(object_class.name);
  const Json document = {
      {"frame", "world"},
      {"ellipsoid",
       "inscribed in the object's tight oriented bounding box; rotation is "
       "world_from_object [qx, qy, qz, qw], semi_axes along the object's x (length), "
       "y, z"},
      {"classes", classes},
      {"objects", objects}};
  return document.dump(1) + "\n";
}

std::string RoadsJson(const RoadNetwork& roads) {
  Json segments = Json::array();
  for (const RoadSegment& segment : roads.segments()) {
    Json polyline = Json::array();
    for (const Eigen::Vector2d& point : segment.polyline) polyline.push_back(Vec(point));
    segments.push_back({{"id", segment.id},
                        {"name", segment.name},
                        {"from", segment.from},
                        {"to", segment.to},
                        {"polyline", polyline},
                        {"width_m", segment.width_m},
                        {"lanes", 2}});
  }
  Json intersections = Json::array();
  for (const Intersection& node : roads.intersections()) {
    intersections.push_back({{"id", node.id},
                             {"type", std::string(IntersectionTypeName(node.type))},
                             {"position", Vec(node.position)},
                             {"segments", node.segments}});
  }
  const RoadNetworkOptions& options = roads.options();
  const Json document = {{"frame", "world"},
                         {"lane_width_m", options.lane_width_m},
                         {"sidewalk_width_m", options.sidewalk_width_m},
                         {"kerb_height_m", options.kerb_height_m},
                         {"traffic", "right-hand"},
                         {"segments", segments},
                         {"intersections", intersections}};
  return document.dump(1) + "\n";
}

SynthOptions ResolveSynthSeeds(const SynthOptions& requested) {
  SynthOptions options = requested;
  options.world.seed = options.seed;
  options.drive.seed = options.seed;
  options.perception.seed = Mix64(options.seed, 0x7065726365ULL);  // "perce"
  options.perception.embeddings.world_seed = options.seed;
  return options;
}

SynthSummary WriteSyntheticSequence(const SynthOptions& requested, const SynthProgress& progress) {
  const auto start_time = std::chrono::steady_clock::now();
  SynthOptions options = ResolveSynthSeeds(requested);
  if (!options.write_images) options.write_perception = false;
  options.Check();
  const fs::path& out = options.out_dir;
  PrepareOutputFolder(out);

  const Rig rig = MakeRigPreset(options.rig);
  const SyntheticWorld world(options.world);
  const Drive drive(world.roads(), options.drive);
  // Without images the renderer (and its ray cache) is not needed.
  std::unique_ptr<Renderer> renderer;
  if (options.write_images) {
    renderer = std::make_unique<Renderer>(world, rig, options.render,
                                          Mix64(options.seed, 0x72656e646572ULL));
  }
  std::vector<std::string> labels;
  for (const WorldObject& object : world.objects()) labels.push_back(object.class_name);
  PerceptionSimulator perception(rig, labels, options.perception);

  // Files known before rendering.
  WriteText(out / "synth.json", MetadataJson(options, rig, world, false, nullptr));
  WriteRigYaml(rig, out / "rig.yaml");
  WriteText(out / "roads.json", RoadsJson(world.roads()));
  WriteText(out / "objects_gt.json", ObjectsGroundTruthJson(world, options.perception.embeddings));
  Trajectory ground_truth;
  ground_truth.source = "mcoo synth";
  for (const DriveFrame& frame : drive.frames()) {
    ground_truth.poses.push_back({frame.timestamp_ns, frame.world_from_body});
  }
  WriteTrajectory((out / "groundtruth.tum").string(), ground_truth, TrajectoryFormat::kTum);

  std::error_code error;
  for (const RigCamera& camera : rig.cameras()) {
    if (!options.write_images) break;
    fs::create_directories(out / "images" / camera.name, error);
    if (options.write_instance_ids) fs::create_directories(out / "instances" / camera.name, error);
  }
  if (options.write_perception) fs::create_directories(out / "perception", error);
  if (error) ThrowInputError(out.string(), "cannot create sub-folders: " + error.message());

  const std::string extension = "." + options.image_format;
  // PNG with OpenCV's default run-length strategy: on noisy images it is
  // both smaller and 2-3x faster than deflate at level 1.
  std::vector<int> encode_params;
  if (options.image_format == "jpg") {
    encode_params = {cv::IMWRITE_JPEG_QUALITY, options.jpeg_quality};
  }
  const int frames = options.drive.frames;
  const int threads = WorkerCount(options.render.threads);
  const int samples = renderer ? renderer->ShutterSamples() : 1;
  std::vector<NativeFrameRow> rows;
  rows.reserve(frames);
  std::vector<CameraImage> images;
  for (int k = 0; options.write_images && k < frames; ++k) {
    const DriveFrame& frame = drive.frames()[k];
    const double time_s = k / options.drive.rate_hz;
    std::vector<Rigid3d> shutter;
    if (samples == 1) {
      shutter.push_back(frame.world_from_body);
    } else {
      for (int i = 0; i < samples; ++i) {
        const double offset = options.render.exposure_s * ((i + 0.5) / samples - 0.5);
        shutter.push_back(drive.PoseAt(time_s + offset));
      }
    }
    renderer->Render(k, time_s, shutter, &images);

    char name[32];
    std::snprintf(name, sizeof(name), "%06d", k);
    NativeFrameRow row;
    row.frame = k;
    row.timestamp_ns = frame.timestamp_ns;
    for (const RigCamera& camera : rig.cameras()) {
      row.image_paths.push_back("images/" + camera.name + "/" + name + extension);
    }
    // Encode the images while the perception of this frame is computed.
    const int cameras = static_cast<int>(rig.size());
    ParallelFor(cameras + 1, threads, [&](int task) {
      if (task == cameras) {
        if (!options.write_perception) return;
        std::vector<cv::Mat> ids;
        ids.reserve(images.size());
        for (const CameraImage& image : images) ids.push_back(image.instance_ids);
        const FramePerception detections = perception.Process(k, frame.timestamp_ns, ids);
        WritePerceptionJson(detections, out / "perception" / PerceptionFileName(k));
        return;
      }
      const fs::path path = out / row.image_paths[task];
      if (!cv::imwrite(path.string(), images[task].color, encode_params)) {
        ThrowInputError(path.string(), "cannot write image");
      }
      if (options.write_instance_ids) {
        cv::Mat ids16;
        images[task].instance_ids.convertTo(ids16, CV_16U);  // -1 saturates to 0 = none
        const fs::path id_path =
            out / "instances" / rig.camera(task).name / (std::string(name) + ".png");
        if (!cv::imwrite(id_path.string(), ids16)) {
          ThrowInputError(id_path.string(), "cannot write image");
        }
      }
    });
    rows.push_back(std::move(row));
    if (progress) progress(k + 1, frames);
  }
  if (options.write_images) WriteFramesCsv(out / "frames.csv", rig, rows);

  SynthSummary summary;
  summary.out_dir = out;
  summary.frames = frames;
  summary.cameras = static_cast<int>(rig.size());
  summary.width = options.rig.width;
  summary.height = options.rig.height;
  summary.objects = world.objects().size();
  std::set<std::string> classes;
  for (const WorldObject& object : world.objects()) classes.insert(object.class_name);
  summary.object_classes = classes.size();
  std::vector<Rigid3d> poses;
  for (const DriveFrame& frame : drive.frames()) poses.push_back(frame.world_from_body);
  summary.trajectory = AnalyzeTrajectory(poses);
  summary.perception = perception.stats();
  WriteText(out / "synth.json", MetadataJson(options, rig, world, true, &summary));
  summary.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_time).count();
  return summary;
}

}  // namespace mcoo::synthetic
