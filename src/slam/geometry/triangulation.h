#pragma once

#include <optional>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "graph/geometry/rigid3.h"

namespace mcoo {

// One observation of a point: a unit bearing in a camera of a rig whose body
// is at world_from_body. Two cameras of one multi-frame (same body pose) give
// metric depth; observations across keyframes give depth from motion.
struct BearingRay {
  Rigid3d world_from_body;
  Rigid3d body_from_cam;
  Eigen::Vector3d bearing_in_cam = Eigen::Vector3d::UnitZ();  // unit; any direction, z < 0 too
};

struct TriangulationOptions {
  double min_parallax_deg = 1.0;  // reject rays meeting at a smaller angle (unreliable depth)
  double max_error_deg = 0.5;     // reject when any observation's angular error exceeds this
  int max_iterations = 10;        // Gauss-Newton iterations after the linear (midpoint) solution

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

// Why TriangulateBearings returned nullopt.
enum class TriangulationFailure {
  kNone,
  kTooFewRays,    // fewer than two rays
  kLowParallax,   // rays (nearly) parallel: below min_parallax_deg
  kDegenerate,    // the linear system is singular or the refinement diverged
  kBehindCamera,  // the point lies behind a ray: bearing . (point - centre) <= 0
  kLargeError,    // an observation's angular error exceeds max_error_deg
};
std::string_view TriangulationFailureName(TriangulationFailure failure);

struct TriangulatedPoint {
  Eigen::Vector3d point_in_world = Eigen::Vector3d::Zero();
  double parallax_deg = 0.0;   // largest angle between two rays at the point
  double max_error_deg = 0.0;  // largest angular error over the rays
  double rms_error_deg = 0.0;  // root mean square angular error over the rays
};

// The point minimizing the sum of squared distances to the rays (the
// midpoint method, linear and valid for bearings in any direction). Nullopt
// for fewer than two rays or (nearly) parallel rays. No quality checks.
std::optional<Eigen::Vector3d> TriangulateMidpoint(const std::vector<BearingRay>& rays);

// Triangulates a point from two or more rays: midpoint solution, then
// Gauss-Newton on the tangent-plane bearing residuals, then the checks of
// `options` (parallax, positive depth along every ray, so that a fisheye ray
// beyond 90 degrees is accepted but a point behind it is not, angular error).
// Returns nullopt and sets `failure` (when not null) if a check fails.
// Throws InputError for invalid options.
std::optional<TriangulatedPoint> TriangulateBearings(const TriangulationOptions& options,
                                                     const std::vector<BearingRay>& rays,
                                                     TriangulationFailure* failure = nullptr);

}  // namespace mcoo
