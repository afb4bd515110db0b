#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_set>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "slam/rig/rig.h"
#include "slam/sequence/perception.h"

namespace mcoo {

// Streaming readers for synchronized multi-camera image sequences. Opening a
// sequence reads its calibration and frame listing only; images (and
// perception files) are read one multi-frame at a time by Next().
// docs/sequences.md describes the folder layouts.

enum class SequenceFormat {
  kNative,  // rig.yaml + frames.csv (+ perception/, groundtruth.tum)
  kEuroc,   // EuRoC/ASL: mav0/camK/{data.csv,sensor.yaml,data/}
  kKitti,   // KITTI odometry: calib.txt, times.txt, image_K/NNNNNN.png
};
std::string_view SequenceFormatName(SequenceFormat format);  // "native", "euroc", "kitti"
std::optional<SequenceFormat> ParseSequenceFormat(std::string_view name);

// What happens to a multi-frame one of whose images is missing from the
// listing, absent on disk, undecodable, of the wrong size, or (EuRoC) has no
// partner within the timestamp tolerance. Every case is reported first.
enum class MissingImagePolicy {
  kSkipFrame,     // "skip_frame": drop the multi-frame, go on with the next
  kFail,          // "fail": throw InputError naming the file and frame
  kAllowPartial,  // "allow_partial": keep the multi-frame with that camera's image empty
};
std::string_view MissingImagePolicyName(MissingImagePolicy policy);
std::optional<MissingImagePolicy> ParseMissingImagePolicy(std::string_view name);

enum class ImageReadMode {
  kGrayscale,  // "grayscale": CV_8UC1
  kColor,      // "color": CV_8UC3, BGR
  kUnchanged,  // "unchanged": as stored (depth and channels of the file)
};
std::string_view ImageReadModeName(ImageReadMode mode);
std::optional<ImageReadMode> ParseImageReadMode(std::string_view name);

struct SequenceOptions {
  // Handling of missing, unreadable or unmatched images (see MissingImagePolicy).
  MissingImagePolicy missing_image = MissingImagePolicy::kSkipFrame;
  // EuRoC/ASL: the largest |t_camK - t_cam0| at which a camK image joins the
  // cam0 image's multi-frame. 1 ms suits hardware-triggered rigs; keep it
  // below half the frame period so that matches are unambiguous.
  int64_t max_timestamp_skew_ns = 1'000'000;
  // How images are decoded.
  ImageReadMode image_mode = ImageReadMode::kGrayscale;
  // Index in the listing of the first multi-frame to deliver.
  size_t start_frame = 0;
  // Deliver at most this many listed multi-frames; 0 means all.
  size_t max_frames = 0;
  // Read perception/<frame>.json where present.
  bool read_perception = true;

  // Throws InputError naming the violated field.
  void Check() const;
};

// A problem found while indexing or reading a sequence.
struct SequenceIssue {
  std::string file;              // the file concerned (listing, image or JSON)
  int line = 0;                  // 1-based line in `file`; 0 when not about a line
  std::optional<int64_t> frame;  // the source frame number, when one is concerned
  std::string what;              // the problem and what was done about it

  // "seq/frames.csv:12: frame 7: timestamp not increasing; frame skipped".
  std::string ToString() const;
};

enum class GroundTruthFormat {
  kTum,         // groundtruth.tum: "t_s tx ty tz qx qy qz qw", world_from_body
  kEurocCsv,    // state_groundtruth_estimate0/data.csv: ns, p, q (w x y z), body = IMU
  kKittiPoses,  // poses.txt: 12 numbers (3x4 world_from_cam0) per frame, times from times.txt
};

struct GroundTruthFile {
  std::filesystem::path path;
  GroundTruthFormat format = GroundTruthFormat::kTum;
};

// One synchronized multi-frame.
struct MultiFrame {
  size_t index = 0;             // position in the reader's listing, in [0, size())
  int64_t frame = 0;            // frame number in the source (names perception/<frame>.json)
  int64_t timestamp_ns = 0;     // the multi-frame's time (cam0's for EuRoC)
  std::vector<cv::Mat> images;  // one per rig camera; empty when missing
  std::vector<int64_t> camera_timestamps_ns;       // one per rig camera: its capture time
  std::vector<std::filesystem::path> image_paths;  // one per rig camera; empty when not listed
  std::optional<FramePerception> perception;       // cameras resolved against the rig

  // Number of cameras with an image.
  size_t NumImages() const;
  // True when every camera has an image.
  bool complete() const { return NumImages() == images.size(); }
};

// A sequence opened for streaming. Not thread-safe; one reader per consumer.
class SequenceReader {
 public:
  virtual ~SequenceReader() = default;
  SequenceReader(const SequenceReader&) = delete;
  SequenceReader& operator=(const SequenceReader&) = delete;

