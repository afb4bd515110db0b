#include "slam/objects/object_observation.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "graph/util/error.h"
#include "slam/sequence/mask_codec.h"

namespace mcoo::objects {
namespace {

constexpr double kPi = 3.14159265358979323846;

Polygon2d InscribedBoxEllipse(const std::array<double, 4>& bbox, int count) {
  Polygon2d outline;
  const double cx = 0.5 * (bbox[0] + bbox[2]);
  const double cy = 0.5 * (bbox[1] + bbox[3]);
  const double rx = 0.5 * (bbox[2] - bbox[0]);
  const double ry = 0.5 * (bbox[3] - bbox[1]);
  for (int k = 0; k < count; ++k) {
    const double t = 2.0 * kPi * k / count;
    outline.emplace_back(cx + rx * std::cos(t), cy + ry * std::sin(t));
  }
  return outline;
}

// The closed outline moved `offset` outward along its normals (the
// orientation comes from the signed area, so either winding works).
std::vector<Eigen::Vector2d> OffsetOutline(const std::vector<Eigen::Vector2d>& points,
                                           double offset) {
  const size_t n = points.size();
  if (n < 3) return points;
  double twice_area = 0.0;
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d& p = points[i];
    const Eigen::Vector2d& q = points[(i + 1) % n];
    twice_area += p.x() * q.y() - q.x() * p.y();
  }
  if (twice_area == 0.0) return points;
  const double side = twice_area > 0.0 ? 1.0 : -1.0;
  std::vector<Eigen::Vector2d> moved(n);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d tangent = points[(i + 1) % n] - points[(i + n - 1) % n];
    const double length = tangent.norm();
    moved[i] = points[i];
    if (length > 1e-12) {
      moved[i] += side * offset * Eigen::Vector2d(tangent.y(), -tangent.x()) / length;
    }
  }
  return moved;
}

// The axis-aligned extent (low, high corners) of non-empty points.
std::pair<Eigen::Vector2d, Eigen::Vector2d> Extent(const std::vector<Eigen::Vector2d>& points) {
  Eigen::Vector2d low = points.front();
  Eigen::Vector2d high = points.front();
  for (const Eigen::Vector2d& p : points) {
    low = low.cwiseMin(p);
    high = high.cwiseMax(p);
  }
  return {low, high};
}

// The axis-aligned ellipse inscribed in the points' extent.
std::optional<EllipseFitResult> ExtentEllipse(const std::vector<Eigen::Vector2d>& points) {
  if (points.size() < 3) return std::nullopt;
  const auto [low, high] = Extent(points);
  EllipseFitResult result;
  result.ellipse.center = 0.5 * (low + high);
  result.ellipse.semi_axes = 0.5 * (high - low);
  result.ellipse.angle = 0.0;
  result.inlier_ratio = 1.0;
  return result;
}

// The ellipse with the area moments of the polygon through the points (in
// order): mean = centroid, shape matrix = 4 x covariance (exact for an ellipse).
std::optional<EllipseFitResult> MomentEllipse(const std::vector<Eigen::Vector2d>& points) {
  const size_t n = points.size();
  if (n < 3) return std::nullopt;
  const Eigen::Vector2d origin = points.front();
  double area = 0.0;
  Eigen::Vector2d first = Eigen::Vector2d::Zero();
  Eigen::Matrix2d second = Eigen::Matrix2d::Zero();
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d p = points[i] - origin;
    const Eigen::Vector2d q = points[(i + 1) % n] - origin;
    const double cross = p.x() * q.y() - q.x() * p.y();
    area += 0.5 * cross;
    first += cross * (p + q) / 6.0;
    second(0, 0) += cross * (p.x() * p.x() + p.x() * q.x() + q.x() * q.x()) / 12.0;
    second(1, 1) += cross * (p.y() * p.y() + p.y() * q.y() + q.y() * q.y()) / 12.0;
    second(0, 1) +=
        cross * (2 * p.x() * p.y() + p.x() * q.y() + q.x() * p.y() + 2 * q.x() * q.y()) / 24.0;
  }
  if (!(std::abs(area) > 0.0)) return std::nullopt;
  second(1, 0) = second(0, 1);
  const Eigen::Vector2d mean = first / area;
  Gaussian2d gaussian;
  gaussian.mean = mean + origin;
  gaussian.covariance = 4.0 * (second / area - mean * mean.transpose());
  const std::optional<Ellipse2d> ellipse = GaussianToEllipse(gaussian);
  if (!ellipse) return std::nullopt;
  EllipseFitResult result;
  result.ellipse = *ellipse;
  result.inlier_ratio = 1.0;
  return result;
}

}  // namespace

std::string EllipseModelName(EllipseModel model) {
  switch (model) {
    case EllipseModel::kExtent:
      return "extent";
    case EllipseModel::kMoments:
      return "moments";
    case EllipseModel::kOutlineFit:
      return "outline_fit";
  }
  return "extent";
}

