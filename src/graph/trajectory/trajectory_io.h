#pragma once

#include <cstdint>
#include <iosfwd>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "graph/geometry/rigid3.h"

namespace mcoo {

// Timestamps are stored as integer nanoseconds. A double holds only ~16
// significant digits, so 1403636579.763555584 s would lose its last digits;
// int64 nanoseconds represent every Unix time of the next ~290 years exactly,
// and make timestamp differences exact.
using TimestampNs = int64_t;

constexpr TimestampNs kNanosecondsPerSecond = 1'000'000'000;

// Seconds as a double (for printing and arithmetic on differences).
inline double NsToSeconds(TimestampNs ns) {
  return static_cast<double>(ns) / static_cast<double>(kNanosecondsPerSecond);
}

// Parses a time in seconds ("1403636579.763555584", "1.038752e-01", "-3")
// exactly into nanoseconds, rounding half away from zero past the ninth
// decimal. Returns nullopt for text that is not a number or that overflows.
std::optional<TimestampNs> ParseSecondsToNs(std::string_view text);

// Formats nanoseconds as seconds with nine decimals ("1403636579.763555584").
std::string FormatNsAsSeconds(TimestampNs ns);

// On-disk trajectory formats.
enum class TrajectoryFormat {
  kAuto,   // detect from the content (reading only)
  kTum,    // "t tx ty tz qx qy qz qw", t in seconds
  kKitti,  // 12 numbers: row-major 3x4 world_from_cam, one line per frame
  kEuroc,  // "t_ns, px, py, pz, qw, qx, qy, qz[, ...]" (quaternion w first)
};

// One pose of a trajectory: where the body was at a time.
struct StampedPose {
  TimestampNs timestamp_ns = 0;
  Rigid3d world_from_body;
};

// A sequence of poses in increasing time order.
struct Trajectory {
  std::vector<StampedPose> poses;
  // False when the source had no times (KITTI without a times file); poses
  // then carry their index as the time in seconds and are associated by index.
  bool has_timestamps = true;
  // Where the trajectory came from (a path, or a name in tests), for messages.
  std::string source;
  // The format it was read from (kAuto when built in memory).
  TrajectoryFormat format = TrajectoryFormat::kAuto;

  size_t size() const { return poses.size(); }
  bool empty() const { return poses.empty(); }
};

// "auto", "tum", "kitti", "euroc".
std::string TrajectoryFormatName(TrajectoryFormat format);

// Parses a format name (case-insensitive); throws InputError naming `what`
// (e.g. "--format") for anything else.
TrajectoryFormat ParseTrajectoryFormat(std::string_view name, const std::string& what);

// Options for reading trajectories.
struct TrajectoryReadOptions {
  // The file format; kAuto inspects the first data line.
  TrajectoryFormat format = TrajectoryFormat::kAuto;
  // KITTI only: a file with one time in seconds per line, one per pose.
  // Without it a KITTI trajectory has no timestamps.
  std::string times_path;
  // Quaternions (TUM, EuRoC) whose norm differs from 1 by more than this are
  // rejected (they usually mean columns in the wrong order); others are
  // normalized. Must be in (0, 1).
  double quaternion_norm_tolerance = 1e-2;
  // KITTI rotation blocks must satisfy max |R^T R - I| <= this. Must be in
  // (0, 0.1].
  double kitti_rotation_tolerance = 1e-4;

  // Throws InputError naming the violated constraint.
  void Check() const;
};

// Guesses the format from the comments before and the first data line of
// `content`: a EuRoC header comment ("#timestamp [ns]", "p_RS_R_x") or a
// non-numeric comma-separated header -> EuRoC; 12 fields -> KITTI; 17 fields,
// or 8+ comma-separated fields starting with a nanosecond-size integer (16+
// digits) -> EuRoC; other 8-field lines -> TUM. Throws InputError naming
// `source` and the line when nothing fits or there is no data.
TrajectoryFormat DetectTrajectoryFormat(std::string_view content, const std::string& source);

// Parses trajectory text in a known format (not kAuto: use
// DetectTrajectoryFormat first). `source` names the input in error messages
// ("poses.txt:17: expected 12 numbers, got 11"); options.times_path is
// ignored (see AttachTimestamps). TUM times are seconds, unless the first
// one is a nanosecond-size integer: then the whole file is in nanoseconds (as
// some SLAM systems write). EuRoC times are integer nanoseconds; EuRoC
// columns after the quaternion are ignored. Throws InputError on empty input,
// malformed lines, non-finite numbers, bad quaternions or rotations and
// timestamps that do not strictly increase.
Trajectory ParseTrajectory(std::string_view content, TrajectoryFormat format,
                           const std::string& source, const TrajectoryReadOptions& options = {});

// Gives a trajectory without timestamps (KITTI) one time per pose, read from
// `times_source`. Throws InputError when the counts differ.
void AttachTimestamps(const std::vector<TimestampNs>& times, const std::string& times_source,
                      Trajectory* trajectory);

// Reads a trajectory file, detecting the format when options.format is kAuto,
// and attaches options.times_path for KITTI. Throws InputError when a file
// cannot be read or is malformed.
Trajectory ReadTrajectory(const std::string& path, const TrajectoryReadOptions& options = {});

// Parses a times file: one time in seconds per line, '#' comments and blank
// lines allowed, strictly increasing.
std::vector<TimestampNs> ParseTimestamps(std::string_view content, const std::string& source);
std::vector<TimestampNs> ReadTimestamps(const std::string& path);

// Writers. Numbers are written in the shortest form that reads back to the
// same double; times with nine decimals (exact).
// TUM: "t tx ty tz qx qy qz qw", with a '#' header line.
void WriteTum(std::ostream& out, const Trajectory& trajectory);
// KITTI: 12 numbers per line; times go to a separate file (WriteTimestamps).
void WriteKitti(std::ostream& out, const Trajectory& trajectory);
// EuRoC: "#timestamp [ns],p_RS_R_x [m],...,q_RS_z []" header, 8 columns.
void WriteEuroc(std::ostream& out, const Trajectory& trajectory);
// One time in seconds per line.
void WriteTimestamps(std::ostream& out, const Trajectory& trajectory);

// Writes `trajectory` to `path` in `format` (not kAuto). Throws InputError
// when the file cannot be written.
void WriteTrajectory(const std::string& path, const Trajectory& trajectory,
                     TrajectoryFormat format);

}  // namespace mcoo
