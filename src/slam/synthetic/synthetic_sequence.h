#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>

#include "slam/rig/rig_presets.h"
#include "slam/synthetic/drive.h"
#include "slam/synthetic/perception_sim.h"
#include "slam/synthetic/renderer.h"
#include "slam/synthetic/world.h"

namespace mcoo::synthetic {

// Everything `mcoo synth` needs to write a native sequence folder (see
// docs/synthetic.md for the files and their frames of reference).
struct SynthOptions {
  std::filesystem::path out_dir;  // the sequence folder to write
  // One seed for the town, the route, the sensor noise and the perception
  // errors; it overrides the seeds inside the option structs below.
  uint64_t seed = 1;
  RigPresetOptions rig;  // preset, lens model and resolution
  WorldOptions world;
  DriveOptions drive;  // frame count, rate and speed
  RenderOptions render;
  PerceptionSimOptions perception;  // error rates and detectability threshold
  bool write_perception = true;     // perception/<frame>.json
  // images/, frames.csv and perception/ (perception comes from the rendered
  // instance ids); false writes only synth.json, rig.yaml and the ground truth.
  bool write_images = true;
  bool write_instance_ids = false;  // instances/<camera>/<frame>.png: 16-bit instance ids, 0 = none
  std::string image_format = "png";  // "png" (lossless) or "jpg"
  int jpeg_quality = 95;             // for image_format "jpg"

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

struct SynthSummary {
  std::filesystem::path out_dir;
  int frames = 0;
  int cameras = 0;
  int width = 0;
  int height = 0;
  size_t objects = 0;
  size_t object_classes = 0;   // distinct classes among the objects
  TrajectoryStats trajectory;  // path length, loops, revisits
  PerceptionStats perception;  // what the error injection produced
  double seconds = 0.0;        // wall time of the whole run
};

// The options with `seed` copied into the world, drive and perception seeds,
// as WriteSyntheticSequence uses them: build the same world and drive from it.
SynthOptions ResolveSynthSeeds(const SynthOptions& options);

// Called after each written frame with (frames done, frames total).
using SynthProgress = std::function<void(int, int)>;

// Renders the sequence to options.out_dir, streaming frame by frame (memory
// does not grow with the frame count). The folder must be absent, empty, or
// an earlier sequence (rig.yaml + frames.csv, or synth.json), whose generated
// files are replaced; anything else is refused with an InputError, as are
// bad options. Deterministic: the same options give byte-identical files.
SynthSummary WriteSyntheticSequence(const SynthOptions& options,
                                    const SynthProgress& progress = {});

// The ground-truth documents, also used by tests: objects_gt.json (each
// object's bounding ellipsoid in the world frame) and roads.json (segments
// as polylines with widths, intersections with their types). With
// `embeddings` of a dimension > 0, each object also carries its instance
// embedding ("embedding", the vector its detections' embeddings are drawn
// around; see DetectionEmbeddingOptions).
std::string ObjectsGroundTruthJson(const SyntheticWorld& world,
                                   const DetectionEmbeddingOptions& embeddings = {});
std::string RoadsJson(const RoadNetwork& roads);

}  // namespace mcoo::synthetic