std::optional<EllipseModel> ParseEllipseModel(const std::string& name) {
  for (const EllipseModel model :
       {EllipseModel::kExtent, EllipseModel::kMoments, EllipseModel::kOutlineFit}) {
    if (name == EllipseModelName(model)) return model;
  }
  return std::nullopt;
}

Eigen::Vector3d CameraCentre(const LocalPlane& plane) {
  return plane.plane_from_world.Inverse().translation;
}

Eigen::Vector3d CentreRay(const ObjectObservation& observation) {
  const Eigen::Vector3d in_plane(observation.ellipse.center.x(), observation.ellipse.center.y(),
                                 1.0);
  return (observation.plane.plane_from_world.rotation.conjugate() * in_plane).normalized();
}

double OutlineBoxCoverage(const Polygon2d& outline, const std::array<double, 4>& bbox) {
  if (outline.empty()) return 0.0;
  const auto [low, high] = Extent(outline);
  // Outlines run through boundary pixel centres, the box along pixel edges.
  const double width = bbox[2] - bbox[0];
  const double height = bbox[3] - bbox[1];
  if (!(width > 0.0 && height > 0.0)) return 1.0;
  return std::min(std::min(1.0, (high.x() - low.x() + 1.0) / width),
                  std::min(1.0, (high.y() - low.y() + 1.0) / height));
}

void ObservationOptions::Check() const {
  if (contour_samples < 12 || contour_samples > 4096) {
    ThrowInputError("observation.contour_samples", "must be in [12, 4096]");
  }
  if (!(border_margin_px >= 0.0)) ThrowInputError("observation.border_margin_px", "must be >= 0");
  if (!(outline_offset_px >= 0.0 && outline_offset_px <= 10.0)) {
    ThrowInputError("observation.outline_offset_px", "must be in [0, 10]");
  }
  if (!(min_box_coverage >= 0.0 && min_box_coverage <= 1.0)) {
    ThrowInputError("observation.min_box_coverage", "must be in [0, 1]");
  }
  if (!(max_dropped_fraction >= 0.0 && max_dropped_fraction < 1.0)) {
    ThrowInputError("observation.max_dropped_fraction", "must be in [0, 1)");
  }
  if (!(inlier_distance_px >= 0.0)) {
    ThrowInputError("observation.inlier_distance_px", "must be >= 0");
  }
  if (!(min_plane_z > 0.0 && min_plane_z < 1.0)) {
    ThrowInputError("observation.min_plane_z", "must be in (0, 1)");
  }
  if (!(min_semi_axis > 0.0 && max_semi_axis > min_semi_axis)) {
    ThrowInputError("observation.max_semi_axis", "must exceed min_semi_axis > 0");
  }
  fit.Check();
}

std::vector<Eigen::Vector2d> ResamplePolygon(const Polygon2d& polygon, int count) {
  std::vector<Eigen::Vector2d> samples;
  const size_t n = polygon.size();
  if (n == 0 || count <= 0) return samples;
  std::vector<double> cumulative(n + 1, 0.0);
  for (size_t i = 0; i < n; ++i) {
    cumulative[i + 1] = cumulative[i] + (polygon[(i + 1) % n] - polygon[i]).norm();
  }
  const double perimeter = cumulative[n];
  if (perimeter <= 0.0) return samples;
  samples.reserve(static_cast<size_t>(count));
  size_t edge = 0;
  for (int k = 0; k < count; ++k) {
    const double s = perimeter * k / count;
    while (edge + 1 < n && cumulative[edge + 1] < s) ++edge;
    const double length = cumulative[edge + 1] - cumulative[edge];
    const double t = length > 0.0 ? (s - cumulative[edge]) / length : 0.0;
    samples.push_back(polygon[edge] + t * (polygon[(edge + 1) % n] - polygon[edge]));
  }
  return samples;
}

