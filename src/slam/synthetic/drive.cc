#include "slam/synthetic/drive.h"

#include <algorithm>
#include <cmath>
#include <unordered_map>

#include "graph/util/error.h"
#include "slam/synthetic/synthetic_math.h"

namespace mcoo::synthetic {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr int kTurnTable = 128;

double WrapAngle(double angle) {
  while (angle > kPi) angle -= 2.0 * kPi;
  while (angle < -kPi) angle += 2.0 * kPi;
  return angle;
}

// Heading along a turn of length `length` and total change `delta`, at arc
// length `sigma`: curvature 2 delta / length * sin^2(pi sigma / length).
double TurnHeading(double heading, double delta, double length, double sigma) {
  const double x = sigma / length;
  return heading + delta * (x - std::sin(2.0 * kPi * x) / (2.0 * kPi));
}

// Positions along a turn at kTurnTable + 1 equal steps (Simpson integration).
std::vector<Eigen::Vector2d> IntegrateTurn(const Eigen::Vector2d& start, double heading,
                                           double delta, double length) {
  std::vector<Eigen::Vector2d> table(kTurnTable + 1);
  table[0] = start;
  const double step = length / kTurnTable;
  auto direction = [&](double sigma) {
    const double h = TurnHeading(heading, delta, length, sigma);
    return Eigen::Vector2d(std::cos(h), std::sin(h));
  };
  for (int i = 0; i < kTurnTable; ++i) {
    const double s0 = i * step;
    table[i + 1] =
        table[i] +
        step / 6.0 * (direction(s0) + 4.0 * direction(s0 + 0.5 * step) + direction(s0 + step));
  }
  return table;
}

// Distance from a turn's start to the corner of its tangent lines, per unit
// turn length.
double TangentPerLength(double delta) {
  const std::vector<Eigen::Vector2d> unit = IntegrateTurn(Eigen::Vector2d::Zero(), 0.0, delta, 1.0);
  const Eigen::Vector2d& end = unit.back();
  return end.x() - end.y() * std::cos(delta) / std::sin(delta);
}

}  // namespace

void DriveOptions::Check() const {
  if (frames < 1 || frames > 1000000) ThrowInputError("frames", "must be in [1, 1000000]");
  if (!(rate_hz > 0.0 && rate_hz <= 1000.0)) ThrowInputError("rate_hz", "must be in (0, 1000]");
  if (!(speed_mps >= 0.5 && speed_mps <= 30.0)) {
    ThrowInputError("speed_mps", "must be in [0.5, 30]");
  }
  if (!(min_turn_speed_mps > 0.0)) ThrowInputError("min_turn_speed_mps", "must be positive");
  if (!(max_lateral_accel_mps2 > 0.0 && max_lateral_accel_mps2 <= 20.0)) {
    ThrowInputError("max_lateral_accel_mps2", "must be in (0, 20]");
  }
  if (!(max_longitudinal_accel_mps2 > 0.0 && max_longitudinal_accel_mps2 <= 20.0)) {
    ThrowInputError("max_longitudinal_accel_mps2", "must be in (0, 20]");
  }
  if (!(body_height_m >= 0.2 && body_height_m <= 10.0)) {
    ThrowInputError("body_height_m", "must be in [0.2, 10]");
  }
  if (!(turn_tangent_m >= 2.0 && turn_tangent_m <= 30.0)) {
    ThrowInputError("turn_tangent_m", "must be in [2, 30]");
  }
  if (!(vibration_deg >= 0.0 && vibration_deg <= 5.0)) {
    ThrowInputError("vibration_deg", "must be in [0, 5]");
  }
  if (start_timestamp_ns < 0) ThrowInputError("start_timestamp_ns", "must not be negative");
}

Drive::Drive(const RoadNetwork& roads, const DriveOptions& options) : options_(options) {
  options_.Check();
  Random rng(Mix64(options_.seed, 0x6472697665ULL));  // "drive"
  for (double& phase : phases_) phase = rng.Uniform(0.0, 2.0 * kPi);
  const double duration_s = (options_.frames - 1) / options_.rate_hz;
  const double needed_m = duration_s * options_.speed_mps + 40.0;
  Eigen::Vector2d start;
  PlanRoute(roads, needed_m, &start);
  BuildPath(roads, start);
  BuildSpeedProfile();

  frames_.reserve(options_.frames);
  const double period_ns = 1e9 / options_.rate_hz;
  for (int k = 0; k < options_.frames; ++k) {
    DriveFrame frame;
    frame.timestamp_ns = options_.start_timestamp_ns + std::llround(k * period_ns);
    const double time_s = k / options_.rate_hz;
    double accel;
    StateAt(time_s, &frame.distance_m, &frame.speed_mps, &accel);
    frame.world_from_body = PoseAt(time_s);
    frame.road_segment = roads.NearestSegment(frame.world_from_body.translation.head<2>());
    frames_.push_back(frame);
  }
}

