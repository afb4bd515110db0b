#include "slam/sequence/perception.h"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <sstream>
#include <system_error>

#include <nlohmann/json.hpp>

#include "graph/util/error.h"
#include "slam/rig/rig.h"

namespace mcoo {
namespace {

using Json = nlohmann::json;

// Path helpers: "cameras[1].detections[3].bbox".
std::string Key(const std::string& path, const std::string& key) {
  return path.empty() ? key : path + "." + key;
}
std::string Index(const std::string& path, size_t index) {
  return path + "[" + std::to_string(index) + "]";
}

// Reads typed JSON values, throwing InputError("<source>: <path>: <problem>").
class JsonReader {
 public:
  explicit JsonReader(const std::string& source) : source_(source) {}

  [[noreturn]] void Fail(const std::string& path, const std::string& problem) const {
    ThrowInputError(source_, path.empty() ? problem : path + ": " + problem);
  }

  void ExpectObject(const Json& value, const std::string& path) const {
    if (!value.is_object()) Fail(path, "expected an object, got " + TypeName(value));
  }
  void ExpectArray(const Json& value, const std::string& path) const {
    if (!value.is_array()) Fail(path, "expected an array, got " + TypeName(value));
  }

  // The field, or null when absent or JSON null (null means absent).
  const Json* Find(const Json& object, const std::string& key) const {
    const auto it = object.find(key);
    return it == object.end() || it->is_null() ? nullptr : &*it;
  }
  const Json& Require(const Json& object, const std::string& key, const std::string& path) const {
    const Json* value = Find(object, key);
    if (value == nullptr) Fail(Key(path, key), "missing required field");
    return *value;
  }

  int64_t Int(const Json& value, const std::string& path) const {
    if (value.is_number_unsigned()) {
      const uint64_t unsigned_value = value.get<uint64_t>();
      if (unsigned_value > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) {
        Fail(path, "integer out of range");
      }
      return static_cast<int64_t>(unsigned_value);
    }
    if (value.is_number_integer()) return value.get<int64_t>();
    Fail(path, "expected an integer, got " + TypeName(value));
  }

  double Number(const Json& value, const std::string& path) const {
    if (!value.is_number()) Fail(path, "expected a number, got " + TypeName(value));
    const double number = value.get<double>();
    if (!std::isfinite(number)) Fail(path, "not a finite number");
    return number;
  }

  std::string String(const Json& value, const std::string& path) const {
    if (!value.is_string()) Fail(path, "expected a string, got " + TypeName(value));
    return value.get<std::string>();
  }

  std::vector<float> FloatArray(const Json& value, const std::string& path) const {
    ExpectArray(value, path);
    std::vector<float> numbers;
    numbers.reserve(value.size());
    for (size_t i = 0; i < value.size(); ++i) {
      const double number = Number(value[i], Index(path, i));
      if (std::abs(number) > std::numeric_limits<float>::max()) {
        Fail(Index(path, i), "out of float range");
      }
      numbers.push_back(static_cast<float>(number));
    }
    if (numbers.empty()) Fail(path, "empty array (omit the field instead)");
    return numbers;
  }

  static std::string TypeName(const Json& value) {
    if (value.is_number_integer()) return "an integer";
    if (value.is_number()) return "a number";
    return std::string(value.is_array() || value.is_object() ? "an " : "a ") + value.type_name();
  }

