#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

namespace mcoo {

class Rig;

// Per-frame perception (`perception/<frame>.json`): detections, masks and
// embeddings from an external open-vocabulary stage (Grounding DINO + SAM2 +
// CLIP), the synthetic world or an in-process encoder. docs/sequences.md gives
// the JSON schema; this header holds the in-memory form, the reader, the
// writer and the validator. Mask <-> image conversion lives in mask_codec.h.

// A closed pixel polygon (origin at the centre of the top-left pixel).
using Polygon2d = std::vector<Eigen::Vector2d>;

// A binary mask as COCO run-length encoding: runs over the pixels in
// column-major order (down the first column, then the next), alternating
// background / foreground and starting with background (the first run may be 0).
struct RleMask {
  int height = 0;                // image rows ("size"[0] in JSON)
  int width = 0;                 // image columns ("size"[1] in JSON)
  std::vector<uint32_t> counts;  // uncompressed run lengths; they sum to height * width

  // Number of foreground pixels.
  uint64_t Area() const;
};

// Optional CLIP features of three crops of a detection (see DESIGN.md, 3.5).
struct CropEmbeddings {
  std::vector<float> full;          // the bbox crop of the full image
  std::vector<float> masked;        // the crop with the background kept but the mask highlighted
  std::vector<float> masked_no_bg;  // the crop with the background removed

  bool empty() const { return full.empty() && masked.empty() && masked_no_bg.empty(); }
};

// Ground truth attached to a detection by a synthetic or annotated source. The
// SLAM never reads it; evaluation does.
struct DetectionGroundTruth {
  std::optional<int64_t> instance_id;  // the object instance in the ground-truth world
  std::string label;                   // ground-truth class; empty when not given
};

// One detection in one camera image.
struct Detection {
  std::string label;                  // open-vocabulary class phrase, non-empty
  double score = 0.0;                 // detector confidence in [0, 1]
  std::array<double, 4> bbox{};       // x_min, y_min, x_max, y_max in pixels
  Polygon2d contour;                  // outline polygon (>= 3 points); empty when absent
  std::optional<RleMask> mask;        // instance mask; authoritative when both are given
  std::optional<int64_t> track_id;    // per-camera tracker id (SAM2), stable over frames
  std::optional<int64_t> view_group;  // cross-camera id for one object at this timestamp
  std::vector<float> embedding;       // fused CLIP embedding; empty when absent
  std::optional<CropEmbeddings> crop_embeddings;
  std::optional<DetectionGroundTruth> gt;  // never read by the SLAM
};

// The detections of one rig camera.
struct CameraPerception {
  // The camera as written: a rig camera name ("cam0", "front"), or empty when
  // the JSON gave an index. ResolvePerceptionCameras fills both fields.
  std::string camera;
  int camera_index = -1;               // rig camera index; -1 until resolved
  std::vector<float> image_embedding;  // whole-image embedding; empty when absent
  std::vector<Detection> detections;
};

// Everything perceived at one multi-frame.
struct FramePerception {
  int64_t frame = 0;                    // the sequence's frame number
  std::optional<int64_t> timestamp_ns;  // when given, must match the sequence
  // The encoder that made the frame's embeddings ("clip-vit-b32"); empty
  // when not given. A run's map records it as its embedding model.
  std::string embedding_model;
  std::vector<CameraPerception> cameras;

  // The entry for rig camera `camera_index` (after resolving), or null.
  const CameraPerception* FindCamera(int camera_index) const;
};

// Parses a perception JSON document. Throws InputError naming `source` and the
// JSON path of the first problem, e.g.
// "perception/000012.json: cameras[1].detections[3].bbox: x_max < x_min".
// Unknown keys are ignored so producers may add fields.
FramePerception ParsePerceptionJson(const std::string& json_text, const std::string& source);

// Reads and parses one perception file; errors name the file.
FramePerception ReadPerceptionJson(const std::filesystem::path& path);

// Checks the semantic constraints of the schema (finite numbers, score range,
// bbox ordering, polygon size, RLE sums, embedding dimensions consistent within
// the frame, unique cameras). Returns one "json.path: problem" string per
// violation; empty when valid. Parse runs it too.
std::vector<std::string> ValidateFramePerception(const FramePerception& perception);

// Maps each camera reference to a rig camera index (names or numeric indices),
// and checks that masks match that camera's resolution. Throws InputError
// naming `source` and the JSON path on an unknown or repeated camera.
void ResolvePerceptionCameras(FramePerception* perception, const Rig& rig,
                              const std::string& source);

struct PerceptionWriteOptions {
  // Write mask counts as a COCO compressed string instead of an integer list.
  bool compress_masks = true;
  // Pretty-print with this indent; -1 writes one compact line.
  int indent = -1;
};

// Serializes (after validating; throws InputError listing the first problem).
std::string PerceptionToJson(const FramePerception& perception,
                             const PerceptionWriteOptions& options = {});
void WritePerceptionJson(const FramePerception& perception, const std::filesystem::path& path,
                         const PerceptionWriteOptions& options = {});

// "000012.json": the canonical file name (frame zero-padded to 6 digits).
std::string PerceptionFileName(int64_t frame);

// The perception file of `frame` in `dir`: the zero-padded name, else the
// plain one ("12.json"); nullopt when neither exists.
std::optional<std::filesystem::path> FindPerceptionFile(const std::filesystem::path& dir,
                                                        int64_t frame);

// COCO compressed RLE counts (the LEB128-like string of pycocotools, with the
// delta coding of counts[i] against counts[i-2] for i > 2).
std::string EncodeRleCounts(const std::vector<uint32_t>& counts);
// Returns nullopt and an explanation in `error` on a malformed string.
std::optional<std::vector<uint32_t>> DecodeRleCounts(std::string_view text, std::string* error);

}  // namespace mcoo
