#include "graph/trajectory/trajectory_io.h"

#include <charconv>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <ostream>
#include <sstream>
#include <stdexcept>
#include <system_error>

#include "graph/util/error.h"
#include "graph/util/string_util.h"

namespace mcoo {
namespace {

constexpr uint64_t kMaxNs = static_cast<uint64_t>(std::numeric_limits<int64_t>::max());

// A time of at least this many units is taken to be in nanoseconds (1e15 s
// would be 31 million years).
constexpr size_t kNanosecondDigits = 16;

// "source:line" for messages.
std::string Location(const std::string& source, size_t line_number) {
  return source + ":" + std::to_string(line_number);
}

// One non-blank, non-comment line, split into fields.
struct DataLine {
  size_t number = 0;  // 1-based line number in the file
  std::vector<std::string> fields;
  bool comma_separated = false;
};

// Splits on commas when the line has any (fields trimmed, empty fields are an
// error), otherwise on whitespace.
DataLine SplitDataLine(std::string_view text, size_t number, const std::string& source) {
  DataLine line;
  line.number = number;
  line.comma_separated = text.find(',') != std::string_view::npos;
  if (!line.comma_separated) {
    line.fields = SplitWhitespace(text);
    return line;
  }
  for (const std::string& field : Split(text, ',')) line.fields.push_back(Trim(field));
  for (size_t i = 0; i < line.fields.size(); ++i) {
    if (line.fields[i].empty()) {
      ThrowInputError(Location(source, number),
                      "field " + std::to_string(i + 1) + " is empty (stray comma?)");
    }
  }
  return line;
}

// Calls `visit(DataLine)` for every line that is neither blank nor a '#'
// comment, and `comment(text)` for comment lines.
template <typename Visit, typename Comment>
void ForEachLine(std::string_view content, const std::string& source, Visit visit,
                 Comment comment) {
  size_t number = 0;
  size_t start = 0;
  while (start <= content.size()) {
    size_t end = content.find('\n', start);
    if (end == std::string_view::npos) end = content.size();
    ++number;
    const std::string trimmed = Trim(content.substr(start, end - start));
    if (!trimmed.empty()) {
      if (trimmed.front() == '#') {
        comment(trimmed);
      } else if (!visit(SplitDataLine(trimmed, number, source))) {
        return;
      }
    }
    if (end == content.size()) break;
    start = end + 1;
  }
}

bool IsDigits(std::string_view text) {
  if (text.empty()) return false;
  for (char c : text) {
    if (c < '0' || c > '9') return false;
  }
  return true;
}

// An unsigned integer with so many digits that it must be nanoseconds.
bool LooksLikeNanoseconds(std::string_view field) {
  return IsDigits(field) && field.size() >= kNanosecondDigits;
}

bool IsEurocHeader(std::string_view comment) {
  const std::string lower = ToLower(comment);
  return lower.find("p_rs_r") != std::string::npos ||
         lower.find("timestamp [ns]") != std::string::npos;
}

// Parses fields [first, first + count) as finite numbers.
std::vector<double> ParseNumbers(const DataLine& line, size_t first, size_t count,
                                 const std::string& source) {
  std::vector<double> values;
  values.reserve(count);
  for (size_t i = first; i < first + count; ++i) {
    const std::string& field = line.fields[i];
    const std::optional<double> value = ParseDouble(field);
    if (!value) {
      const double loose = std::strtod(field.c_str(), nullptr);
      const bool non_finite = std::isnan(loose) || std::isinf(loose);
      ThrowInputError(Location(source, line.number),
                      "field " + std::to_string(i + 1) + " ('" + field + "') is " +
                          (non_finite ? "not finite" : "not a number"));
    }
    values.push_back(*value);
  }
  return values;
}

void RequireFieldCount(const DataLine& line, size_t expected, bool at_least,
                       const std::string& source, const std::string& format_hint) {
  const size_t got = line.fields.size();
  if (got == expected || (at_least && got > expected)) return;
  ThrowInputError(Location(source, line.number),
                  "expected " + std::string(at_least ? "at least " : "") +
                      std::to_string(expected) + " numbers, got " + std::to_string(got) + " (" +
                      format_hint + ")");
}

Eigen::Quaterniond MakeQuaternion(double w, double x, double y, double z, const DataLine& line,
                                  const std::string& source, double tolerance) {
  const Eigen::Quaterniond q(w, x, y, z);
  const double norm = q.norm();
  if (std::abs(norm - 1.0) > tolerance) {
    std::ostringstream why;
    why << "quaternion norm " << norm << " is not close to 1 (tolerance " << tolerance
        << "); the columns may be in the wrong order";
    ThrowInputError(Location(source, line.number), why.str());
  }
  return q.normalized();
}

TimestampNs ParseSecondsField(const std::string& field, const DataLine& line,
                              const std::string& source) {
  const std::optional<TimestampNs> ns = ParseSecondsToNs(field);
  if (!ns) {
    ThrowInputError(Location(source, line.number),
                    "timestamp '" + field + "' is not a number of seconds in range");
  }
  return *ns;
}

TimestampNs ParseNanosecondsField(const std::string& field, const DataLine& line,
                                  const std::string& source) {
  const std::string_view digits =
      !field.empty() && field[0] == '-' ? std::string_view(field).substr(1) : field;
  const std::optional<long long> ns = IsDigits(digits) ? ParseInt(field) : std::nullopt;
  if (!ns) {
    ThrowInputError(Location(source, line.number),
                    "timestamp '" + field + "' is not an integer number of nanoseconds");
  }
  return static_cast<TimestampNs>(*ns);
}

// Enforces strictly increasing timestamps.
class MonotonicCheck {
 public:
  explicit MonotonicCheck(const std::string& source) : source_(source) {}

