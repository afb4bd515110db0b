#include "slam/sequence/euroc_sequence.h"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "graph/util/error.h"
#include "graph/util/string_util.h"
#include "slam/rig/rig_io.h"
#include "slam/sequence/sequence_internal.h"

namespace mcoo {
namespace {

using sequence_internal::IsDirectory;
using sequence_internal::IsFile;
using sequence_internal::PolicySuffix;

// One image of one camera stream.
struct StreamImage {
  int64_t timestamp_ns = 0;
  std::filesystem::path path;
  int line = 0;     // in data.csv
  int64_t row = 0;  // data row, counted from 0 including bad rows
};

std::string FormatMs(int64_t nanoseconds) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.3f ms", static_cast<double>(nanoseconds) * 1e-6);
  return buffer;
}

// Reads camK/data.csv; bad or out-of-order rows go to `report` and are dropped.
std::vector<StreamImage> ReadStream(const std::filesystem::path& csv_path,
                                    const std::filesystem::path& data_dir,
                                    const std::string& skipped,
                                    const std::function<void(SequenceIssue)>& report) {
  const std::string csv = csv_path.string();
  std::vector<StreamImage> images;
  int64_t row = 0;
  std::optional<int64_t> last_timestamp;
  const std::vector<std::string> lines = sequence_internal::ReadTextLines(csv_path);
  for (size_t i = 0; i < lines.size(); ++i) {
    const std::string trimmed = Trim(lines[i]);
    if (trimmed.empty() || trimmed.front() == '#') continue;
    const int line = static_cast<int>(i + 1);
    const int64_t this_row = row++;
    std::vector<std::string> fields = Split(trimmed, ',');
    for (std::string& field : fields) field = Trim(field);
    if (fields.size() < 2 || fields[1].empty()) {
      report({csv, line, std::nullopt, "expected 'timestamp_ns,filename'" + skipped});
      continue;
    }
    const std::optional<long long> timestamp = ParseInt(fields[0]);
    if (!timestamp) {
      report(
          {csv, line, std::nullopt, "timestamp '" + fields[0] + "' is not an integer" + skipped});
      continue;
    }
    if (last_timestamp && *timestamp <= *last_timestamp) {
      report({csv, line, std::nullopt,
              "timestamp " + std::to_string(*timestamp) + " is not after the previous row's " +
                  std::to_string(*last_timestamp) + skipped});
      continue;
    }
    last_timestamp = *timestamp;
    images.push_back(
        {*timestamp, sequence_internal::ResolvePath(data_dir, fields[1]), line, this_row});
  }
  return images;
}

}  // namespace

