#include "slam/sequence/sequence.h"

#include <fstream>
#include <stdexcept>
#include <system_error>
#include <utility>

#include <spdlog/spdlog.h>
#include <opencv2/imgcodecs.hpp>

#include "graph/util/error.h"
#include "graph/util/string_util.h"
#include "slam/sequence/euroc_sequence.h"
#include "slam/sequence/kitti_sequence.h"
#include "slam/sequence/native_sequence.h"
#include "slam/sequence/sequence_internal.h"

namespace mcoo {
namespace sequence_internal {

std::vector<std::string> ReadTextLines(const std::filesystem::path& path) {
  std::ifstream file(path, std::ios::binary);
  if (!file) ThrowInputError(path.string(), "cannot open file");
  std::vector<std::string> lines;
  std::string line;
  while (std::getline(file, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    lines.push_back(std::move(line));
  }
  if (file.bad()) ThrowInputError(path.string(), "read error");
  return lines;
}

std::filesystem::path ResolvePath(const std::filesystem::path& base, const std::string& text) {
  const std::filesystem::path path(text);
  return path.is_absolute() ? path : base / path;
}

bool IsFile(const std::filesystem::path& path) {
  std::error_code error;
  return std::filesystem::is_regular_file(path, error);
}

bool IsDirectory(const std::filesystem::path& path) {
  std::error_code error;
  return std::filesystem::is_directory(path, error);
}

std::string PolicySuffix(MissingImagePolicy policy) {
  switch (policy) {
    case MissingImagePolicy::kSkipFrame:
      return "; frame skipped";
    case MissingImagePolicy::kAllowPartial:
      return "; camera left empty";
    case MissingImagePolicy::kFail:
      return "";
  }
  return "";
}

}  // namespace sequence_internal

namespace {

using sequence_internal::IsDirectory;
using sequence_internal::IsFile;
using sequence_internal::PolicySuffix;

// Only the first issues are logged; later ones are only recorded in issues().
constexpr size_t kMaxLoggedIssues = 20;

int ImreadFlags(ImageReadMode mode) {
  switch (mode) {
    case ImageReadMode::kGrayscale:
      return cv::IMREAD_GRAYSCALE;
    case ImageReadMode::kColor:
      return cv::IMREAD_COLOR;
    case ImageReadMode::kUnchanged:
      return cv::IMREAD_UNCHANGED;
  }
  return cv::IMREAD_GRAYSCALE;
}

}  // namespace

std::string_view SequenceFormatName(SequenceFormat format) {
  switch (format) {
    case SequenceFormat::kNative:
      return "native";
    case SequenceFormat::kEuroc:
      return "euroc";
    case SequenceFormat::kKitti:
      return "kitti";
  }
  return "unknown";
}

std::optional<SequenceFormat> ParseSequenceFormat(std::string_view name) {
  const std::string lower = ToLower(name);
  if (lower == "native") return SequenceFormat::kNative;
  if (lower == "euroc" || lower == "asl") return SequenceFormat::kEuroc;
  if (lower == "kitti") return SequenceFormat::kKitti;
  return std::nullopt;
}

std::string_view MissingImagePolicyName(MissingImagePolicy policy) {
  switch (policy) {
    case MissingImagePolicy::kSkipFrame:
      return "skip_frame";
    case MissingImagePolicy::kFail:
      return "fail";
    case MissingImagePolicy::kAllowPartial:
      return "allow_partial";
  }
  return "unknown";
}

std::optional<MissingImagePolicy> ParseMissingImagePolicy(std::string_view name) {
  if (name == "skip_frame") return MissingImagePolicy::kSkipFrame;
  if (name == "fail") return MissingImagePolicy::kFail;
  if (name == "allow_partial") return MissingImagePolicy::kAllowPartial;
  return std::nullopt;
}

std::string_view ImageReadModeName(ImageReadMode mode) {
  switch (mode) {
    case ImageReadMode::kGrayscale:
      return "grayscale";
    case ImageReadMode::kColor:
      return "color";
    case ImageReadMode::kUnchanged:
      return "unchanged";
  }
  return "unknown";
}

std::optional<ImageReadMode> ParseImageReadMode(std::string_view name) {
  if (name == "grayscale") return ImageReadMode::kGrayscale;
  if (name == "color") return ImageReadMode::kColor;
  if (name == "unchanged") return ImageReadMode::kUnchanged;
  return std::nullopt;
}

void SequenceOptions::Check() const {
  switch (missing_image) {
    case MissingImagePolicy::kSkipFrame:
    case MissingImagePolicy::kFail:
    case MissingImagePolicy::kAllowPartial:
      break;
    default:
      ThrowInputError("SequenceOptions.missing_image", "unknown policy");
  }
  switch (image_mode) {
    case ImageReadMode::kGrayscale:
    case ImageReadMode::kColor:
    case ImageReadMode::kUnchanged:
      break;
    default:
      ThrowInputError("SequenceOptions.image_mode", "unknown read mode");
  }
  if (max_timestamp_skew_ns < 0) {
    ThrowInputError("SequenceOptions.max_timestamp_skew_ns",
                    "must be non-negative, got " + std::to_string(max_timestamp_skew_ns));
  }
  if (max_timestamp_skew_ns > 1'000'000'000) {
    ThrowInputError(
        "SequenceOptions.max_timestamp_skew_ns",
        "must be at most 1 s (1000000000), got " + std::to_string(max_timestamp_skew_ns));
  }
}

std::string SequenceIssue::ToString() const {
  std::string text = file;
  if (line > 0) text += ":" + std::to_string(line);
  if (frame) text += (text.empty() ? "" : ": ") + std::string("frame ") + std::to_string(*frame);
  return text.empty() ? what : text + ": " + what;
}

size_t MultiFrame::NumImages() const {
  size_t count = 0;
  for (const cv::Mat& image : images) count += image.empty() ? 0 : 1;
  return count;
}

SequenceReader::SequenceReader(std::filesystem::path root, const SequenceOptions& options)
    : root_(std::move(root)), options_(options) {
  options_.Check();
}

void SequenceReader::SetListing(std::vector<FrameEntry> entries, const std::string& listing_file) {
  if (entries.empty()) ThrowInputError(listing_file, "lists no usable frames");
  const size_t listed = entries.size();
  if (options_.start_frame >= listed) {
    ThrowInputError("SequenceOptions.start_frame", std::to_string(options_.start_frame) +
                                                       " is beyond the " + std::to_string(listed) +
                                                       " frames listed in " + listing_file);
  }
  size_t end = listed;
  if (options_.max_frames > 0) end = std::min(end, options_.start_frame + options_.max_frames);
  entries_.assign(std::make_move_iterator(entries.begin() + options_.start_frame),
                  std::make_move_iterator(entries.begin() + end));
  position_ = 0;
}

void SequenceReader::Report(SequenceIssue issue) { Record(std::move(issue), true); }

void SequenceReader::Record(SequenceIssue issue, bool log) {
  std::string key = issue.ToString();
  std::lock_guard<std::mutex> lock(issues_mutex_);
  if (!issue_keys_.insert(key).second) return;
  if (!log) {
    issues_.push_back(std::move(issue));
    return;
  }
  if (issues_.size() < kMaxLoggedIssues) {
    spdlog::warn("{}", key);
  } else if (issues_.size() == kMaxLoggedIssues) {
    spdlog::warn("{}: further sequence issues are recorded but not logged", root_.string());
  }
  issues_.push_back(std::move(issue));
}

void SequenceReader::ReportAndApplyPolicy(SequenceIssue issue) {
  const std::string message = issue.ToString();
  // Under kFail the exception carries the message; logging it too would repeat it.
  const bool fail = options_.missing_image == MissingImagePolicy::kFail;
  Record(std::move(issue), !fail);
  if (fail) throw InputError(message);
}

void SequenceReader::Seek(size_t index) {
  if (index > entries_.size()) {
    throw std::out_of_range("SequenceReader::Seek: index " + std::to_string(index) + " beyond " +
                            std::to_string(entries_.size()) + " frames");
  }
  position_ = index;
}

cv::Mat SequenceReader::ReadImage(const FrameEntry& entry, size_t camera,
                                  std::string* problem) const {
  const std::filesystem::path& path = entry.image_paths[camera];
  const std::string& name = rig_.camera(camera).name;
  if (!IsFile(path)) {
    *problem = "image of camera " + name + " not found";
    return {};
  }
  cv::Mat image;
  try {
    image = cv::imread(path.string(), ImreadFlags(options_.image_mode));
  } catch (const cv::Exception& error) {
    *problem = "cannot decode image of camera " + name + " (" + error.what() + ")";
    return {};
  }
  if (image.empty()) {
    *problem = "cannot decode image of camera " + name;
    return {};
  }
  const auto& model = rig_.camera(camera).model;
  if (model != nullptr && (image.cols != model->width() || image.rows != model->height())) {
    *problem = "image is " + std::to_string(image.cols) + "x" + std::to_string(image.rows) +
               " but camera " + name + " is calibrated for " + std::to_string(model->width()) +
               "x" + std::to_string(model->height());
    return {};
  }
  return image;
}

std::optional<MultiFrame> SequenceReader::Next() {
  const size_t num_cameras = rig_.size();
  while (position_ < entries_.size()) {
    const size_t index = position_++;
    const FrameEntry& entry = entries_[index];
    MultiFrame frame;
    frame.index = index;
    frame.frame = entry.frame;
    frame.timestamp_ns = entry.timestamp_ns;
    frame.images.resize(num_cameras);
    frame.image_paths = entry.image_paths;
    frame.camera_timestamps_ns = entry.camera_timestamps_ns;
    if (frame.camera_timestamps_ns.size() != num_cameras) {
      frame.camera_timestamps_ns.assign(num_cameras, entry.timestamp_ns);
    }

    bool skip = false;
    for (size_t camera = 0; camera < num_cameras && !skip; ++camera) {
      // Cameras missing from the listing were reported (and the policy applied) on opening.
      if (entry.image_paths[camera].empty()) continue;
      std::string problem;
      frame.images[camera] = ReadImage(entry, camera, &problem);
      if (problem.empty()) continue;
      const bool partial = options_.missing_image == MissingImagePolicy::kAllowPartial;
      ReportAndApplyPolicy({entry.image_paths[camera].string(), 0, entry.frame,
                            problem + PolicySuffix(options_.missing_image)});
      skip = !partial;
    }
    if (skip) continue;
    if (frame.NumImages() == 0) {
      Report({root_.string(), 0, entry.frame, "no readable image in any camera; frame skipped"});
      continue;
    }
    if (options_.read_perception && !perception_dir_.empty()) {
      frame.perception = ReadPerception(entry);
    }
    return frame;
  }
  return std::nullopt;
}

std::optional<FramePerception> SequenceReader::ReadPerceptionOf(size_t index) {
  const FrameEntry& entry = entries_.at(index);
  if (perception_dir_.empty()) return std::nullopt;
  return ReadPerception(entry);
}

std::optional<FramePerception> SequenceReader::ReadPerception(const FrameEntry& entry) {
  const std::optional<std::filesystem::path> path =
      FindPerceptionFile(perception_dir_, entry.frame);
  if (!path) return std::nullopt;
  const std::string source = path->string();
  try {
    FramePerception perception = ReadPerceptionJson(*path);
    if (perception.frame != entry.frame) {
      ThrowInputError(source, "frame: " + std::to_string(perception.frame) +
                                  " but the file belongs to frame " + std::to_string(entry.frame));
    }
    if (perception.timestamp_ns && *perception.timestamp_ns != entry.timestamp_ns) {
      ThrowInputError(source, "timestamp_ns: " + std::to_string(*perception.timestamp_ns) +
                                  " but frame " + std::to_string(entry.frame) + " is at " +
                                  std::to_string(entry.timestamp_ns));
    }
    ResolvePerceptionCameras(&perception, rig_, source);
    return perception;
  } catch (const InputError& error) {
    std::string what = error.what();
    if (StartsWith(what, source + ": ")) what = what.substr(source.size() + 2);
    // Bad perception never drops the images: the frame goes on without it.
    const bool fail = options_.missing_image == MissingImagePolicy::kFail;
    ReportAndApplyPolicy({source, 0, entry.frame, what + (fail ? "" : "; perception ignored")});
    return std::nullopt;
  }
}

std::optional<SequenceFormat> DetectSequenceFormat(const std::filesystem::path& path) {
  if (IsFile(path / "rig.yaml") && IsFile(path / "frames.csv")) return SequenceFormat::kNative;
  if (IsFile(path / "mav0" / "cam0" / "data.csv") || IsFile(path / "cam0" / "data.csv")) {
    return SequenceFormat::kEuroc;
  }
  if (IsFile(path / "calib.txt") && IsFile(path / "times.txt")) {
    for (int k = 0; k < 4; ++k) {
      if (IsDirectory(path / ("image_" + std::to_string(k)))) return SequenceFormat::kKitti;
    }
  }
  return std::nullopt;
}

std::unique_ptr<SequenceReader> OpenSequence(const std::filesystem::path& path,
                                             const SequenceOptions& options) {
  std::error_code error;
  if (!std::filesystem::exists(path, error)) ThrowInputError(path.string(), "does not exist");
  if (!IsDirectory(path)) ThrowInputError(path.string(), "not a sequence folder (not a directory)");
  const std::optional<SequenceFormat> format = DetectSequenceFormat(path);
  if (!format) {
    std::string hint;
    if (IsFile(path / "rig.yaml")) hint = " (has rig.yaml but no frames.csv)";
    if (IsFile(path / "frames.csv")) hint = " (has frames.csv but no rig.yaml)";
    ThrowInputError(path.string(),
                    "not a recognised sequence folder" + hint +
                        ": expected rig.yaml + frames.csv (native), mav0/cam0/data.csv "
                        "(EuRoC/ASL) or calib.txt + times.txt + image_0/ (KITTI odometry)");
  }
  return OpenSequence(path, *format, options);
}

std::unique_ptr<SequenceReader> OpenSequence(const std::filesystem::path& path,
                                             SequenceFormat format,
                                             const SequenceOptions& options) {
  switch (format) {
    case SequenceFormat::kNative:
      return std::make_unique<NativeSequenceReader>(path, options);
    case SequenceFormat::kEuroc:
      return std::make_unique<EurocSequenceReader>(path, options);
    case SequenceFormat::kKitti:
      return std::make_unique<KittiSequenceReader>(path, options);
  }
  ThrowInputError(path.string(), "unknown sequence format");
}

}  // namespace mcoo