  void Add(TimestampNs timestamp_ns, size_t line_number) {
    if (has_previous_ && timestamp_ns <= previous_ns_) {
      ThrowInputError(Location(source_, line_number),
                      "timestamp " + FormatNsAsSeconds(timestamp_ns) +
                          " s is not after the previous one (" + FormatNsAsSeconds(previous_ns_) +
                          " s at line " + std::to_string(previous_line_) +
                          "); timestamps must strictly increase");
    }
    has_previous_ = true;
    previous_ns_ = timestamp_ns;
    previous_line_ = line_number;
  }

 private:
  std::string source_;
  bool has_previous_ = false;
  TimestampNs previous_ns_ = 0;
  size_t previous_line_ = 0;
};

std::string ReadWholeFile(const std::string& path) {
  std::error_code error;
  if (std::filesystem::is_directory(path, error)) ThrowInputError(path, "is a directory");
  std::ifstream file(path, std::ios::binary);
  if (!file) ThrowInputError(path, "cannot open file");
  std::ostringstream buffer;
  buffer << file.rdbuf();
  if (file.bad()) ThrowInputError(path, "read error");
  return buffer.str();
}

// The shortest text that reads back as the same double.
std::string FormatDouble(double value) {
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), value);
  return std::string(buffer, result.ptr);
}

void RequireNotAuto(TrajectoryFormat format, const char* function) {
  if (format == TrajectoryFormat::kAuto) {
    throw std::invalid_argument(std::string(function) + ": format must not be kAuto");
  }
}

}  // namespace

std::optional<TimestampNs> ParseSecondsToNs(std::string_view text) {
  const std::string trimmed = Trim(text);
  size_t i = 0;
  bool negative = false;
  if (i < trimmed.size() && (trimmed[i] == '+' || trimmed[i] == '-')) {
    negative = trimmed[i] == '-';
    ++i;
  }
  // value = mantissa * 10^exponent, mantissa as decimal digits.
  std::string mantissa;
  long long exponent = 0;
  bool seen_digit = false;
  bool seen_point = false;
  for (; i < trimmed.size(); ++i) {
    const char c = trimmed[i];
    if (c >= '0' && c <= '9') {
      seen_digit = true;
      if (!(mantissa.empty() && c == '0')) mantissa.push_back(c);
      if (seen_point) --exponent;
    } else if (c == '.' && !seen_point) {
      seen_point = true;
    } else {
      break;
    }
  }
  if (!seen_digit) return std::nullopt;
  if (i < trimmed.size() && (trimmed[i] == 'e' || trimmed[i] == 'E')) {
    ++i;
    bool exponent_negative = false;
    if (i < trimmed.size() && (trimmed[i] == '+' || trimmed[i] == '-')) {
      exponent_negative = trimmed[i] == '-';
      ++i;
    }
    if (i >= trimmed.size()) return std::nullopt;
    long long written = 0;
    for (; i < trimmed.size(); ++i) {
      const char c = trimmed[i];
      if (c < '0' || c > '9') return std::nullopt;
      if (written < 100000) written = written * 10 + (c - '0');
    }
    exponent += exponent_negative ? -written : written;
  }
  if (i != trimmed.size()) return std::nullopt;
  if (mantissa.empty()) return 0;

  // ns = mantissa * 10^shift.
  const long long shift = exponent + 9;
  uint64_t magnitude = 0;
  size_t keep = mantissa.size();
  bool round_up = false;
  if (shift < 0) {
    const long long dropped = -shift;
    if (dropped > static_cast<long long>(mantissa.size())) return 0;
    keep = mantissa.size() - static_cast<size_t>(dropped);
    round_up = mantissa[keep] >= '5';
  }
  for (size_t k = 0; k < keep; ++k) {
    const uint64_t digit = static_cast<uint64_t>(mantissa[k] - '0');
    if (magnitude > (kMaxNs - digit) / 10) return std::nullopt;
    magnitude = magnitude * 10 + digit;
  }
  for (long long k = 0; k < shift; ++k) {
    if (magnitude > kMaxNs / 10) return std::nullopt;
    magnitude *= 10;
  }
  if (round_up) {
    if (magnitude == kMaxNs) return std::nullopt;
    ++magnitude;
  }
  const auto value = static_cast<TimestampNs>(magnitude);
  return negative ? -value : value;
}

