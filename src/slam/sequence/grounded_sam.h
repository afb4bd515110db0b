#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>

#include "slam/sequence/perception.h"

namespace mcoo {

// Converters from Grounded-Segment-Anything (Grounding DINO + SAM) output to
// perception JSON. Its mask.json is a list of
//   {"value": 0, "label": "background"},
//   {"value": i, "label": "dog", "logit": 0.78, "box": [x0, y0, x1, y1]}, ...
// where `value` is the pixel value of the instance in the saved mask image.
// Older versions write the score into the label ("dog(0.78)") instead of a
// `logit` field; both are accepted.
//
// Mapping: label -> label (trimmed, the "(score)" suffix removed), logit (or
// the suffix) -> score, box -> bbox (pixels, x_min y_min x_max y_max). The
// background entry (label "background", or value 0 without a box) is skipped.
// `value` is not kept: it indexes a mask image, not a track.

// Parses mask.json text into the detections of `camera` (a rig camera name).
// Throws InputError naming `source` and the entry, e.g. "mask.json: [2].box: ...".
CameraPerception ParseGroundedSamJson(const std::string& json_text, const std::string& source,
                                      const std::string& camera);

// Reads mask.json into a one-camera FramePerception for `frame`, validated.
FramePerception ConvertGroundedSamJson(const std::filesystem::path& mask_json,
                                       const std::string& camera, int64_t frame,
                                       std::optional<int64_t> timestamp_ns = std::nullopt);

}  // namespace mcoo