 private:
  const std::string& source_;
};

RleMask ParseMask(const JsonReader& reader, const Json& value, const std::string& path) {
  reader.ExpectObject(value, path);
  RleMask mask;
  const std::string size_path = Key(path, "size");
  const Json& size = reader.Require(value, "size", path);
  reader.ExpectArray(size, size_path);
  if (size.size() != 2) reader.Fail(size_path, "expected [height, width]");
  const int64_t height = reader.Int(size[0], Index(size_path, 0));
  const int64_t width = reader.Int(size[1], Index(size_path, 1));
  if (height <= 0 || width <= 0 || height > (1 << 20) || width > (1 << 20)) {
    reader.Fail(size_path, "height and width must be in [1, 2^20]");
  }
  mask.height = static_cast<int>(height);
  mask.width = static_cast<int>(width);

  const std::string counts_path = Key(path, "counts");
  const Json& counts = reader.Require(value, "counts", path);
  if (counts.is_string()) {
    std::string error;
    std::optional<std::vector<uint32_t>> decoded =
        DecodeRleCounts(counts.get<std::string>(), &error);
    if (!decoded) reader.Fail(counts_path, "malformed compressed RLE: " + error);
    mask.counts = std::move(*decoded);
  } else if (counts.is_array()) {
    mask.counts.reserve(counts.size());
    for (size_t i = 0; i < counts.size(); ++i) {
      const int64_t run = reader.Int(counts[i], Index(counts_path, i));
      if (run < 0 || run > std::numeric_limits<uint32_t>::max()) {
        reader.Fail(Index(counts_path, i), "run length must be in [0, 2^32)");
      }
      mask.counts.push_back(static_cast<uint32_t>(run));
    }
  } else {
    reader.Fail(counts_path, "expected a list of run lengths or a COCO compressed string, got " +
                                 JsonReader::TypeName(counts));
  }
  return mask;
}

Detection ParseDetection(const JsonReader& reader, const Json& value, const std::string& path) {
  reader.ExpectObject(value, path);
  Detection detection;
  detection.label = reader.String(reader.Require(value, "label", path), Key(path, "label"));
  detection.score = reader.Number(reader.Require(value, "score", path), Key(path, "score"));

  const std::string bbox_path = Key(path, "bbox");
  const Json& bbox = reader.Require(value, "bbox", path);
  reader.ExpectArray(bbox, bbox_path);
  if (bbox.size() != 4) reader.Fail(bbox_path, "expected [x_min, y_min, x_max, y_max]");
  for (size_t i = 0; i < 4; ++i) detection.bbox[i] = reader.Number(bbox[i], Index(bbox_path, i));

  if (const Json* contour = reader.Find(value, "contour")) {
    const std::string contour_path = Key(path, "contour");
    reader.ExpectArray(*contour, contour_path);
    for (size_t i = 0; i < contour->size(); ++i) {
      const Json& point = (*contour)[i];
      const std::string point_path = Index(contour_path, i);
      reader.ExpectArray(point, point_path);
      if (point.size() != 2) reader.Fail(point_path, "expected [x, y]");
      detection.contour.emplace_back(reader.Number(point[0], Index(point_path, 0)),
                                     reader.Number(point[1], Index(point_path, 1)));
    }
    if (detection.contour.size() < 3) {
      reader.Fail(contour_path, "a polygon needs at least 3 points, got " +
                                    std::to_string(detection.contour.size()));
    }
  }
  if (const Json* mask = reader.Find(value, "mask")) {
    detection.mask = ParseMask(reader, *mask, Key(path, "mask"));
  }
  if (const Json* track_id = reader.Find(value, "track_id")) {
    detection.track_id = reader.Int(*track_id, Key(path, "track_id"));
  }
  if (const Json* group = reader.Find(value, "view_group")) {
    detection.view_group = reader.Int(*group, Key(path, "view_group"));
  }
  if (const Json* embedding = reader.Find(value, "embedding")) {
    detection.embedding = reader.FloatArray(*embedding, Key(path, "embedding"));
  }
  if (const Json* crops = reader.Find(value, "crop_embeddings")) {
    const std::string crops_path = Key(path, "crop_embeddings");
    reader.ExpectObject(*crops, crops_path);
    CropEmbeddings embeddings;
    if (const Json* full = reader.Find(*crops, "full")) {
      embeddings.full = reader.FloatArray(*full, Key(crops_path, "full"));
    }
    if (const Json* masked = reader.Find(*crops, "masked")) {
      embeddings.masked = reader.FloatArray(*masked, Key(crops_path, "masked"));
    }
    if (const Json* no_bg = reader.Find(*crops, "masked_no_bg")) {
      embeddings.masked_no_bg = reader.FloatArray(*no_bg, Key(crops_path, "masked_no_bg"));
    }
    if (embeddings.empty()) {
      reader.Fail(crops_path, "expected at least one of full, masked, masked_no_bg");
    }
    detection.crop_embeddings = std::move(embeddings);
  }
  if (const Json* gt = reader.Find(value, "gt")) {
    const std::string gt_path = Key(path, "gt");
    reader.ExpectObject(*gt, gt_path);
    DetectionGroundTruth truth;
    if (const Json* id = reader.Find(*gt, "instance_id")) {
      truth.instance_id = reader.Int(*id, Key(gt_path, "instance_id"));
    }
    if (const Json* label = reader.Find(*gt, "label")) {
      truth.label = reader.String(*label, Key(gt_path, "label"));
    }
    detection.gt = std::move(truth);
  }
  return detection;
}

CameraPerception ParseCamera(const JsonReader& reader, const Json& value, const std::string& path) {
  reader.ExpectObject(value, path);
  CameraPerception camera;
  const std::string camera_path = Key(path, "camera");
  const Json& reference = reader.Require(value, "camera", path);
  if (reference.is_string()) {
    camera.camera = reference.get<std::string>();
  } else if (reference.is_number_integer()) {
    const int64_t index = reader.Int(reference, camera_path);
    if (index < 0 || index > std::numeric_limits<int>::max()) {
      reader.Fail(camera_path, "camera index must be non-negative");
    }
    camera.camera_index = static_cast<int>(index);
  } else {
    reader.Fail(camera_path,
                "expected a camera name or index, got " + JsonReader::TypeName(reference));
  }
  if (const Json* embedding = reader.Find(value, "image_embedding")) {
    camera.image_embedding = reader.FloatArray(*embedding, Key(path, "image_embedding"));
  }
  if (const Json* detections = reader.Find(value, "detections")) {
    const std::string detections_path = Key(path, "detections");
    reader.ExpectArray(*detections, detections_path);
    camera.detections.reserve(detections->size());
    for (size_t i = 0; i < detections->size(); ++i) {
      camera.detections.push_back(
          ParseDetection(reader, (*detections)[i], Index(detections_path, i)));
    }
  }
  return camera;
}

bool AllFinite(const std::vector<float>& values) {
  for (const float value : values) {
    if (!std::isfinite(value)) return false;
  }
  return true;
}

// Tracks that every vector of one kind in a frame has the same dimension.
class DimensionCheck {
 public:
  DimensionCheck(std::string what, std::vector<std::string>* problems)
      : what_(std::move(what)), problems_(problems) {}