void Drive::PlanRoute(const RoadNetwork& roads, double needed_m, Eigen::Vector2d* start) {
  // The scripted beginning: north on column 1 into the 4-way at (1, 1), once
  // around the block to the north-west, then south down the first street.
  const int a = roads.IntersectionAt(1, 0);
  const int b = roads.IntersectionAt(1, 1);
  const Eigen::Vector2d pa = roads.intersections()[a].position;
  const Eigen::Vector2d pb = roads.intersections()[b].position;
  *start = pa + 0.35 * (pb - pa);
  route_ = {
      b, roads.IntersectionAt(0, 1), roads.IntersectionAt(0, 2), roads.IntersectionAt(1, 2), b, a};
  double length = (pb - *start).norm();
  for (size_t i = 1; i < route_.size(); ++i) {
    length +=
        (roads.intersections()[route_[i]].position - roads.intersections()[route_[i - 1]].position)
            .norm();
  }
  // Then wander: at each intersection any way but back, straight on a bit
  // more often than turning.
  Random rng(Mix64(options_.seed, 0x726f757465ULL));  // "route"
  while (length < needed_m) {
    const int previous = route_[route_.size() - 2];
    const int current = route_.back();
    const Eigen::Vector2d here = roads.intersections()[current].position;
    const Eigen::Vector2d incoming = (here - roads.intersections()[previous].position).normalized();
    std::vector<int> options;
    std::vector<double> weights;
    for (const int next : roads.Neighbors(current)) {
      if (next == previous) continue;
      const Eigen::Vector2d out = (roads.intersections()[next].position - here).normalized();
      options.push_back(next);
      weights.push_back(incoming.dot(out) > 0.9 ? 1.4 : 1.0);
    }
    double total = 0.0;
    for (const double w : weights) total += w;
    double pick = rng.Uniform(0.0, total);
    size_t choice = 0;
    while (choice + 1 < options.size() && pick >= weights[choice]) pick -= weights[choice++];
    const int next = options[choice];
    length += (roads.intersections()[next].position - here).norm();
    route_.push_back(next);
  }
}

void Drive::BuildPath(const RoadNetwork& roads, const Eigen::Vector2d& start) {
  const double offset = 0.5 * roads.options().lane_width_m;
  std::vector<Eigen::Vector2d> points = {start};
  for (const int id : route_) points.push_back(roads.intersections()[id].position);
  auto right_of = [](const Eigen::Vector2d& d) { return Eigen::Vector2d(d.y(), -d.x()); };

  Eigen::Vector2d current = start + offset * right_of((points[1] - points[0]).normalized());
  double s = 0.0;
  auto add_line = [&](const Eigen::Vector2d& to) {
    const Eigen::Vector2d delta = to - current;
    const double length = delta.norm();
    if (length < 1e-9) return;
    Piece piece;
    piece.start_s = s;
    piece.length = length;
    piece.start = current;
    piece.heading = std::atan2(delta.y(), delta.x());
    pieces_.push_back(piece);
    s += length;
    current = to;
  };
  const size_t legs = points.size() - 1;
  for (size_t k = 0; k < legs; ++k) {
    const Eigen::Vector2d d = (points[k + 1] - points[k]).normalized();
    const Eigen::Vector2d lane_end = points[k + 1] + offset * right_of(d);
    if (k + 1 == legs) {
      add_line(lane_end);
      break;
    }
    const Eigen::Vector2d next_d = (points[k + 2] - points[k + 1]).normalized();
    if (d.dot(next_d) > 0.999) {
      add_line(lane_end);
      continue;
    }
    // Corner of this lane line and the next one.
    const Eigen::Vector2d q = points[k + 1] + offset * right_of(next_d);
    const double cross = d.x() * next_d.y() - d.y() * next_d.x();
    const Eigen::Vector2d w = q - current;
    const double lambda = (w.x() * next_d.y() - w.y() * next_d.x()) / cross;
    const Eigen::Vector2d corner = current + lambda * d;
    const double delta = WrapAngle(std::atan2(next_d.y(), next_d.x()) - std::atan2(d.y(), d.x()));
    const double leg_in = (points[k + 1] - points[k]).norm();
    const double leg_out = (points[k + 2] - points[k + 1]).norm();
    const double tangent = std::min(
        {options_.turn_tangent_m, 0.45 * leg_in, 0.45 * leg_out, std::max(0.5, lambda - 0.5)});
    add_line(corner - tangent * d);
    Piece turn;
    turn.turn = true;
    turn.start_s = s;
    turn.length = tangent / TangentPerLength(delta);
    turn.start = current;
    turn.heading = std::atan2(d.y(), d.x());
    turn.delta_heading = delta;
    turn.table = IntegrateTurn(current, turn.heading, delta, turn.length);
    current = turn.table.back();
    s += turn.length;
    pieces_.push_back(std::move(turn));
  }
  total_length_ = s;
}