std::string FormatNsAsSeconds(TimestampNs ns) {
  const bool negative = ns < 0;
  const uint64_t magnitude =
      negative ? static_cast<uint64_t>(-(ns + 1)) + 1 : static_cast<uint64_t>(ns);
  const uint64_t per_second = static_cast<uint64_t>(kNanosecondsPerSecond);
  char buffer[48];
  std::snprintf(buffer, sizeof(buffer), "%s%" PRIu64 ".%09" PRIu64, negative ? "-" : "",
                magnitude / per_second, magnitude % per_second);
  return buffer;
}

std::string TrajectoryFormatName(TrajectoryFormat format) {
  switch (format) {
    case TrajectoryFormat::kAuto:
      return "auto";
    case TrajectoryFormat::kTum:
      return "tum";
    case TrajectoryFormat::kKitti:
      return "kitti";
    case TrajectoryFormat::kEuroc:
      return "euroc";
  }
  return "unknown";
}

TrajectoryFormat ParseTrajectoryFormat(std::string_view name, const std::string& what) {
  const std::string lower = ToLower(Trim(name));
  for (TrajectoryFormat format : {TrajectoryFormat::kAuto, TrajectoryFormat::kTum,
                                  TrajectoryFormat::kKitti, TrajectoryFormat::kEuroc}) {
    if (lower == TrajectoryFormatName(format)) return format;
  }
  ThrowInputError(what, "unknown trajectory format '" + std::string(name) +
                            "' (expected auto, tum, kitti or euroc)");
}

void TrajectoryReadOptions::Check() const {
  if (!(quaternion_norm_tolerance > 0.0 && quaternion_norm_tolerance < 1.0)) {
    ThrowInputError("quaternion_norm_tolerance",
                    "must be in (0, 1), got " + std::to_string(quaternion_norm_tolerance));
  }
  if (!(kitti_rotation_tolerance > 0.0 && kitti_rotation_tolerance <= 0.1)) {
    ThrowInputError("kitti_rotation_tolerance",
                    "must be in (0, 0.1], got " + std::to_string(kitti_rotation_tolerance));
  }
}

TrajectoryFormat DetectTrajectoryFormat(std::string_view content, const std::string& source) {
  bool euroc_header = false;
  std::optional<DataLine> first;
  ForEachLine(
      content, source,
      [&](DataLine line) {
        first = std::move(line);
        return false;
      },
      [&](const std::string& comment) { euroc_header = euroc_header || IsEurocHeader(comment); });
  if (!first) ThrowInputError(source, "no poses (the file is empty or has only comments)");
  if (euroc_header) return TrajectoryFormat::kEuroc;
  const DataLine& line = *first;
  const size_t count = line.fields.size();
  const bool ns_time = LooksLikeNanoseconds(line.fields.front());
  // A EuRoC-style header without '#': "timestamp,x,y,...".
  if (line.comma_separated && !ParseDouble(line.fields.front())) return TrajectoryFormat::kEuroc;
  if (count == 12) return TrajectoryFormat::kKitti;
  if (count == 17) return TrajectoryFormat::kEuroc;
  if (count >= 8 && line.comma_separated && ns_time) return TrajectoryFormat::kEuroc;
  if (count == 8) return TrajectoryFormat::kTum;
  ThrowInputError(Location(source, line.number),
                  "cannot detect the trajectory format from a line with " + std::to_string(count) +
                      (count == 1 ? " field" : " fields") +
                      " (TUM has 8, KITTI 12, EuRoC 8 or more comma-separated with a "
                      "nanosecond timestamp); give the format explicitly");
}