  void Add(const std::vector<float>& values, const std::string& path) {
    if (values.empty()) return;
    if (!AllFinite(values)) problems_->push_back(path + ": non-finite value");
    if (first_path_.empty()) {
      dimension_ = values.size();
      first_path_ = path;
    } else if (values.size() != dimension_) {
      problems_->push_back(path + ": " + what_ + " has " + std::to_string(values.size()) +
                           " dimensions but " + first_path_ + " has " + std::to_string(dimension_));
    }
  }

 private:
  std::string what_;
  std::vector<std::string>* problems_;
  size_t dimension_ = 0;
  std::string first_path_;
};

double FloatForJson(float value) {
  // Shortest decimal that round-trips the float, so 0.1f is written as 0.1.
  char buffer[32];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), value);
  double shortest = value;
  std::from_chars(buffer, result.ptr, shortest);
  return shortest;
}

Json FloatsToJson(const std::vector<float>& values) {
  Json array = Json::array();
  for (const float value : values) array.push_back(FloatForJson(value));
  return array;
}

Json MaskToJson(const RleMask& mask, bool compress) {
  Json json = Json::object();
  json["size"] = {mask.height, mask.width};
  if (compress) {
    json["counts"] = EncodeRleCounts(mask.counts);
  } else {
    json["counts"] = mask.counts;
  }
  return json;
}

Json DetectionToJson(const Detection& detection, const PerceptionWriteOptions& options) {
  Json json = Json::object();
  json["label"] = detection.label;
  json["score"] = detection.score;
  json["bbox"] = detection.bbox;
  if (!detection.contour.empty()) {
    Json contour = Json::array();
    for (const Eigen::Vector2d& point : detection.contour)
      contour.push_back({point.x(), point.y()});
    json["contour"] = std::move(contour);
  }
  if (detection.mask) json["mask"] = MaskToJson(*detection.mask, options.compress_masks);
  if (detection.track_id) json["track_id"] = *detection.track_id;
  if (detection.view_group) json["view_group"] = *detection.view_group;
  if (!detection.embedding.empty()) json["embedding"] = FloatsToJson(detection.embedding);
  if (detection.crop_embeddings && !detection.crop_embeddings->empty()) {
    Json crops = Json::object();
    const CropEmbeddings& embeddings = *detection.crop_embeddings;
    if (!embeddings.full.empty()) crops["full"] = FloatsToJson(embeddings.full);
    if (!embeddings.masked.empty()) crops["masked"] = FloatsToJson(embeddings.masked);
    if (!embeddings.masked_no_bg.empty()) {
      crops["masked_no_bg"] = FloatsToJson(embeddings.masked_no_bg);
    }
    json["crop_embeddings"] = std::move(crops);
  }
  if (detection.gt) {
    Json gt = Json::object();
    if (detection.gt->instance_id) gt["instance_id"] = *detection.gt->instance_id;
    if (!detection.gt->label.empty()) gt["label"] = detection.gt->label;
    json["gt"] = std::move(gt);
  }
  return json;
}

}  // namespace

