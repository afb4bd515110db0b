#include "slam/rig/rig_report.h"

#include <cmath>

#include <opencv2/imgcodecs.hpp>

#include "graph/util/error.h"

namespace mcoo {
namespace {

constexpr double kPi = 3.14159265358979323846;

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b)) * 180.0 / kPi;
}

// Angle between the bearings of two pixels, or 0 when either is invalid.
double AngleBetweenPixels(const CameraModel& model, const Eigen::Vector2d& a,
                          const Eigen::Vector2d& b) {
  const auto bearing_a = model.Unproject(a);
  const auto bearing_b = model.Unproject(b);
  if (!bearing_a || !bearing_b) return 0.0;
  return AngleDeg(*bearing_a, *bearing_b);
}

// Sweeps a row or column from the centre outwards in both directions and sums
// the angles, so FOVs beyond 180 degrees are measured correctly.
double SweepFovDeg(const CameraModel& model, bool horizontal) {
  const double cx = model.width() / 2.0 - 0.5;
  const double cy = model.height() / 2.0 - 0.5;
  const int extent = horizontal ? model.width() : model.height();
  double total = 0.0;
  for (int direction : {-1, 1}) {
    Eigen::Vector2d previous(cx, cy);
    const int steps = extent / 2;
    for (int s = 1; s <= steps; ++s) {
      const double offset = direction * (extent / 2.0) * s / steps;
      const Eigen::Vector2d pixel =
          horizontal ? Eigen::Vector2d(cx + offset, cy) : Eigen::Vector2d(cx, cy + offset);
      if (!model.Unproject(pixel)) break;
      total += AngleBetweenPixels(model, previous, pixel);
      previous = pixel;
    }
  }
  return total;
}

struct CameraCoverage {
  const RigCamera* camera = nullptr;
  cv::Mat mask;  // CV_8U, non-zero = ignored pixel; empty = none
  Eigen::Matrix3d cam_from_body_rotation;
};

bool Sees(const CameraCoverage& coverage, const Eigen::Vector3d& direction_in_body) {
  const Eigen::Vector3d direction_in_cam = coverage.cam_from_body_rotation * direction_in_body;
  const auto pixel = coverage.camera->model->Project(direction_in_cam);
  if (!pixel || !coverage.camera->model->InImage(*pixel)) return false;
  if (!coverage.mask.empty()) {
    const int u = static_cast<int>(std::lround((*pixel)(0)));
    const int v = static_cast<int>(std::lround((*pixel)(1)));
    if (u >= 0 && v >= 0 && u < coverage.mask.cols && v < coverage.mask.rows &&
        coverage.mask.at<unsigned char>(v, u) != 0) {
      return false;
    }
  }
  return true;
}

}  // namespace

void RigReportOptions::Check() const {
  if (sphere_samples < 100 || sphere_samples > 10000000) {
    ThrowInputError("sphere_samples", "must be in [100, 10000000]");
  }
  if (!(min_overlap_sr >= 0.0) || !std::isfinite(min_overlap_sr)) {
    ThrowInputError("min_overlap_sr", "must be a finite number >= 0");
  }
  if (!(min_baseline_m >= 0.0) || !std::isfinite(min_baseline_m)) {
    ThrowInputError("min_baseline_m", "must be a finite number >= 0");
  }
}