EurocSequenceReader::EurocSequenceReader(const std::filesystem::path& root,
                                         const SequenceOptions& options)
    : SequenceReader(root, options) {
  const std::filesystem::path mav0 =
      IsFile(root / "mav0" / "cam0" / "data.csv") ? root / "mav0" : root;
  if (!IsFile(mav0 / "cam0" / "data.csv")) {
    ThrowInputError(root.string(), "not an EuRoC/ASL folder: no mav0/cam0/data.csv");
  }
  std::vector<std::filesystem::path> camera_dirs;
  for (int k = 0; IsFile(mav0 / ("cam" + std::to_string(k)) / "data.csv"); ++k) {
    camera_dirs.push_back(mav0 / ("cam" + std::to_string(k)));
  }
  for (size_t k = 0; k < camera_dirs.size(); ++k) {
    const std::filesystem::path sensor = camera_dirs[k] / "sensor.yaml";
    if (!IsFile(sensor)) ThrowInputError(sensor.string(), "missing camera calibration");
    rig_.AddCamera(ReadEurocSensorYaml(sensor, "cam" + std::to_string(k)));
  }
  rig_.Check(mav0.string());

  const MissingImagePolicy policy = options.missing_image;
  const bool fail = policy == MissingImagePolicy::kFail;
  const auto report = [this](SequenceIssue issue) { ReportAndApplyPolicy(std::move(issue)); };
  std::vector<std::vector<StreamImage>> streams;
  streams.reserve(camera_dirs.size());
  for (const std::filesystem::path& dir : camera_dirs) {
    streams.push_back(
        ReadStream(dir / "data.csv", dir / "data", fail ? "" : "; row skipped", report));
  }

  const int64_t skew = options.max_timestamp_skew_ns;
  const size_t num_cameras = camera_dirs.size();
  std::vector<std::vector<int64_t>> stream_times(num_cameras);
  std::vector<std::vector<bool>> used(num_cameras);
  for (size_t k = 0; k < num_cameras; ++k) {
    for (const StreamImage& image : streams[k]) stream_times[k].push_back(image.timestamp_ns);
    used[k].assign(streams[k].size(), false);
  }

  std::vector<FrameEntry> entries;
  for (const StreamImage& reference : streams[0]) {
    FrameEntry entry;
    entry.frame = reference.row;
    entry.timestamp_ns = reference.timestamp_ns;
    entry.image_paths.resize(num_cameras);
    entry.camera_timestamps_ns.assign(num_cameras, reference.timestamp_ns);
    entry.image_paths[0] = reference.path;
    bool keep = true;
    for (size_t k = 1; k < num_cameras; ++k) {
      const std::vector<int64_t>& times = stream_times[k];
      const auto it = std::lower_bound(times.begin(), times.end(), reference.timestamp_ns);
      std::optional<size_t> nearest;
      int64_t nearest_dt = std::numeric_limits<int64_t>::max();
      const size_t upper = static_cast<size_t>(it - times.begin());
      for (const size_t candidate : {upper, upper - 1}) {
        if (candidate >= times.size() || used[k][candidate]) continue;
        const int64_t dt = std::llabs(times[candidate] - reference.timestamp_ns);
        if (dt < nearest_dt) {
          nearest = candidate;
          nearest_dt = dt;
        }
      }
      if (nearest && nearest_dt <= skew) {
        used[k][*nearest] = true;
        entry.image_paths[k] = streams[k][*nearest].path;
        entry.camera_timestamps_ns[k] = streams[k][*nearest].timestamp_ns;
        continue;
      }
      const std::string name = "cam" + std::to_string(k);
      const std::string nearest_text =
          nearest ? " (nearest unmatched is " + FormatMs(nearest_dt) + " away)" : "";
      ReportAndApplyPolicy({(camera_dirs[k] / "data.csv").string(), 0, entry.frame,
                            "no " + name + " image within " + FormatMs(skew) +
                                " of cam0 timestamp " + std::to_string(reference.timestamp_ns) +
                                nearest_text + PolicySuffix(policy)});
      keep = keep && policy == MissingImagePolicy::kAllowPartial;
    }
    if (keep) entries.push_back(std::move(entry));
  }
  for (size_t k = 1; k < num_cameras; ++k) {
    for (size_t j = 0; j < streams[k].size(); ++j) {
      if (used[k][j]) continue;
      const StreamImage& image = streams[k][j];
      ReportAndApplyPolicy({image.path.string(), 0, std::nullopt,
                            "cam" + std::to_string(k) + " image at " +
                                std::to_string(image.timestamp_ns) +
                                " ns matches no cam0 image within " + FormatMs(skew) +
                                (fail ? "" : "; image ignored")});
    }
  }
  SetListing(std::move(entries), (mav0 / "cam0" / "data.csv").string());

  const std::filesystem::path truth = mav0 / "state_groundtruth_estimate0" / "data.csv";
  if (IsFile(truth)) ground_truth_ = GroundTruthFile{truth, GroundTruthFormat::kEurocCsv};
  for (const std::filesystem::path& dir :
       {root / "perception", mav0 / "perception", mav0.parent_path() / "perception"}) {
    if (IsDirectory(dir)) {
      perception_dir_ = dir;
      break;
    }
  }
}

}  // namespace mcoo