Trajectory ParseTrajectory(std::string_view content, TrajectoryFormat format,
                           const std::string& source, const TrajectoryReadOptions& options) {
  RequireNotAuto(format, "ParseTrajectory");
  options.Check();
  Trajectory trajectory;
  trajectory.source = source;
  trajectory.format = format;
  trajectory.has_timestamps = format != TrajectoryFormat::kKitti;
  MonotonicCheck monotonic(source);
  bool first_line = true;
  bool tum_times_in_ns = false;

  ForEachLine(
      content, source,
      [&](const DataLine& line) {
        const bool is_first = first_line;
        first_line = false;
        StampedPose pose;
        switch (format) {
          case TrajectoryFormat::kTum: {
            RequireFieldCount(line, 8, false, source, "TUM: t tx ty tz qx qy qz qw");
            // Nanosecond integer times (as some tools write) are kept as such.
            if (is_first) tum_times_in_ns = LooksLikeNanoseconds(line.fields[0]);
            pose.timestamp_ns = tum_times_in_ns
                                    ? ParseNanosecondsField(line.fields[0], line, source)
                                    : ParseSecondsField(line.fields[0], line, source);
            const std::vector<double> v = ParseNumbers(line, 1, 7, source);
            pose.world_from_body = Rigid3d(MakeQuaternion(v[6], v[3], v[4], v[5], line, source,
                                                          options.quaternion_norm_tolerance),
                                           Eigen::Vector3d(v[0], v[1], v[2]));
            break;
          }
          case TrajectoryFormat::kEuroc: {
            // An optional header line without '#'.
            if (is_first && !ParseDouble(line.fields.front())) return true;
            RequireFieldCount(line, 8, true, source,
                              "EuRoC: t_ns, px, py, pz, qw, qx, qy, qz[, ...]");
            pose.timestamp_ns = ParseNanosecondsField(line.fields[0], line, source);
            const std::vector<double> v = ParseNumbers(line, 1, 7, source);
            pose.world_from_body = Rigid3d(MakeQuaternion(v[3], v[4], v[5], v[6], line, source,
                                                          options.quaternion_norm_tolerance),
                                           Eigen::Vector3d(v[0], v[1], v[2]));
            break;
          }
          case TrajectoryFormat::kKitti: {
            RequireFieldCount(line, 12, false, source, "KITTI: row-major 3x4 matrix");
            const std::vector<double> v = ParseNumbers(line, 0, 12, source);
            Eigen::Matrix<double, 3, 4> matrix;
            for (int r = 0; r < 3; ++r) {
              for (int c = 0; c < 4; ++c) matrix(r, c) = v[static_cast<size_t>(4 * r + c)];
            }
            std::string why;
            const std::optional<Rigid3d> transform =
                Rigid3dFromMatrix(matrix, &why, options.kitti_rotation_tolerance);
            if (!transform) ThrowInputError(Location(source, line.number), why);
            pose.world_from_body = *transform;
            pose.timestamp_ns =
                static_cast<TimestampNs>(trajectory.poses.size()) * kNanosecondsPerSecond;
            break;
          }
          case TrajectoryFormat::kAuto:
            break;
        }
        if (trajectory.has_timestamps) monotonic.Add(pose.timestamp_ns, line.number);
        trajectory.poses.push_back(pose);
        return true;
      },
      [](const std::string&) {});
  if (trajectory.poses.empty()) {
    ThrowInputError(source, "no poses (the file is empty or has only comments)");
  }
  return trajectory;
}

void AttachTimestamps(const std::vector<TimestampNs>& times, const std::string& times_source,
                      Trajectory* trajectory) {
  if (times.size() != trajectory->poses.size()) {
    ThrowInputError(times_source, "has " + std::to_string(times.size()) + " times but " +
                                      trajectory->source + " has " +
                                      std::to_string(trajectory->poses.size()) +
                                      " poses; they must match one to one");
  }
  for (size_t i = 0; i < times.size(); ++i) trajectory->poses[i].timestamp_ns = times[i];
  trajectory->has_timestamps = true;
}

