#pragma once

// Short synthetic sequences for the SLAM pipeline tests, rendered once per
// build tree and shared by the test processes (ctest runs each test case in
// its own process, possibly in parallel: a file lock serializes rendering).

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "slam/synthetic/synthetic_sequence.h"

namespace mcoo::testing {

// Bump when what the generator writes changes, so build trees re-render
// (2: rig.yaml says body_up; 3: objects_gt.json carries instance embeddings
// with detection embeddings).
constexpr const char* kSyntheticCacheVersion = "ok 3";

inline std::filesystem::path CachedSyntheticSequence(const std::string& name,
                                                     synthetic::SynthOptions options) {
  const std::filesystem::path root = std::filesystem::absolute("synthetic_cache");
  std::filesystem::create_directories(root);
  const std::filesystem::path dir = root / name;
  const std::filesystem::path done = root / (name + ".done");
  const int lock = ::open((root / (name + ".lock")).c_str(), O_CREAT | O_RDWR, 0644);
  if (lock >= 0) ::flock(lock, LOCK_EX);
  std::string stamp;
  if (std::ifstream in(done); in) std::getline(in, stamp);
  if (stamp != kSyntheticCacheVersion) {
    std::error_code ignored;
    std::filesystem::remove_all(dir, ignored);
    options.out_dir = dir;
    synthetic::WriteSyntheticSequence(options);
    std::ofstream(done) << kSyntheticCacheVersion << "\n";
  }
  if (lock >= 0) {
    ::flock(lock, LOCK_UN);
    ::close(lock);
  }
  return dir;
}

// The default surround rig (MEI fisheyes, 640x480) over `frames` frames.
inline std::filesystem::path Surround4Sequence(int frames) {
  synthetic::SynthOptions options;
  options.drive.frames = frames;
  options.write_perception = false;
  return CachedSyntheticSequence("surround4_" + std::to_string(frames), options);
}

inline std::filesystem::path PresetSequence(const std::string& preset, int frames) {
  synthetic::SynthOptions options;
  options.rig.preset = preset;
  options.drive.frames = frames;
  options.write_perception = false;
  return CachedSyntheticSequence(preset + "_" + std::to_string(frames), options);
}

// The default drive recorded at 2.5 Hz instead of 10: four times the motion
// between frames, up to 22 degrees of yaw and 3.2 m per frame through the
// first turn (frames 8-13).
inline std::filesystem::path FastMotionSequence(int frames) {
  synthetic::SynthOptions options;
  options.drive.frames = frames;
  options.drive.rate_hz = 2.5;
  options.write_perception = false;
  return CachedSyntheticSequence("surround4_fast_" + std::to_string(frames), options);
}

// The default rig with perfect simulated perception (detections, contours,
// tracks and view groups from the rendered instance ids).
inline std::filesystem::path Surround4PerceptionSequence(int frames) {
  synthetic::SynthOptions options;
  options.drive.frames = frames;
  options.write_perception = true;
  options.perception.errors = synthetic::PerceptionErrorOptions::None();
  return CachedSyntheticSequence("surround4_perception_" + std::to_string(frames), options);
}

// The default surround rig with the default (realistic) detection errors
// and `dimension`-d detection embeddings (mcoo synth --detection-embeddings).
inline std::filesystem::path Surround4EmbeddingSequence(int frames, int dimension) {
  synthetic::SynthOptions options;
  options.drive.frames = frames;
  options.write_perception = true;
  options.perception.embeddings.dimension = dimension;
  return CachedSyntheticSequence(
      "surround4_embeddings_" + std::to_string(frames) + "_" + std::to_string(dimension), options);
}

}  // namespace mcoo::testing