uint64_t RleMask::Area() const {
  uint64_t area = 0;
  for (size_t i = 1; i < counts.size(); i += 2) area += counts[i];
  return area;
}

const CameraPerception* FramePerception::FindCamera(int camera_index) const {
  for (const CameraPerception& camera : cameras) {
    if (camera.camera_index == camera_index) return &camera;
  }
  return nullptr;
}

FramePerception ParsePerceptionJson(const std::string& json_text, const std::string& source) {
  Json document;
  try {
    document = Json::parse(json_text);
  } catch (const Json::parse_error& error) {
    ThrowInputError(source, std::string("invalid JSON: ") + error.what());
  }
  const JsonReader reader(source);
  reader.ExpectObject(document, "");

  FramePerception perception;
  if (const Json* version = reader.Find(document, "version")) {
    if (reader.Int(*version, "version") != 1) reader.Fail("version", "unsupported version");
  }
  perception.frame = reader.Int(reader.Require(document, "frame", ""), "frame");
  if (const Json* timestamp = reader.Find(document, "timestamp_ns")) {
    perception.timestamp_ns = reader.Int(*timestamp, "timestamp_ns");
  }
  if (const Json* model = reader.Find(document, "embedding_model")) {
    perception.embedding_model = reader.String(*model, "embedding_model");
    if (perception.embedding_model.empty()) reader.Fail("embedding_model", "empty name");
  }
  const Json& cameras = reader.Require(document, "cameras", "");
  reader.ExpectArray(cameras, "cameras");
  perception.cameras.reserve(cameras.size());
  for (size_t i = 0; i < cameras.size(); ++i) {
    perception.cameras.push_back(ParseCamera(reader, cameras[i], Index("cameras", i)));
  }

  const std::vector<std::string> problems = ValidateFramePerception(perception);
  if (!problems.empty()) {
    std::string message = problems.front();
    if (problems.size() > 1) {
      message += " (and " + std::to_string(problems.size() - 1) + " more problems)";
    }
    ThrowInputError(source, message);
  }
  return perception;
}

FramePerception ReadPerceptionJson(const std::filesystem::path& path) {
  std::ifstream file(path, std::ios::binary);
  if (!file) ThrowInputError(path.string(), "cannot open perception file");
  std::stringstream buffer;
  buffer << file.rdbuf();
  if (file.bad()) ThrowInputError(path.string(), "cannot read perception file");
  return ParsePerceptionJson(buffer.str(), path.string());
}