Drive::PathPoint Drive::PointAt(double s) const {
  s = std::clamp(s, 0.0, total_length_);
  size_t lo = 0;
  size_t hi = pieces_.size();
  while (hi - lo > 1) {
    const size_t mid = (lo + hi) / 2;
    if (pieces_[mid].start_s <= s) {
      lo = mid;
    } else {
      hi = mid;
    }
  }
  const Piece& piece = pieces_[lo];
  const double sigma = std::clamp(s - piece.start_s, 0.0, piece.length);
  PathPoint point;
  if (!piece.turn) {
    point.heading = piece.heading;
    point.position =
        piece.start + sigma * Eigen::Vector2d(std::cos(piece.heading), std::sin(piece.heading));
    return point;
  }
  const double x = sigma / piece.length * kTurnTable;
  const int i = std::min(kTurnTable - 1, static_cast<int>(x));
  const double f = x - i;
  point.position = (1.0 - f) * piece.table[i] + f * piece.table[i + 1];
  point.heading = TurnHeading(piece.heading, piece.delta_heading, piece.length, sigma);
  const double sine = std::sin(kPi * sigma / piece.length);
  point.curvature = 2.0 * piece.delta_heading / piece.length * sine * sine;
  return point;
}

void Drive::BuildSpeedProfile() {
  const size_t count = static_cast<size_t>(std::ceil(total_length_ / profile_step_)) + 1;
  const double cruise = options_.speed_mps;
  const double floor_speed = std::min(cruise, options_.min_turn_speed_mps);
  profile_speed_.resize(count);
  for (size_t i = 0; i < count; ++i) {
    const double curvature = std::abs(PointAt(i * profile_step_).curvature);
    double limit = cruise;
    if (curvature > 1e-9) {
      limit = std::min(
          cruise, std::max(floor_speed, std::sqrt(options_.max_lateral_accel_mps2 / curvature)));
    }
    profile_speed_[i] = limit;
  }
  const double accel = options_.max_longitudinal_accel_mps2;
  for (size_t i = 1; i < count; ++i) {
    profile_speed_[i] = std::min(
        profile_speed_[i],
        std::sqrt(profile_speed_[i - 1] * profile_speed_[i - 1] + 2.0 * accel * profile_step_));
  }
  for (size_t i = count - 1; i > 0; --i) {
    profile_speed_[i - 1] =
        std::min(profile_speed_[i - 1],
                 std::sqrt(profile_speed_[i] * profile_speed_[i] + 2.0 * accel * profile_step_));
  }
  profile_time_.resize(count);
  profile_time_[0] = 0.0;
  for (size_t i = 1; i < count; ++i) {
    profile_time_[i] =
        profile_time_[i - 1] + 2.0 * profile_step_ / (profile_speed_[i - 1] + profile_speed_[i]);
  }
}

void Drive::StateAt(double time_s, double* s, double* speed, double* accel) const {
  const double t = std::clamp(time_s, 0.0, profile_time_.back());
  const auto it = std::upper_bound(profile_time_.begin(), profile_time_.end(), t);
  const size_t i = std::min<size_t>(
      profile_time_.size() - 2,
      static_cast<size_t>(std::max<std::ptrdiff_t>(0, it - profile_time_.begin() - 1)));
  const double v0 = profile_speed_[i];
  const double v1 = profile_speed_[i + 1];
  // Constant acceleration within one profile step.
  const double a = (v1 * v1 - v0 * v0) / (2.0 * profile_step_);
  const double tau = t - profile_time_[i];
  *s = std::min(i * profile_step_ + v0 * tau + 0.5 * a * tau * tau, (i + 1) * profile_step_);
  *speed = v0 + a * tau;
  *accel = a;
}

