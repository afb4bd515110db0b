#include "slam/sequence/kitti_sequence.h"

#include <cmath>
#include <cstdio>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <opencv2/imgcodecs.hpp>

#include "graph/util/error.h"
#include "graph/util/string_util.h"
#include "slam/camera/camera_model.h"
#include "slam/sequence/sequence_internal.h"

namespace mcoo {
namespace {

using sequence_internal::IsDirectory;
using sequence_internal::IsFile;

constexpr int kMaxKittiCameras = 4;

std::string ImageName(int64_t frame) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%06lld.png", static_cast<long long>(frame));
  return buffer;
}

// The pinhole camera and body_from_cam of a rectified KITTI projection matrix.
RigCamera KittiCamera(const Eigen::Matrix<double, 3, 4>& projection, int kitti_index, int width,
                      int height, const std::string& source) {
  const std::string key = "P" + std::to_string(kitti_index);
  const Eigen::Matrix3d intrinsics = projection.leftCols<3>();
  const double scale = std::max(1.0, intrinsics.cwiseAbs().maxCoeff());
  const double tolerance = 1e-9 * scale;
  if (std::abs(intrinsics(0, 1)) > tolerance || std::abs(intrinsics(1, 0)) > tolerance ||
      std::abs(intrinsics(2, 0)) > tolerance || std::abs(intrinsics(2, 1)) > tolerance ||
      std::abs(intrinsics(2, 2) - 1.0) > 1e-9) {
    ThrowInputError(source, key +
                                ": not a rectified projection K [I | t] with K = "
                                "[fx 0 cx; 0 fy cy; 0 0 1]");
  }
  RigCamera camera;
  camera.name = "cam" + std::to_string(kitti_index);
  camera.model = CreateCameraModel(
      ProjectionType::kPinhole, DistortionType::kNone, width, height,
      {intrinsics(0, 0), intrinsics(1, 1), intrinsics(0, 2), intrinsics(1, 2)}, {});
  // P_k = K [I | t_k] maps cam0 points: x_camk = x_cam0 + t_k, so cam k sits at -t_k.
  const Eigen::Vector3d camk_from_cam0_translation = intrinsics.inverse() * projection.col(3);
  camera.body_from_cam = Rigid3d(Eigen::Quaterniond::Identity(), -camk_from_cam0_translation);
  return camera;
}

}  // namespace

std::map<int, Eigen::Matrix<double, 3, 4>> ParseKittiCalib(const std::string& text,
                                                           const std::string& source) {
  std::map<int, Eigen::Matrix<double, 3, 4>> projections;
  const std::vector<std::string> lines = Split(text, '\n');
  for (size_t i = 0; i < lines.size(); ++i) {
    const std::string line = Trim(lines[i]);
    const std::string location = source + ":" + std::to_string(i + 1);
    const size_t colon = line.find(':');
    if (colon == std::string::npos) continue;
    const std::string key = Trim(line.substr(0, colon));
    if (key.size() != 2 || key[0] != 'P' || key[1] < '0' || key[1] > '9') continue;
    const int index = key[1] - '0';
    const std::vector<std::string> fields = SplitWhitespace(line.substr(colon + 1));
    if (fields.size() != 12) {
      ThrowInputError(location,
                      key + ": expected 12 numbers, got " + std::to_string(fields.size()));
    }
    Eigen::Matrix<double, 3, 4> projection;
    for (int j = 0; j < 12; ++j) {
      const std::optional<double> value = ParseDouble(fields[j]);
      if (!value) ThrowInputError(location, key + ": '" + fields[j] + "' is not a finite number");
      projection(j / 4, j % 4) = *value;
    }
    if (projections.count(index) > 0) ThrowInputError(location, key + " given twice");
    projections[index] = projection;
  }
  return projections;
}