  virtual SequenceFormat format() const = 0;

  // The folder the sequence was opened from.
  const std::filesystem::path& root() const { return root_; }
  const Rig& rig() const { return rig_; }
  const SequenceOptions& options() const { return options_; }

  // Number of multi-frames listed (after start_frame/max_frames and after
  // dropping listing entries the policy skips). Next() may still skip some
  // whose images turn out unreadable.
  size_t size() const { return entries_.size(); }
  // Frame number and timestamp of listing entry `index`, without reading images.
  int64_t frame_number(size_t index) const { return entries_.at(index).frame; }
  int64_t timestamp_ns(size_t index) const { return entries_.at(index).timestamp_ns; }

  // Reads the next multi-frame, applying the policy to unreadable images;
  // nullopt at the end. Throws InputError under MissingImagePolicy::kFail.
  std::optional<MultiFrame> Next();
  // Makes the next Next() start at listing entry `index` (size() = the end).
  // Throws std::out_of_range beyond size().
  void Seek(size_t index);
  void Reset() { Seek(0); }
  // Listing entry Next() will try next.
  size_t position() const { return position_; }
  // The perception (detections) of listing entry `index`, or nullopt when it
  // has none or it is malformed (reported like Next() does; InputError under
  // MissingImagePolicy::kFail). For readers opened with read_perception =
  // false whose consumer needs only some frames' detections (`mcoo run`
  // reads them for keyframes only). Throws std::out_of_range beyond size().
  // Safe to call from another thread while one thread calls Next().
  std::optional<FramePerception> ReadPerceptionOf(size_t index);

  // Problems reported so far (opening and reading), without repeats.
  const std::vector<SequenceIssue>& issues() const { return issues_; }
  // The ground-truth trajectory file, when the sequence has one.
  const std::optional<GroundTruthFile>& ground_truth() const { return ground_truth_; }
  // The folder searched for <frame>.json; empty when there is none.
  const std::filesystem::path& perception_dir() const { return perception_dir_; }

 protected:
  // One listed multi-frame; empty image paths mark cameras missing from the listing.
  struct FrameEntry {
    int64_t frame = 0;
    int64_t timestamp_ns = 0;
    std::vector<int64_t> camera_timestamps_ns;
    std::vector<std::filesystem::path> image_paths;
  };

  // Checks the options (InputError on a bad field).
  SequenceReader(std::filesystem::path root, const SequenceOptions& options);

  // Called by subclass constructors once rig_ and the listing are known:
  // applies start_frame/max_frames; throws InputError naming `listing_file`
  // when no frame remains.
  void SetListing(std::vector<FrameEntry> entries, const std::string& listing_file);

  // Records an issue (once) and logs the first few as warnings.
  void Report(SequenceIssue issue);
  // Reports, then throws InputError with the issue under MissingImagePolicy::kFail.
  void ReportAndApplyPolicy(SequenceIssue issue);

  // Perception of one entry, or nullopt. The default reads
  // perception_dir_/<frame>.json and resolves it against the rig.
  virtual std::optional<FramePerception> ReadPerception(const FrameEntry& entry);

  Rig rig_;
  std::optional<GroundTruthFile> ground_truth_;
  std::filesystem::path perception_dir_;

 private:
  cv::Mat ReadImage(const FrameEntry& entry, size_t camera, std::string* problem) const;
  void Record(SequenceIssue issue, bool log);

  std::filesystem::path root_;
  SequenceOptions options_;
  std::vector<FrameEntry> entries_;
  size_t position_ = 0;
  // Guards issues_ and issue_keys_ (ReadPerceptionOf may run beside Next).
  std::mutex issues_mutex_;
  std::vector<SequenceIssue> issues_;
  std::unordered_set<std::string> issue_keys_;
};

// The format of the sequence folder at `path`, or nullopt when none matches.
std::optional<SequenceFormat> DetectSequenceFormat(const std::filesystem::path& path);

// Opens the sequence at `path`, detecting its format. Throws InputError naming
// the path when it does not exist or matches no format, and the file/field on
// malformed calibration or listing.
std::unique_ptr<SequenceReader> OpenSequence(const std::filesystem::path& path,
                                             const SequenceOptions& options = {});
std::unique_ptr<SequenceReader> OpenSequence(const std::filesystem::path& path,
                                             SequenceFormat format,
                                             const SequenceOptions& options = {});

}  // namespace mcoo