Rigid3d Drive::PoseAt(double time_s) const {
  double s;
  double speed;
  double accel;
  StateAt(time_s, &s, &speed, &accel);
  const PathPoint point = PointAt(s);
  // Body roll outwards in turns, pitch under braking, plus road vibration.
  const double amplitude = options_.vibration_deg * kPi / 180.0;
  const double t = time_s;
  const double vibration_pitch = amplitude * (0.6 * std::sin(2.0 * kPi * 1.7 * t + phases_[0]) +
                                              0.3 * std::sin(2.0 * kPi * 3.9 * t + phases_[1]) +
                                              0.1 * std::sin(2.0 * kPi * 11.3 * t + phases_[2]));
  const double vibration_roll = amplitude * (0.6 * std::sin(2.0 * kPi * 1.3 * t + phases_[3]) +
                                             0.3 * std::sin(2.0 * kPi * 4.7 * t + phases_[4]) +
                                             0.1 * std::sin(2.0 * kPi * 9.1 * t + phases_[5]));
  const double bounce = 0.004 * std::sin(2.0 * kPi * 1.5 * t + phases_[6]) +
                        0.0015 * std::sin(2.0 * kPi * 6.1 * t + phases_[7]);
  const double lateral_accel = speed * speed * point.curvature;
  const double roll = 0.006 * lateral_accel + vibration_roll;
  const double pitch = -0.008 * accel + vibration_pitch;
  const Eigen::Quaterniond rotation = Eigen::AngleAxisd(point.heading, Eigen::Vector3d::UnitZ()) *
                                      Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
                                      Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX());
  return Rigid3d(rotation, Eigen::Vector3d(point.position.x(), point.position.y(),
                                           options_.body_height_m + bounce));
}

TrajectoryStats AnalyzeTrajectory(const std::vector<Rigid3d>& world_from_body,
                                  const RevisitOptions& options) {
  TrajectoryStats stats;
  const size_t count = world_from_body.size();
  if (count == 0) return stats;
  std::vector<double> distance(count, 0.0);
  std::vector<double> heading(count, 0.0);
  for (size_t k = 0; k < count; ++k) {
    if (k > 0) {
      distance[k] = distance[k - 1] +
                    (world_from_body[k].translation - world_from_body[k - 1].translation).norm();
    }
    const Eigen::Vector3d forward = world_from_body[k].rotation * Eigen::Vector3d::UnitX();
    heading[k] = std::atan2(forward.y(), forward.x());
  }
  stats.path_length_m = distance.back();

  // Grid hash of positions with cells of the search radius.
  const double cell = options.radius_m;
  auto key = [cell](double x, double y) {
    const int64_t ix = static_cast<int64_t>(std::floor(x / cell));
    const int64_t iy = static_cast<int64_t>(std::floor(y / cell));
    return (ix << 32) ^ (iy & 0xffffffffLL);
  };
  std::unordered_map<int64_t, std::vector<size_t>> grid;
  bool in_event = false;
  bool event_same = false;
  bool event_opposite = false;
  auto close_event = [&]() {
    if (!in_event) return;
    ++stats.loop_count;
    if (event_same) ++stats.same_direction_revisits;
    if (event_opposite) ++stats.opposite_direction_revisits;
    in_event = false;
  };
  for (size_t k = 0; k < count; ++k) {
    const Eigen::Vector3d& p = world_from_body[k].translation;
    bool matched = false;
    bool same = false;
    bool opposite = false;
    const int64_t cx = static_cast<int64_t>(std::floor(p.x() / cell));
    const int64_t cy = static_cast<int64_t>(std::floor(p.y() / cell));
    for (int64_t dx = -1; dx <= 1; ++dx) {
      for (int64_t dy = -1; dy <= 1; ++dy) {
        const auto it = grid.find(((cx + dx) << 32) ^ ((cy + dy) & 0xffffffffLL));
        if (it == grid.end()) continue;
        for (const size_t j : it->second) {
          if (distance[k] - distance[j] < options.min_separation_m) continue;
          if ((world_from_body[j].translation - p).head<2>().norm() > options.radius_m) continue;
          matched = true;
          const double difference = std::abs(WrapAngle(heading[k] - heading[j]));
          same = same || difference < kPi / 4.0;
          opposite = opposite || difference > 3.0 * kPi / 4.0;
        }
      }
    }
    if (matched) {
      in_event = true;
      event_same = event_same || same;
      event_opposite = event_opposite || opposite;
    } else {
      close_event();
      event_same = false;
      event_opposite = false;
    }
    grid[key(p.x(), p.y())].push_back(k);
  }
  close_event();
  return stats;
}

}  // namespace mcoo::synthetic
