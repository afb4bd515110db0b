#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "slam/rig/rig.h"

namespace mcoo {

// Options for RigReport; defaults suit car and robot rigs.
struct RigReportOptions {
  // Directions sampled on the unit sphere to measure fields of view and
  // overlaps (a Fibonacci lattice; 20000 gives ~0.03% resolution).
  int sphere_samples = 20000;
  // Pairs sharing at least this solid angle count as overlapping.
  double min_overlap_sr = 0.01;
  // Overlapping pairs need at least this baseline for metric triangulation.
  double min_baseline_m = 0.02;
  // Load each camera's ignore-mask (if any) and exclude its pixels.
  bool use_masks = true;

  // Throws InputError naming the violated constraint.
  void Check() const;
};

struct CameraReport {
  std::string name;
  std::string model;  // "omni-radtan", ...
  int width = 0;
  int height = 0;
  double horizontal_fov_deg = 0.0;  // across the principal row
  double vertical_fov_deg = 0.0;    // across the principal column
  double max_fov_deg = 0.0;         // twice the largest incidence angle seen in the image
  double solid_angle_sr = 0.0;      // solid angle the image covers
  Eigen::Vector3d optical_axis_in_body = Eigen::Vector3d::UnitZ();
  Eigen::Vector3d position_in_body = Eigen::Vector3d::Zero();
  double masked_fraction = 0.0;  // fraction of pixels ignored by the mask
};

struct CameraPairReport {
  size_t first = 0;
  size_t second = 0;
  double baseline_m = 0.0;
  double axis_angle_deg = 0.0;    // angle between the optical axes
  double overlap_sr = 0.0;        // solid angle seen by both (directions at infinity)
  double overlap_fraction = 0.0;  // overlap over the smaller camera's solid angle
  bool overlapping = false;
  bool metric_triangulation = false;  // overlapping and baseline large enough
};

struct RigReport {
  std::vector<CameraReport> cameras;
  std::vector<CameraPairReport> pairs;  // every unordered pair
  double sphere_coverage = 0.0;         // fraction of the sphere seen by any camera
  bool has_metric_pair = false;         // some pair supports metric triangulation
  std::vector<std::string> warnings;    // suspicious calibration, in words
};

// Measures each camera's field of view and each pair's overlap by sampling
// bearings on the sphere, so it works for any lens model and FOV > 180 deg.
RigReport ComputeRigReport(const Rig& rig, const RigReportOptions& options = {});

}  // namespace mcoo