std::optional<ObjectObservation> MakeObservation(const Detection& detection,
                                                 const CameraModel& camera,
                                                 const Rigid3d& world_from_body,
                                                 const Rigid3d& body_from_cam,
                                                 const ObservationOptions& options,
                                                 const std::optional<Eigen::Vector3d>& body_up) {
  Polygon2d outline;
  if (detection.mask) {
    outline = MaskToContour(DecodeRleMask(*detection.mask));
  }
  if (outline.size() < 3) outline = detection.contour;
  // The box's edges already are the silhouette's (pixel edges, not centres).
  const bool from_box =
      outline.size() < 3 || OutlineBoxCoverage(outline, detection.bbox) < options.min_box_coverage;
  if (from_box) outline = InscribedBoxEllipse(detection.bbox, options.contour_samples);
  std::vector<Eigen::Vector2d> pixels = ResamplePolygon(outline, options.contour_samples);
  if (pixels.empty()) return std::nullopt;
  if (!from_box && options.outline_offset_px > 0.0) {
    pixels = OffsetOutline(pixels, options.outline_offset_px);
  }

  // Back-project; points on the image border are where the mask was cut, not
  // the object's outline.
  std::vector<Eigen::Vector3d> bearings;
  std::vector<Eigen::Vector2d> kept_pixels;
  bearings.reserve(pixels.size());
  const double margin = options.border_margin_px;
  const Eigen::Vector2d image_center(0.5 * (camera.width() - 1), 0.5 * (camera.height() - 1));
  for (const Eigen::Vector2d& pixel : pixels) {
    if (pixel.x() < margin - 0.5 || pixel.y() < margin - 0.5 ||
        pixel.x() > camera.width() - 0.5 - margin || pixel.y() > camera.height() - 0.5 - margin) {
      continue;
    }
    const std::optional<Eigen::Vector3d> bearing = camera.Unproject(pixel);
    // Near the edge of a fisheye's image circle the mask is cut by the lens:
    // a point a margin further out (radially) must still unproject.
    const Eigen::Vector2d outward = pixel - image_center;
    if (margin > 0.0 && outward.norm() > 1e-9 &&
        !camera.Unproject(pixel + (margin + 1.0) * outward.normalized())) {
      continue;
    }
    if (bearing) {
      bearings.push_back(bearing->normalized());
      kept_pixels.push_back(pixel);
    }
  }
  const int total = static_cast<int>(pixels.size());
  if (static_cast<int>(bearings.size()) < options.fit.min_points) return std::nullopt;
  Eigen::Vector3d axis = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& b : bearings) axis += b;
  if (axis.norm() < 1e-9) return std::nullopt;
  axis.normalize();

  std::optional<Eigen::Vector3d> down_in_cam;
  if (body_up && options.upright_plane) {
    down_in_cam = -(body_from_cam.rotation.conjugate() * *body_up);
  }
  const Eigen::Quaterniond plane_from_cam = PlaneFromCamRotation(axis, down_in_cam);
  std::vector<Eigen::Vector2d> plane_points;
  std::vector<Eigen::Vector2d> plane_pixels;
  plane_points.reserve(bearings.size());
  for (size_t i = 0; i < bearings.size(); ++i) {
    const Eigen::Vector3d p = plane_from_cam * bearings[i];
    if (p.z() < options.min_plane_z) continue;
    plane_points.emplace_back(p.x() / p.z(), p.y() / p.z());
    plane_pixels.push_back(kept_pixels[i]);
  }
  const int kept = static_cast<int>(plane_points.size());
  if (kept < options.fit.min_points) return std::nullopt;
  // Plane units per pixel along this outline: sets the fit's noise floor.
  double plane_length = 0.0;
  double pixel_length = 0.0;
  for (size_t i = 1; i < plane_points.size(); ++i) {
    plane_length += (plane_points[i] - plane_points[i - 1]).norm();
    pixel_length += (plane_pixels[i] - plane_pixels[i - 1]).norm();
  }
  std::optional<EllipseFitResult> fit;
  if (options.ellipse_model == EllipseModel::kOutlineFit) {
    EllipseFitOptions fit_options = options.fit;
    if (pixel_length > 0.0) {
      fit_options.min_inlier_distance =
          std::max(fit_options.min_inlier_distance,
                   options.inlier_distance_px * plane_length / pixel_length);
    }
    fit = FitEllipseRobust(plane_points, fit_options);
  } else if (options.ellipse_model == EllipseModel::kExtent) {
    fit = ExtentEllipse(plane_points);
  } else {
    fit = MomentEllipse(plane_points);
  }
  if (!fit) return std::nullopt;
  const Ellipse2d& ellipse = fit->ellipse;
  if (!(ellipse.semi_axes.minCoeff() >= options.min_semi_axis) ||
      !(ellipse.semi_axes.maxCoeff() <= options.max_semi_axis) ||
      !(ellipse.center.norm() <= options.max_semi_axis)) {
    return std::nullopt;
  }

  ObjectObservation observation;
  observation.label = detection.label;
  observation.score = detection.score;
  observation.track_id = detection.track_id;
  observation.view_group = detection.view_group;
  observation.plane_from_body =
      Rigid3d(plane_from_cam, Eigen::Vector3d::Zero()) * body_from_cam.Inverse();
  observation.plane.plane_from_world = observation.plane_from_body * world_from_body.Inverse();
  observation.ellipse = ellipse;
  observation.gaussian = EllipseToGaussian(ellipse);
  observation.fit_inlier_ratio = fit->inlier_ratio;
  const double dropped = 1.0 - static_cast<double>(kept) / total;
  observation.truncated = dropped > options.max_dropped_fraction;
  return observation;
}

}  // namespace mcoo::objects