RigReport ComputeRigReport(const Rig& rig, const RigReportOptions& options) {
  options.Check();
  RigReport report;
  std::vector<CameraCoverage> coverages;
  for (const RigCamera& camera : rig.cameras()) {
    const CameraModel& model = *camera.model;
    CameraReport camera_report;
    camera_report.name = camera.name;
    camera_report.model = model.Name();
    camera_report.width = model.width();
    camera_report.height = model.height();
    camera_report.horizontal_fov_deg = SweepFovDeg(model, true);
    camera_report.vertical_fov_deg = SweepFovDeg(model, false);
    camera_report.optical_axis_in_body = camera.body_from_cam.rotation * Eigen::Vector3d::UnitZ();
    camera_report.position_in_body = camera.body_from_cam.translation;

    CameraCoverage coverage;
    coverage.camera = &camera;
    coverage.cam_from_body_rotation = camera.body_from_cam.rotation.conjugate().toRotationMatrix();
    if (options.use_masks && !camera.mask_path.empty()) {
      coverage.mask = cv::imread(camera.mask_path.string(), cv::IMREAD_GRAYSCALE);
      if (coverage.mask.empty()) {
        ThrowInputError(camera.mask_path.string(),
                        "cannot read the mask image of camera '" + camera.name + "'");
      }
      if (coverage.mask.cols != model.width() || coverage.mask.rows != model.height()) {
        ThrowInputError(camera.mask_path.string(), "mask is " + std::to_string(coverage.mask.cols) +
                                                       "x" + std::to_string(coverage.mask.rows) +
                                                       " but camera '" + camera.name + "' is " +
                                                       std::to_string(model.width()) + "x" +
                                                       std::to_string(model.height()));
      }
      camera_report.masked_fraction =
          static_cast<double>(cv::countNonZero(coverage.mask)) / coverage.mask.total();
    }
    coverages.push_back(coverage);
    report.cameras.push_back(camera_report);
  }

  // Fibonacci lattice on the sphere: equal-area samples.
  const size_t n = rig.size();
  const int samples = options.sphere_samples;
  const double sample_sr = 4.0 * kPi / samples;
  const double golden_angle = kPi * (3.0 - std::sqrt(5.0));
  std::vector<int> seen_count(n, 0);
  std::vector<int> pair_count(n * n, 0);
  std::vector<double> max_incidence(n, 0.0);
  int covered = 0;
  std::vector<char> sees(n);
  for (int i = 0; i < samples; ++i) {
    const double z = 1.0 - (2.0 * i + 1.0) / samples;
    const double radius = std::sqrt(std::max(0.0, 1.0 - z * z));
    const double phi = golden_angle * i;
    const Eigen::Vector3d direction(radius * std::cos(phi), radius * std::sin(phi), z);
    bool any = false;
    for (size_t c = 0; c < n; ++c) {
      sees[c] = Sees(coverages[c], direction);
      if (sees[c]) {
        any = true;
        ++seen_count[c];
        const Eigen::Vector3d in_cam = coverages[c].cam_from_body_rotation * direction;
        max_incidence[c] = std::max(max_incidence[c], CameraModel::IncidenceAngle(in_cam));
      }
    }
    if (any) ++covered;
    for (size_t a = 0; a < n; ++a) {
      if (!sees[a]) continue;
      for (size_t b = a + 1; b < n; ++b) {
        if (sees[b]) ++pair_count[a * n + b];
      }
    }
  }
  report.sphere_coverage = static_cast<double>(covered) / samples;
  for (size_t c = 0; c < n; ++c) {
    report.cameras[c].solid_angle_sr = seen_count[c] * sample_sr;
    report.cameras[c].max_fov_deg = 2.0 * max_incidence[c] * 180.0 / kPi;
    if (seen_count[c] == 0) {
      report.warnings.push_back("camera '" + report.cameras[c].name +
                                "' sees no direction: check its intrinsics and resolution");
    }
  }
  for (size_t a = 0; a < n; ++a) {
    for (size_t b = a + 1; b < n; ++b) {
      CameraPairReport pair;
      pair.first = a;
      pair.second = b;
      pair.baseline_m =
          (report.cameras[a].position_in_body - report.cameras[b].position_in_body).norm();
      pair.axis_angle_deg =
          AngleDeg(report.cameras[a].optical_axis_in_body, report.cameras[b].optical_axis_in_body);
      pair.overlap_sr = pair_count[a * n + b] * sample_sr;
      const double smaller =
          std::min(report.cameras[a].solid_angle_sr, report.cameras[b].solid_angle_sr);
      pair.overlap_fraction = smaller > 0 ? pair.overlap_sr / smaller : 0.0;
      pair.overlapping = pair.overlap_sr >= options.min_overlap_sr;
      pair.metric_triangulation = pair.overlapping && pair.baseline_m >= options.min_baseline_m;
      report.has_metric_pair = report.has_metric_pair || pair.metric_triangulation;
      if (pair.baseline_m < 1e-9 && pair.axis_angle_deg < 1e-6) {
        report.warnings.push_back("cameras '" + report.cameras[a].name + "' and '" +
                                  report.cameras[b].name +
                                  "' have identical extrinsics: is a transform missing?");
      } else if (pair.baseline_m > 10.0) {
        report.warnings.push_back(
            "cameras '" + report.cameras[a].name + "' and '" + report.cameras[b].name + "' are " +
            std::to_string(pair.baseline_m) + " m apart: are the extrinsics in metres?");
      }
      report.pairs.push_back(pair);
    }
  }
  if (n > 1 && !report.has_metric_pair) {
    report.warnings.push_back(
        "no camera pair overlaps with a baseline: scale must come from motion");
  }
  return report;
}

}  // namespace mcoo