std::vector<std::string> ValidateFramePerception(const FramePerception& perception) {
  std::vector<std::string> problems;
  if (perception.frame < 0) problems.push_back("frame: must be non-negative");

  DimensionCheck image_dims("image_embedding", &problems);
  DimensionCheck detection_dims("embedding", &problems);
  std::set<std::string> names;
  std::set<int> indices;
  for (size_t c = 0; c < perception.cameras.size(); ++c) {
    const CameraPerception& camera = perception.cameras[c];
    const std::string camera_path = Index("cameras", c);
    if (camera.camera.empty() && camera.camera_index < 0) {
      problems.push_back(Key(camera_path, "camera") + ": no camera name or index");
    }
    if (!camera.camera.empty() && !names.insert(camera.camera).second) {
      problems.push_back(Key(camera_path, "camera") + ": camera '" + camera.camera +
                         "' listed twice");
    } else if (camera.camera.empty() && camera.camera_index >= 0 &&
               !indices.insert(camera.camera_index).second) {
      problems.push_back(Key(camera_path, "camera") + ": camera " +
                         std::to_string(camera.camera_index) + " listed twice");
    }
    image_dims.Add(camera.image_embedding, Key(camera_path, "image_embedding"));

    for (size_t d = 0; d < camera.detections.size(); ++d) {
      const Detection& detection = camera.detections[d];
      const std::string path = Index(Key(camera_path, "detections"), d);
      if (detection.label.empty()) problems.push_back(Key(path, "label") + ": empty label");
      if (!std::isfinite(detection.score) || detection.score < 0.0 || detection.score > 1.0) {
        problems.push_back(Key(path, "score") + ": must be a number in [0, 1]");
      }
      const auto& box = detection.bbox;
      if (!std::isfinite(box[0]) || !std::isfinite(box[1]) || !std::isfinite(box[2]) ||
          !std::isfinite(box[3])) {
        problems.push_back(Key(path, "bbox") + ": non-finite coordinate");
      } else if (box[2] < box[0]) {
        problems.push_back(Key(path, "bbox") + ": x_max < x_min");
      } else if (box[3] < box[1]) {
        problems.push_back(Key(path, "bbox") + ": y_max < y_min");
      }
      if (!detection.contour.empty()) {
        if (detection.contour.size() < 3) {
          problems.push_back(Key(path, "contour") + ": a polygon needs at least 3 points");
        }
        for (size_t p = 0; p < detection.contour.size(); ++p) {
          if (!detection.contour[p].allFinite()) {
            problems.push_back(Index(Key(path, "contour"), p) + ": non-finite coordinate");
            break;
          }
        }
      }
      if (detection.mask) {
        const RleMask& mask = *detection.mask;
        const std::string mask_path = Key(path, "mask");
        if (mask.height <= 0 || mask.width <= 0) {
          problems.push_back(Key(mask_path, "size") + ": height and width must be positive");
        } else {
          uint64_t total = 0;
          for (const uint32_t run : mask.counts) total += run;
          const uint64_t expected =
              static_cast<uint64_t>(mask.height) * static_cast<uint64_t>(mask.width);
          if (total != expected) {
            problems.push_back(Key(mask_path, "counts") + ": runs sum to " + std::to_string(total) +
                               " pixels but size is " + std::to_string(mask.height) + "x" +
                               std::to_string(mask.width) + " = " + std::to_string(expected));
          }
        }
      }
      detection_dims.Add(detection.embedding, Key(path, "embedding"));
      if (detection.crop_embeddings) {
        const std::string crops_path = Key(path, "crop_embeddings");
        detection_dims.Add(detection.crop_embeddings->full, Key(crops_path, "full"));
        detection_dims.Add(detection.crop_embeddings->masked, Key(crops_path, "masked"));
        detection_dims.Add(detection.crop_embeddings->masked_no_bg,
                           Key(crops_path, "masked_no_bg"));
      }
    }
  }
  return problems;
}

void ResolvePerceptionCameras(FramePerception* perception, const Rig& rig,
                              const std::string& source) {
  std::set<int> seen;
  for (size_t c = 0; c < perception->cameras.size(); ++c) {
    CameraPerception& camera = perception->cameras[c];
    const std::string path = Key(Index("cameras", c), "camera");
    std::optional<size_t> index;
    if (!camera.camera.empty()) {
      index = rig.FindCamera(camera.camera);
      if (!index) ThrowInputError(source, path + ": no rig camera named '" + camera.camera + "'");
    } else {
      if (camera.camera_index < 0 || static_cast<size_t>(camera.camera_index) >= rig.size()) {
        ThrowInputError(source, path + ": camera index " + std::to_string(camera.camera_index) +
                                    " out of range for a rig of " + std::to_string(rig.size()) +
                                    " cameras");
      }
      index = static_cast<size_t>(camera.camera_index);
    }
    camera.camera_index = static_cast<int>(*index);
    camera.camera = rig.camera(*index).name;
    if (!seen.insert(camera.camera_index).second) {
      ThrowInputError(source, path + ": camera '" + camera.camera + "' listed twice");
    }
    const auto& model = rig.camera(*index).model;
    if (model == nullptr) continue;
    for (size_t d = 0; d < camera.detections.size(); ++d) {
      const std::optional<RleMask>& mask = camera.detections[d].mask;
      if (mask && (mask->width != model->width() || mask->height != model->height())) {
        ThrowInputError(source, Key(Index(Key(Index("cameras", c), "detections"), d), "mask") +
                                    ".size: mask is " + std::to_string(mask->height) + "x" +
                                    std::to_string(mask->width) + " (h x w) but camera '" +
                                    camera.camera + "' images are " +
                                    std::to_string(model->height()) + "x" +
                                    std::to_string(model->width()));
      }
    }
  }
}