KittiSequenceReader::KittiSequenceReader(const std::filesystem::path& root,
                                         const SequenceOptions& options)
    : SequenceReader(root, options) {
  const std::filesystem::path calib_path = root / "calib.txt";
  const std::filesystem::path times_path = root / "times.txt";
  if (!IsFile(calib_path)) ThrowInputError(calib_path.string(), "missing KITTI calibration");
  if (!IsFile(times_path)) ThrowInputError(times_path.string(), "missing KITTI timestamps");

  std::string calib_text;
  for (const std::string& line : sequence_internal::ReadTextLines(calib_path)) {
    calib_text += line + "\n";
  }
  const auto projections = ParseKittiCalib(calib_text, calib_path.string());

  std::vector<int> kitti_indices;
  for (int k = 0; k < kMaxKittiCameras; ++k) {
    if (IsDirectory(root / ("image_" + std::to_string(k)))) kitti_indices.push_back(k);
  }
  if (kitti_indices.empty()) {
    ThrowInputError(root.string(), "no image_0 .. image_3 folder in a KITTI sequence");
  }
  for (const int k : kitti_indices) {
    if (projections.count(k) == 0) {
      ThrowInputError(calib_path.string(),
                      "no P" + std::to_string(k) + " line for image_" + std::to_string(k) + "/");
    }
  }

  const bool fail = options.missing_image == MissingImagePolicy::kFail;
  const std::string skipped = fail ? "" : "; frame skipped";
  const std::string times = times_path.string();
  std::vector<FrameEntry> entries;
  int64_t frame = 0;
  std::optional<int64_t> last_timestamp;
  std::string last_text;
  const std::vector<std::string> lines = sequence_internal::ReadTextLines(times_path);
  for (size_t i = 0; i < lines.size(); ++i) {
    if (Trim(lines[i]).empty()) continue;
    const int line = static_cast<int>(i + 1);
    const int64_t this_frame = frame++;
    const std::optional<double> seconds = ParseDouble(lines[i]);
    if (!seconds || std::abs(*seconds) > 9.0e9) {
      ReportAndApplyPolicy(
          {times, line, this_frame, "'" + Trim(lines[i]) + "' is not a time in seconds" + skipped});
      continue;
    }
    const int64_t timestamp_ns = std::llround(*seconds * 1e9);
    if (last_timestamp && timestamp_ns <= *last_timestamp) {
      ReportAndApplyPolicy({times, line, this_frame,
                            "time " + Trim(lines[i]) + " s is not after the previous frame's " +
                                last_text + " s" + skipped});
      continue;
    }
    last_timestamp = timestamp_ns;
    last_text = Trim(lines[i]);
    FrameEntry entry;
    entry.frame = this_frame;
    entry.timestamp_ns = timestamp_ns;
    for (const int k : kitti_indices) {
      entry.image_paths.push_back(root / ("image_" + std::to_string(k)) / ImageName(this_frame));
    }
    entries.push_back(std::move(entry));
  }
  if (frame == 0) ThrowInputError(times, "lists no frames");
  if (entries.empty()) ThrowInputError(times, "lists no usable frames");

  // Resolution of each camera from its first listed image.
  for (size_t c = 0; c < kitti_indices.size(); ++c) {
    const std::filesystem::path& first = entries.front().image_paths[c];
    cv::Mat image;
    if (IsFile(first)) {
      try {
        image = cv::imread(first.string(), cv::IMREAD_UNCHANGED);
      } catch (const cv::Exception&) {
        image.release();
      }
    }
    if (image.empty()) {
      ThrowInputError(first.string(),
                      "cannot read the first image of a KITTI camera (needed for its resolution)");
    }
    rig_.AddCamera(KittiCamera(projections.at(kitti_indices[c]), kitti_indices[c], image.cols,
                               image.rows, calib_path.string()));
  }
  // The body frame is cam0's: x right, y down, z forward.
  rig_.set_body_up(Eigen::Vector3d(0.0, -1.0, 0.0));
  rig_.Check(calib_path.string());
  SetListing(std::move(entries), times);

  if (IsFile(root / "poses.txt")) {
    ground_truth_ = GroundTruthFile{root / "poses.txt", GroundTruthFormat::kKittiPoses};
  } else {
    // The official layout: dataset/sequences/NN/ and dataset/poses/NN.txt.
    const std::filesystem::path folder = root.has_filename() ? root : root.parent_path();
    const std::filesystem::path poses =
        folder.parent_path().parent_path() / "poses" / (folder.filename().string() + ".txt");
    if (!folder.filename().empty() && IsFile(poses)) {
      ground_truth_ = GroundTruthFile{poses, GroundTruthFormat::kKittiPoses};
    }
  }
  if (IsDirectory(root / "perception")) perception_dir_ = root / "perception";
}

}  // namespace mcoo
