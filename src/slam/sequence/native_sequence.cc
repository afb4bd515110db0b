#include "slam/sequence/native_sequence.h"

#include <fstream>
#include <optional>
#include <unordered_set>

#include "graph/util/error.h"
#include "graph/util/string_util.h"
#include "slam/rig/rig_io.h"
#include "slam/sequence/sequence_internal.h"

namespace mcoo {
namespace {

using sequence_internal::IsDirectory;
using sequence_internal::IsFile;
using sequence_internal::PolicySuffix;

// "camK" -> K.
std::optional<size_t> CamIndexFromName(const std::string& name) {
  if (!StartsWith(name, "cam") || name.size() == 3) return std::nullopt;
  for (size_t i = 3; i < name.size(); ++i) {
    if (name[i] < '0' || name[i] > '9') return std::nullopt;
  }
  const std::optional<long long> index = ParseInt(name.substr(3));
  if (!index || *index < 0) return std::nullopt;
  return static_cast<size_t>(*index);
}

std::string CameraNames(const Rig& rig) {
  std::string names;
  for (const RigCamera& camera : rig.cameras()) names += (names.empty() ? "" : ", ") + camera.name;
  return names;
}

bool IsBlankOrComment(const std::string& line) {
  const std::string trimmed = Trim(line);
  return trimmed.empty() || trimmed.front() == '#';
}

}  // namespace

NativeSequenceReader::NativeSequenceReader(const std::filesystem::path& root,
                                           const SequenceOptions& options)
    : SequenceReader(root, options) {
  const std::filesystem::path rig_path = root / "rig.yaml";
  const std::filesystem::path csv_path = root / "frames.csv";
  const std::string csv = csv_path.string();
  rig_ = ReadRigYaml(rig_path);
  rig_.Check(rig_path.string());
  const size_t num_cameras = rig_.size();

  const std::vector<std::string> lines = sequence_internal::ReadTextLines(csv_path);
  size_t header_index = 0;
  while (header_index < lines.size() && Trim(lines[header_index]).empty()) ++header_index;
  if (header_index == lines.size()) {
    ThrowInputError(csv, "empty; expected a header line 'frame,timestamp_ns,cam0,...'");
  }
  const std::string header_location = csv + ":" + std::to_string(header_index + 1);
  std::string header_text = Trim(lines[header_index]);
  if (!header_text.empty() && header_text.front() == '#') header_text = Trim(header_text.substr(1));
  std::vector<std::string> header = Split(header_text, ',');
  for (std::string& field : header) field = Trim(field);
  if (header.size() < 2 || ToLower(header[0]) != "frame" ||
      (ToLower(header[1]) != "timestamp_ns" && ToLower(header[1]) != "timestamp [ns]")) {
    ThrowInputError(header_location,
                    "header required: expected 'frame,timestamp_ns,<one column "
                    "per rig camera>', got '" +
                        header_text + "'");
  }
  const size_t num_columns = header.size();
  if (num_columns - 2 != num_cameras) {
    ThrowInputError(header_location, "header has " + std::to_string(num_columns - 2) +
                                         " camera columns but " + rig_path.string() + " has " +
                                         std::to_string(num_cameras) + " cameras (" +
                                         CameraNames(rig_) + ")");
  }
  // column_camera[j]: the rig camera of CSV column j + 2.
  std::vector<size_t> column_camera;
  std::vector<bool> camera_seen(num_cameras, false);
  for (size_t column = 2; column < num_columns; ++column) {
    const std::string& name = header[column];
    std::optional<size_t> camera = rig_.FindCamera(name);
    if (!camera) camera = CamIndexFromName(name);
    if (!camera || *camera >= num_cameras) {
      ThrowInputError(header_location, "column '" + name + "' names no camera of " +
                                           rig_path.string() + " (" + CameraNames(rig_) + ")");
    }
    if (camera_seen[*camera]) {
      ThrowInputError(header_location,
                      "column '" + name + "' repeats camera " + rig_.camera(*camera).name);
    }
    camera_seen[*camera] = true;
    column_camera.push_back(*camera);
  }

  const bool fail = options.missing_image == MissingImagePolicy::kFail;
  const std::string skipped = fail ? "" : "; line skipped";

  std::vector<FrameEntry> entries;
  std::unordered_set<int64_t> frames_seen;
  std::optional<int64_t> last_timestamp;
  size_t data_lines = 0;
  for (size_t i = header_index + 1; i < lines.size(); ++i) {
    const int line = static_cast<int>(i + 1);
    if (IsBlankOrComment(lines[i])) continue;
    ++data_lines;
    std::vector<std::string> fields = Split(lines[i], ',');
    for (std::string& field : fields) field = Trim(field);
    const std::optional<long long> frame = ParseInt(fields[0]);
    const std::optional<int64_t> frame_number =
        frame && *frame >= 0 ? std::optional<int64_t>(*frame) : std::nullopt;
    if (fields.size() != num_columns) {
      ReportAndApplyPolicy({csv, line, frame_number,
                            "expected " + std::to_string(num_columns) + " fields, got " +
                                std::to_string(fields.size()) + skipped});
      continue;
    }
    if (!frame_number) {
      ReportAndApplyPolicy({csv, line, std::nullopt,
                            "frame '" + fields[0] + "' is not a non-negative integer" + skipped});
      continue;
    }
    const std::optional<long long> timestamp = ParseInt(fields[1]);
    if (!timestamp) {
      ReportAndApplyPolicy({csv, line, frame_number,
                            "timestamp_ns '" + fields[1] + "' is not an integer" + skipped});
      continue;
    }
    if (frames_seen.count(*frame_number) > 0) {
      ReportAndApplyPolicy({csv, line, frame_number, "duplicate frame number" + skipped});
      continue;
    }
    if (last_timestamp && *timestamp <= *last_timestamp) {
      ReportAndApplyPolicy({csv, line, frame_number,
                            "timestamp_ns " + std::to_string(*timestamp) +
                                " is not after the previous frame's " +
                                std::to_string(*last_timestamp) + skipped});
      continue;
    }

    // A well-formed row claims its frame number and time even if the policy drops it.
    frames_seen.insert(*frame_number);
    last_timestamp = *timestamp;
    FrameEntry entry;
    entry.frame = *frame_number;
    entry.timestamp_ns = *timestamp;
    entry.image_paths.resize(num_cameras);
    bool keep = true;
    for (size_t column = 2; column < num_columns && keep; ++column) {
      const size_t camera = column_camera[column - 2];
      if (fields[column].empty()) {
        ReportAndApplyPolicy({csv, line, frame_number,
                              "no image listed for camera " + rig_.camera(camera).name +
                                  PolicySuffix(options.missing_image)});
        keep = options.missing_image == MissingImagePolicy::kAllowPartial;
        continue;
      }
      entry.image_paths[camera] = sequence_internal::ResolvePath(root, fields[column]);
    }
    if (!keep) continue;
    bool any_image = false;
    for (const auto& path : entry.image_paths) any_image = any_image || !path.empty();
    if (!any_image) {
      Report({csv, line, frame_number, "no image listed for any camera; frame skipped"});
      continue;
    }
    entries.push_back(std::move(entry));
  }
  if (data_lines == 0) ThrowInputError(csv, "lists no frames (only a header)");
  SetListing(std::move(entries), csv);

  if (IsFile(root / "groundtruth.tum")) {
    ground_truth_ = GroundTruthFile{root / "groundtruth.tum", GroundTruthFormat::kTum};
  }
  if (IsDirectory(root / "perception")) perception_dir_ = root / "perception";
}

void WriteFramesCsv(const std::filesystem::path& path, const Rig& rig,
                    const std::vector<NativeFrameRow>& rows) {
  std::string text = "frame,timestamp_ns";
  for (const RigCamera& camera : rig.cameras()) text += "," + camera.name;
  text += "\n";
  for (const NativeFrameRow& row : rows) {
    if (row.image_paths.size() != rig.size()) {
      ThrowInputError(path.string(), "frame " + std::to_string(row.frame) + " has " +
                                         std::to_string(row.image_paths.size()) +
                                         " image paths for a rig of " + std::to_string(rig.size()) +
                                         " cameras");
    }
    text += std::to_string(row.frame) + "," + std::to_string(row.timestamp_ns);
    for (const std::string& image : row.image_paths) {
      if (image.find_first_of(",\r\n") != std::string::npos) {
        ThrowInputError(path.string(), "image path '" + image + "' contains a comma or newline");
      }
      text += "," + image;
    }
    text += "\n";
  }
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  if (!file) ThrowInputError(path.string(), "cannot open for writing");
  file << text;
  if (!file.flush()) ThrowInputError(path.string(), "write failed");
}

}  // namespace mcoo
