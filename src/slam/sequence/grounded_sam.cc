#include "slam/sequence/grounded_sam.h"

#include <cmath>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "graph/util/error.h"
#include "graph/util/string_util.h"

namespace mcoo {
namespace {

using Json = nlohmann::json;

// Splits "dog(0.78)" into "dog" and 0.78; leaves other labels alone.
std::string SplitScoreSuffix(const std::string& text, std::optional<double>* score) {
  std::string label = Trim(text);
  if (label.size() < 3 || label.back() != ')') return label;
  const size_t open = label.rfind('(');
  if (open == std::string::npos || open == 0) return label;
  const std::optional<double> value = ParseDouble(label.substr(open + 1, label.size() - open - 2));
  if (!value) return label;
  *score = *value;
  return Trim(label.substr(0, open));
}

double FiniteNumber(const Json& value, const std::string& source, const std::string& path) {
  if (!value.is_number()) ThrowInputError(source, path + ": expected a number");
  const double number = value.get<double>();
  if (!std::isfinite(number)) ThrowInputError(source, path + ": not a finite number");
  return number;
}

}  // namespace

CameraPerception ParseGroundedSamJson(const std::string& json_text, const std::string& source,
                                      const std::string& camera) {
  Json document;
  try {
    document = Json::parse(json_text);
  } catch (const Json::parse_error& error) {
    ThrowInputError(source, std::string("invalid JSON: ") + error.what());
  }
  if (!document.is_array()) ThrowInputError(source, "expected a list of mask entries");

  CameraPerception perception;
  perception.camera = camera;
  for (size_t i = 0; i < document.size(); ++i) {
    const Json& entry = document[i];
    const std::string path = "[" + std::to_string(i) + "]";
    if (!entry.is_object()) ThrowInputError(source, path + ": expected an object");
    const auto label_it = entry.find("label");
    if (label_it == entry.end() || !label_it->is_string()) {
      ThrowInputError(source, path + ".label: missing or not a string");
    }
    std::optional<double> suffix_score;
    const std::string label = SplitScoreSuffix(label_it->get<std::string>(), &suffix_score);
    const auto box_it = entry.find("box");
    const auto value_it = entry.find("value");
    const bool is_background = ToLower(label) == "background" ||
                               (box_it == entry.end() && value_it != entry.end() &&
                                value_it->is_number_integer() && value_it->get<int64_t>() == 0);
    if (is_background) continue;

    Detection detection;
    detection.label = label;
    if (detection.label.empty()) ThrowInputError(source, path + ".label: empty");
    if (const auto logit = entry.find("logit"); logit != entry.end()) {
      detection.score = FiniteNumber(*logit, source, path + ".logit");
    } else if (suffix_score) {
      detection.score = *suffix_score;
    } else {
      ThrowInputError(source, path + ": no logit field and no '(score)' suffix in the label");
    }
    if (detection.score < 0.0 || detection.score > 1.0) {
      ThrowInputError(
          source, path + ".logit: score " + std::to_string(detection.score) + " outside [0, 1]");
    }
    if (box_it == entry.end()) ThrowInputError(source, path + ".box: missing");
    if (!box_it->is_array() || box_it->size() != 4) {
      ThrowInputError(source, path + ".box: expected [x0, y0, x1, y1]");
    }
    for (size_t j = 0; j < 4; ++j) {
      detection.bbox[j] =
          FiniteNumber((*box_it)[j], source, path + ".box[" + std::to_string(j) + "]");
    }
    if (detection.bbox[2] < detection.bbox[0] || detection.bbox[3] < detection.bbox[1]) {
      ThrowInputError(source, path + ".box: x1 < x0 or y1 < y0");
    }
    perception.detections.push_back(std::move(detection));
  }
  return perception;
}

FramePerception ConvertGroundedSamJson(const std::filesystem::path& mask_json,
                                       const std::string& camera, int64_t frame,
                                       std::optional<int64_t> timestamp_ns) {
  std::ifstream file(mask_json, std::ios::binary);
  if (!file) ThrowInputError(mask_json.string(), "cannot open Grounded-SAM output");
  std::stringstream buffer;
  buffer << file.rdbuf();
  FramePerception perception;
  perception.frame = frame;
  perception.timestamp_ns = timestamp_ns;
  perception.cameras.push_back(ParseGroundedSamJson(buffer.str(), mask_json.string(), camera));
  const std::vector<std::string> problems = ValidateFramePerception(perception);
  if (!problems.empty()) ThrowInputError(mask_json.string(), problems.front());
  return perception;
}

}  // namespace mcoo