std::string PerceptionToJson(const FramePerception& perception,
                             const PerceptionWriteOptions& options) {
  const std::vector<std::string> problems = ValidateFramePerception(perception);
  if (!problems.empty()) {
    ThrowInputError("perception of frame " + std::to_string(perception.frame), problems.front());
  }
  Json json = Json::object();
  json["version"] = 1;
  json["frame"] = perception.frame;
  if (perception.timestamp_ns) json["timestamp_ns"] = *perception.timestamp_ns;
  if (!perception.embedding_model.empty()) json["embedding_model"] = perception.embedding_model;
  Json cameras = Json::array();
  for (const CameraPerception& camera : perception.cameras) {
    Json camera_json = Json::object();
    if (!camera.camera.empty()) {
      camera_json["camera"] = camera.camera;
    } else {
      camera_json["camera"] = camera.camera_index;
    }
    if (!camera.image_embedding.empty()) {
      camera_json["image_embedding"] = FloatsToJson(camera.image_embedding);
    }
    Json detections = Json::array();
    for (const Detection& detection : camera.detections) {
      detections.push_back(DetectionToJson(detection, options));
    }
    camera_json["detections"] = std::move(detections);
    cameras.push_back(std::move(camera_json));
  }
  json["cameras"] = std::move(cameras);
  return json.dump(options.indent);
}

void WritePerceptionJson(const FramePerception& perception, const std::filesystem::path& path,
                         const PerceptionWriteOptions& options) {
  const std::string text = PerceptionToJson(perception, options);
  if (path.has_parent_path()) {
    std::error_code error;
    std::filesystem::create_directories(path.parent_path(), error);
  }
  // Write to a temporary name and rename, so readers never see half a file.
  const std::filesystem::path temporary = path.string() + ".tmp";
  {
    std::ofstream file(temporary, std::ios::binary | std::ios::trunc);
    if (!file) ThrowInputError(path.string(), "cannot open for writing");
    file << text << '\n';
    if (!file.flush()) ThrowInputError(path.string(), "write failed");
  }
  std::error_code error;
  std::filesystem::rename(temporary, path, error);
  if (error) ThrowInputError(path.string(), "cannot rename into place: " + error.message());
}

std::string PerceptionFileName(int64_t frame) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%06lld.json", static_cast<long long>(frame));
  return buffer;
}

std::optional<std::filesystem::path> FindPerceptionFile(const std::filesystem::path& dir,
                                                        int64_t frame) {
  std::error_code error;
  std::filesystem::path padded = dir / PerceptionFileName(frame);
  if (std::filesystem::is_regular_file(padded, error)) return padded;
  std::filesystem::path plain = dir / (std::to_string(frame) + ".json");
  if (std::filesystem::is_regular_file(plain, error)) return plain;
  return std::nullopt;
}

std::string EncodeRleCounts(const std::vector<uint32_t>& counts) {
  std::string text;
  text.reserve(counts.size() * 2);
  for (size_t i = 0; i < counts.size(); ++i) {
    int64_t x = counts[i];
    if (i > 2) x -= static_cast<int64_t>(counts[i - 2]);
    bool more = true;
    while (more) {
      char c = static_cast<char>(x & 0x1f);
      x >>= 5;  // arithmetic shift keeps the sign
      more = (c & 0x10) ? x != -1 : x != 0;
      if (more) c |= 0x20;
      text.push_back(static_cast<char>(c + 48));
    }
  }
  return text;
}

std::optional<std::vector<uint32_t>> DecodeRleCounts(std::string_view text, std::string* error) {
  std::vector<uint32_t> counts;
  size_t p = 0;
  while (p < text.size()) {
    int64_t x = 0;
    int k = 0;
    bool more = true;
    while (more) {
      if (p >= text.size()) {
        if (error) *error = "string ends inside a run length";
        return std::nullopt;
      }
      const int c = static_cast<unsigned char>(text[p]) - 48;
      if (c < 0 || c > 63) {
        if (error) *error = "invalid character at offset " + std::to_string(p);
        return std::nullopt;
      }
      if (k >= 8) {
        if (error) *error = "run length too long at offset " + std::to_string(p);
        return std::nullopt;
      }
      x |= static_cast<int64_t>(c & 0x1f) << (5 * k);
      more = (c & 0x20) != 0;
      ++p;
      ++k;
      if (!more && (c & 0x10)) x |= -(int64_t{1} << (5 * k));
    }
    if (counts.size() > 2) x += counts[counts.size() - 2];
    if (x < 0 || x > std::numeric_limits<uint32_t>::max()) {
      if (error)
        *error = "run " + std::to_string(counts.size()) + " decodes to " + std::to_string(x) +
                 ", outside [0, 2^32)";
      return std::nullopt;
    }
    counts.push_back(static_cast<uint32_t>(x));
  }
  return counts;
}

}  // namespace mcoo