Trajectory ReadTrajectory(const std::string& path, const TrajectoryReadOptions& options) {
  options.Check();
  const std::string content = ReadWholeFile(path);
  const TrajectoryFormat format = options.format == TrajectoryFormat::kAuto
                                      ? DetectTrajectoryFormat(content, path)
                                      : options.format;
  if (!options.times_path.empty() && format != TrajectoryFormat::kKitti) {
    ThrowInputError(path, "a times file (" + options.times_path + ") was given, but this is a " +
                              TrajectoryFormatName(format) +
                              " trajectory with its own timestamps; times files are for KITTI");
  }
  Trajectory trajectory = ParseTrajectory(content, format, path, options);
  if (!options.times_path.empty()) {
    AttachTimestamps(ReadTimestamps(options.times_path), options.times_path, &trajectory);
  }
  return trajectory;
}

std::vector<TimestampNs> ParseTimestamps(std::string_view content, const std::string& source) {
  std::vector<TimestampNs> times;
  MonotonicCheck monotonic(source);
  ForEachLine(
      content, source,
      [&](const DataLine& line) {
        if (line.fields.size() != 1) {
          ThrowInputError(Location(source, line.number), "expected one time in seconds, got " +
                                                             std::to_string(line.fields.size()) +
                                                             " fields");
        }
        const TimestampNs ns = ParseSecondsField(line.fields[0], line, source);
        monotonic.Add(ns, line.number);
        times.push_back(ns);
        return true;
      },
      [](const std::string&) {});
  if (times.empty()) ThrowInputError(source, "no times (the file is empty or has only comments)");
  return times;
}

std::vector<TimestampNs> ReadTimestamps(const std::string& path) {
  return ParseTimestamps(ReadWholeFile(path), path);
}

void WriteTum(std::ostream& out, const Trajectory& trajectory) {
  out << "# timestamp tx ty tz qx qy qz qw\n";
  for (const StampedPose& pose : trajectory.poses) {
    const Eigen::Vector3d& t = pose.world_from_body.translation;
    const Eigen::Quaterniond& q = pose.world_from_body.rotation;
    out << FormatNsAsSeconds(pose.timestamp_ns) << ' ' << FormatDouble(t.x()) << ' '
        << FormatDouble(t.y()) << ' ' << FormatDouble(t.z()) << ' ' << FormatDouble(q.x()) << ' '
        << FormatDouble(q.y()) << ' ' << FormatDouble(q.z()) << ' ' << FormatDouble(q.w()) << '\n';
  }
}

void WriteKitti(std::ostream& out, const Trajectory& trajectory) {
  for (const StampedPose& pose : trajectory.poses) {
    const Eigen::Matrix<double, 3, 4> matrix = pose.world_from_body.ToMatrix3x4();
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 4; ++c) {
        if (r != 0 || c != 0) out << ' ';
        out << FormatDouble(matrix(r, c));
      }
    }
    out << '\n';
  }
}

void WriteEuroc(std::ostream& out, const Trajectory& trajectory) {
  out << "#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],"
         "q_RS_y [],q_RS_z []\n";
  for (const StampedPose& pose : trajectory.poses) {
    const Eigen::Vector3d& t = pose.world_from_body.translation;
    const Eigen::Quaterniond& q = pose.world_from_body.rotation;
    out << pose.timestamp_ns << ',' << FormatDouble(t.x()) << ',' << FormatDouble(t.y()) << ','
        << FormatDouble(t.z()) << ',' << FormatDouble(q.w()) << ',' << FormatDouble(q.x()) << ','
        << FormatDouble(q.y()) << ',' << FormatDouble(q.z()) << '\n';
  }
}

void WriteTimestamps(std::ostream& out, const Trajectory& trajectory) {
  for (const StampedPose& pose : trajectory.poses) {
    out << FormatNsAsSeconds(pose.timestamp_ns) << '\n';
  }
}

void WriteTrajectory(const std::string& path, const Trajectory& trajectory,
                     TrajectoryFormat format) {
  RequireNotAuto(format, "WriteTrajectory");
  std::ofstream file(path, std::ios::binary);
  if (!file) ThrowInputError(path, "cannot open file for writing");
  switch (format) {
    case TrajectoryFormat::kTum:
      WriteTum(file, trajectory);
      break;
    case TrajectoryFormat::kKitti:
      WriteKitti(file, trajectory);
      break;
    case TrajectoryFormat::kEuroc:
      WriteEuroc(file, trajectory);
      break;
    case TrajectoryFormat::kAuto:
      break;
  }
  file.flush();
  if (!file) ThrowInputError(path, "write error");
}

}  // namespace mcoo
