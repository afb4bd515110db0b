#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "graph/geometry/rigid3.h"
#include "slam/synthetic/road_network.h"

namespace mcoo::synthetic {

// Options of the simulated drive. The body frame is x forward, y left, z up,
// with its origin `body_height_m` above the road (a roof rig); the vehicle
// keeps to the right-hand lane.
struct DriveOptions {
  int frames = 300;                          // number of multi-frames
  double rate_hz = 10.0;                     // frame rate
  double speed_mps = 8.0;                    // cruise speed on straight road
  double min_turn_speed_mps = 5.0;           // slowest speed through turns (at most speed_mps)
  double max_lateral_accel_mps2 = 3.5;       // limits the speed through turns
  double max_longitudinal_accel_mps2 = 1.5;  // braking into and accelerating out of turns
  double body_height_m = 1.6;                // body origin above the road
  double turn_tangent_m = 9.0;               // a turn starts this far before the lane corner
  double vibration_deg = 0.25;               // amplitude of pitch and roll vibration
  int64_t start_timestamp_ns = 0;            // time of the first frame
  uint64_t seed = 1;                         // vibration phases and the route after the first loop

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

struct DriveFrame {
  int64_t timestamp_ns = 0;
  double distance_m = 0.0;  // along the path since the first frame
  double speed_mps = 0.0;
  Rigid3d world_from_body;
  int road_segment = -1;  // the segment the vehicle is nearest to
};

// A drive through the road network: it starts on a street leading north into
// a 4-way intersection, goes once around the block to its north-west (a loop
// back to that intersection), then drives the starting street back south in
// the opposite lane (an opposite-direction revisit), and then wanders the
// grid at random (seeded, no U-turns). Turns blend the lane lines with a
// curvature that rises and falls smoothly (sin^2 profile, continuous
// curvature); speed drops in turns to respect the lateral acceleration limit.
class Drive {
 public:
  Drive(const RoadNetwork& roads, const DriveOptions& options);

  const DriveOptions& options() const { return options_; }
  const std::vector<DriveFrame>& frames() const { return frames_; }
  // Intersection ids in the order the route visits them.
  const std::vector<int>& route() const { return route_; }
  // Distance driven between the first and the last frame.
  double path_length_m() const { return frames_.empty() ? 0.0 : frames_.back().distance_m; }

  // world_from_body at `time_s` seconds after the first frame (any time up
  // to the end of the planned path), e.g. within a frame's exposure.
  Rigid3d PoseAt(double time_s) const;

 private:
  struct Piece {
    bool turn = false;
    double start_s = 0.0;  // path distance where the piece starts
    double length = 0.0;
    Eigen::Vector2d start = Eigen::Vector2d::Zero();
    double heading = 0.0;                // at the start
    double delta_heading = 0.0;          // turn only: total heading change (left positive)
    std::vector<Eigen::Vector2d> table;  // turn only: positions at equal arc-length steps
  };
  struct PathPoint {
    Eigen::Vector2d position;
    double heading = 0.0;
    double curvature = 0.0;  // 1/m, left positive
  };

  void PlanRoute(const RoadNetwork& roads, double needed_m, Eigen::Vector2d* start);
  void BuildPath(const RoadNetwork& roads, const Eigen::Vector2d& start);
  void BuildSpeedProfile();
  PathPoint PointAt(double s) const;
  // Path distance, speed and longitudinal acceleration at a time.
  void StateAt(double time_s, double* s, double* speed, double* accel) const;

  DriveOptions options_;
  std::vector<int> route_;
  std::vector<Piece> pieces_;
  double total_length_ = 0.0;
  double profile_step_ = 0.25;
  std::vector<double> profile_speed_;  // at s = i * profile_step_
  std::vector<double> profile_time_;
  double phases_[8] = {};
  std::vector<DriveFrame> frames_;
};

// Revisits found along a trajectory: returns within `radius_m` of a pose
// driven at least `min_separation_m` of path earlier.
struct RevisitOptions {
  double radius_m = 4.0;
  double min_separation_m = 50.0;
};

struct TrajectoryStats {
  double path_length_m = 0.0;
  // Separate returns to earlier places (consecutive matching frames count once).
  int loop_count = 0;
  // Returns during which the heading was within 45 degrees of the earlier one.
  int same_direction_revisits = 0;
  // Returns during which the heading was more than 135 degrees from the earlier one.
  int opposite_direction_revisits = 0;
};

TrajectoryStats AnalyzeTrajectory(const std::vector<Rigid3d>& world_from_body,
                                  const RevisitOptions& options = {});

}  // namespace mcoo::synthetic
