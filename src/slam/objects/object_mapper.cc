#include "slam/objects/object_mapper.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <queue>
#include <tuple>

#include <spdlog/spdlog.h>
#include <Eigen/Cholesky>

#include "graph/util/error.h"
#include "graph/util/parallel.h"
#include "slam/objects/hungarian.h"

namespace mcoo::objects {

void AssociationOptions::Check() const {
  if (!(wasserstein_scale > 0.0)) ThrowInputError("association.wasserstein_scale", "must be > 0");
  if (!(relative_wasserstein_scale >= 0.0)) {
    ThrowInputError("association.relative_wasserstein_scale", "must be >= 0");
  }
  if (!(accept_score >= 0.0 && accept_score <= 1.0)) {
    ThrowInputError("association.accept_score", "must be in [0, 1]");
  }
  if (!(assign_score >= 0.0 && assign_score <= 1.0)) {
    ThrowInputError("association.assign_score", "must be in [0, 1]");
  }
  if (!(relink_score >= 0.0 && relink_score <= 1.0)) {
    ThrowInputError("association.relink_score", "must be in [0, 1]");
  }
  if (!(link_bonus >= 0.0 && link_bonus <= 10.0)) {
    ThrowInputError("association.link_bonus", "must be in [0, 10]");
  }
  if (!(cross_label_factor >= 0.0 && cross_label_factor <= 1.0)) {
    ThrowInputError("association.cross_label_factor", "must be in [0, 1]");
  }
  if (!(min_detection_score >= 0.0 && min_detection_score <= 1.0)) {
    ThrowInputError("association.min_detection_score", "must be in [0, 1]");
  }
  if (!(max_candidate_distance_m > 0.0)) {
    ThrowInputError("association.max_candidate_distance_m", "must be > 0");
  }
  // (Finite: it becomes integer nanoseconds.)
  if (!(memory_horizon_s > 0.0 && memory_horizon_s <= 1e9)) {
    ThrowInputError("association.memory_horizon_s", "must be in (0, 1e9] seconds");
  }
}

std::map<std::string, ObjectSizePrior> DefaultObjectSizePriors() {
  // Geometric mean of the half dimensions (see the header).
  const auto size = [](double length, double width, double height, double log_sigma) {
    return ObjectSizePrior{std::cbrt(length * width * height / 8.0), log_sigma,
                           std::log(height / std::sqrt(length * width)),
                           std::log(std::max(length, width) / std::min(length, width))};
  };
  // Plants grow to no standard shape: no aspect prior (round).
  const auto shapeless = [](ObjectSizePrior prior) {
    prior.log_aspect = prior.log_horizontal_aspect = 0.0;
    return prior;
  };
  return {
      {"car", size(4.5, 1.8, 1.5, 0.2)},
      {"truck", size(8.0, 2.5, 3.2, 0.35)},
      {"bus", size(12.0, 2.5, 3.2, 0.25)},
      {"van", size(5.0, 2.0, 2.2, 0.25)},
      {"motorcycle", size(2.1, 0.8, 1.2, 0.25)},
      {"bicycle", size(1.8, 0.6, 1.1, 0.25)},
      {"person", size(0.5, 0.4, 1.75, 0.25)},
      {"tree", shapeless(size(4.0, 4.0, 6.0, 0.45))},
      {"street lamp", size(0.3, 0.3, 6.0, 0.45)},
      {"traffic sign", size(0.7, 0.1, 2.5, 0.35)},
      {"traffic light", size(0.4, 0.4, 3.5, 0.35)},
      {"fire hydrant", size(0.4, 0.4, 0.8, 0.25)},
      {"bench", size(1.6, 0.6, 0.8, 0.25)},
      {"trash bin", size(0.6, 0.6, 1.0, 0.25)},
      {"mailbox", size(0.5, 0.5, 1.2, 0.25)},
      {"potted plant", shapeless(size(0.6, 0.6, 1.0, 0.35))},
      {"bollard", size(0.2, 0.2, 1.0, 0.3)},
      {"traffic cone", size(0.35, 0.35, 0.7, 0.25)},
  };
}

void ObjectMapperOptions::Check() const {
  embedding.Check();
  for (const auto& [label, prior] : size_priors) {
    if (!(prior.semi_axis_m > 0.0) || !std::isfinite(prior.semi_axis_m) ||
        !(prior.log_sigma > 0.0) || !std::isfinite(prior.log_sigma)) {
      ThrowInputError("size_priors." + label, "size and spread must be finite and > 0");
    }
    if (!std::isfinite(prior.log_aspect) || !(prior.log_horizontal_aspect >= 0.0) ||
        !std::isfinite(prior.log_horizontal_aspect)) {
      ThrowInputError("size_priors." + label,
                      "aspects must be finite, the horizontal one >= 0 (longer over shorter)");
    }
  }
  observation.Check();
  init.Check();
  refine.Check();
  association.Check();
  if (min_init_observations < 2) ThrowInputError("min_init_observations", "must be at least 2");
  if (min_init_keyframes < 1) ThrowInputError("min_init_keyframes", "must be at least 1");
  if (refine_always_below < 0) ThrowInputError("refine_always_below", "must be >= 0");
  if (refine_interval < 1) ThrowInputError("refine_interval", "must be at least 1");
  if (max_refine_observations < 3) {
    ThrowInputError("max_refine_observations", "must be at least 3");
  }
  if (incremental_iterations < 1) ThrowInputError("incremental_iterations", "must be at least 1");
  if (min_observations < 1) ThrowInputError("min_observations", "must be at least 1");
  if (prune_after_keyframes < 0) ThrowInputError("prune_after_keyframes", "must be >= 0");
  if (!(max_axis_ratio >= 1.0)) ThrowInputError("max_axis_ratio", "must be >= 1");
  if (!(max_semi_axis_m > 0.0)) ThrowInputError("max_semi_axis_m", "must be > 0");
  if (!(max_relative_rms > 0.0)) ThrowInputError("max_relative_rms", "must be > 0");
  if (!(max_relative_median > 0.0)) ThrowInputError("max_relative_median", "must be > 0");
  if (!(merge_iou > 0.0 && merge_iou <= 1.0)) ThrowInputError("merge_iou", "must be in (0, 1]");
  if (!(merge_centre_factor >= 0.0) || !std::isfinite(merge_centre_factor)) {
    ThrowInputError("merge_centre_factor", "must be finite and >= 0");
  }
  if (point_min_views < 1) ThrowInputError("point_min_views", "must be at least 1");
  if (!(point_min_inside_share >= 0.0 && point_min_inside_share <= 1.0)) {
    ThrowInputError("point_min_inside_share", "must be in [0, 1]");
  }
  if (box_passes < 0) ThrowInputError("box_passes", "must be >= 0");
  if (!(box_silhouette_weight >= 0.0 && box_silhouette_weight <= 1.0)) {
    ThrowInputError("box_silhouette_weight", "must be in [0, 1]");
  }
  if (!(max_range_m >= 0.0)) ThrowInputError("max_range_m", "must be >= 0 (0: off)");
  if (!(min_parallax_span_deg >= 0.0 && min_parallax_span_deg < 180.0)) {
    ThrowInputError("min_parallax_span_deg", "must be in [0, 180)");
  }
  if (!(merge_score >= 0.0 && merge_score <= 1.0)) {
    ThrowInputError("merge_score", "must be in [0, 1]");
  }
  if (!(body_height_m >= 0.0) || !std::isfinite(body_height_m)) {
    ThrowInputError("body_height_m", "must be finite and >= 0 (0: estimated)");
  }
  if (body_up && !IsUsableDirection(*body_up)) {
    ThrowInputError("body_up", "must be a finite non-zero vector (length in [1e-100, 1e100])");
  }
  if (!(ground_max_distance_m >= 0.0) || !std::isfinite(ground_max_distance_m)) {
    ThrowInputError("ground_max_distance_m", "must be finite and >= 0 (0: no limit)");
  }
  if (occlusion_passes < 0) ThrowInputError("occlusion_passes", "must be >= 0 (0: off)");
  if (threads < 0 || threads > 256) ThrowInputError("threads", "must be in [0, 256] (0: all)");
  if (merge_ray_max_observations < 0) {
    ThrowInputError("merge_ray_max_observations", "must be >= 0 (0: off)");
  }
  if (!(merge_ray_max_size_ratio > 0.0)) ThrowInputError("merge_ray_max_size_ratio", "must be > 0");
  if (!(merge_min_reverse_score >= 0.0 && merge_min_reverse_score <= 1.0)) {
    ThrowInputError("merge_min_reverse_score", "must be in [0, 1]");
  }
  if (!(local_ground_margin_m >= 0.0) || !std::isfinite(local_ground_margin_m)) {
    ThrowInputError("local_ground_margin_m", "must be finite and >= 0");
  }
  if (!(local_ground_max_step_m >= 0.0) || !std::isfinite(local_ground_max_step_m)) {
    ThrowInputError("local_ground_max_step_m", "must be finite and >= 0");
  }
  if (local_ground_min_points < 1) ThrowInputError("local_ground_min_points", "must be at least 1");
  if (merge_score_observations < 1) {
    ThrowInputError("merge_score_observations", "must be at least 1");
  }
  if (!(outlier_factor >= 0.0) || !std::isfinite(outlier_factor)) {
    ThrowInputError("outlier_factor", "must be finite and >= 0 (0: off)");
  }
  if (!(outlier_min_error >= 0.0) || !std::isfinite(outlier_min_error)) {
    ThrowInputError("outlier_min_error", "must be finite and >= 0");
  }
  if (outlier_min_observations < 1) {
    ThrowInputError("outlier_min_observations", "must be at least 1");
  }
  if (gather_min_observations < 1) ThrowInputError("gather_min_observations", "must be at least 1");
  if (!(gather_max_offset > 0.0) || !std::isfinite(gather_max_offset)) {
    ThrowInputError("gather_max_offset", "must be finite and > 0");
  }
  if (!(gather_max_size_ratio >= 1.0) || !std::isfinite(gather_max_size_ratio)) {
    ThrowInputError("gather_max_size_ratio", "must be finite and >= 1");
  }
  if (!(gather_min_parallax_deg >= 0.0 && gather_min_parallax_deg < 180.0)) {
    ThrowInputError("gather_min_parallax_deg", "must be in [0, 180)");
  }
}

std::string AssociationScoreName(AssociationScore score) {
  switch (score) {
    case AssociationScore::kWeighted:
      return "weighted";
    case AssociationScore::kIoU:
      return "iou";
    case AssociationScore::kWasserstein:
      return "wasserstein";
  }
  return "weighted";
}

std::optional<AssociationScore> ParseAssociationScore(const std::string& name) {
  if (name == "weighted") return AssociationScore::kWeighted;
  if (name == "iou") return AssociationScore::kIoU;
  if (name == "wasserstein") return AssociationScore::kWasserstein;
  return std::nullopt;
}

std::optional<Eigen::Vector3d> ObjectLandmark::PointCentroid() const {
  if (points.empty()) return std::nullopt;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (const auto& [id, position] : points) sum += position;
  return Eigen::Vector3d(sum / static_cast<double>(points.size()));
}

namespace {

// The fit figures of the refinement that left the object's ellipsoid.
void StoreFit(const EllipsoidRefineSummary& summary, ObjectLandmark* object) {
  object->rms_wasserstein = summary.rms_wasserstein;
  object->relative_rms = summary.relative_rms;
  object->relative_median = summary.relative_median;
}

// The sides of detection `index`'s box that a detection in front (reaching
// lower in an upright camera's image) overlaps: ObjectObservation::cut_sides.
uint8_t CutSides(const std::vector<Detection>& detections, size_t index, double min_score) {
  const std::array<double, 4>& box = detections[index].bbox;
  const double width = box[2] - box[0];
  const double height = box[3] - box[1];
  if (!(width > 0.0 && height > 0.0)) return 0;
  uint8_t sides = 0;
  for (size_t k = 0; k < detections.size(); ++k) {
    if (k == index || detections[k].score < min_score) continue;
    const std::array<double, 4>& other = detections[k].bbox;
    if (!(other[3] > box[3] + 1.0)) continue;  // not in front
    const double w = std::min(box[2], other[2]) - std::max(box[0], other[0]);
    const double h = std::min(box[3], other[3]) - std::max(box[1], other[1]);
    if (!(w > 0.0 && h > 0.0)) continue;
    if (h >= 0.3 * height) {
      if (other[0] <= box[0] + 1.0 && other[2] > box[0]) sides |= kCutLeft;
      if (other[2] >= box[2] - 1.0 && other[0] < box[2]) sides |= kCutRight;
    }
    if (w >= 0.3 * width) {
      if (other[1] < box[3] && other[3] > box[3]) sides |= kCutBottom;
      if (other[1] <= box[1] + 1.0) sides |= kCutTop;
    }
  }
  return sides;
}

// `observation` with its cut sides (axis-aligned extent) widened to
// `predicted` where that reaches farther out.
ObjectObservation WidenCutSides(const ObjectObservation& observation, const Ellipse2d& predicted) {
  ObjectObservation widened = observation;
  if (observation.cut_sides == 0 || observation.ellipse.angle != 0.0) return widened;
  const Eigen::Matrix2d shape = predicted.ShapeMatrix();
  const Eigen::Vector2d reach(std::sqrt(shape(0, 0)), std::sqrt(shape(1, 1)));
  Eigen::Vector2d low = observation.ellipse.center - observation.ellipse.semi_axes;
  Eigen::Vector2d high = observation.ellipse.center + observation.ellipse.semi_axes;
  const Eigen::Vector2d predicted_low = predicted.center - reach;
  const Eigen::Vector2d predicted_high = predicted.center + reach;
  if (observation.cut_sides & kCutLeft) low.x() = std::min(low.x(), predicted_low.x());
  if (observation.cut_sides & kCutRight) high.x() = std::max(high.x(), predicted_high.x());
  if (observation.cut_sides & kCutTop) low.y() = std::min(low.y(), predicted_low.y());
  if (observation.cut_sides & kCutBottom) high.y() = std::max(high.y(), predicted_high.y());
  widened.ellipse.center = 0.5 * (low + high);
  widened.ellipse.semi_axes = 0.5 * (high - low);
  widened.gaussian = EllipseToGaussian(widened.ellipse);
  return widened;
}

// At most `count` of the observations, evenly spread over the list (which
// is in time order), the newest always included.
std::vector<const ObjectObservation*> SpreadSubset(
    const std::vector<const ObjectObservation*>& observations, int count) {
  const size_t n = observations.size();
  if (count <= 0 || n <= static_cast<size_t>(count)) return observations;
  std::vector<const ObjectObservation*> subset;
  subset.reserve(static_cast<size_t>(count));
  for (int k = 0; k < count; ++k) {
    const size_t index =
        (n - 1) - static_cast<size_t>(static_cast<double>(k) * (n - 1) / (count - 1));
    subset.push_back(observations[index]);
  }
  std::reverse(subset.begin(), subset.end());
  return subset;
}

// The object's map points that lie inside its outlines from (almost) every
// view: the pipeline passes every point whose keypoint falls in a
// detection's box, background and ground included; those leave the
// silhouette as the viewpoint moves, points on the object stay in it.
std::vector<Eigen::Vector3d> ConsistentPoints(
    const ObjectLandmark& object, const std::vector<const ObjectObservation*>& observations,
    int min_views, double min_inside_share) {
  std::vector<Eigen::Vector3d> kept;
  for (const auto& [id, position] : object.points) {
    int seen = 0;
    int inside = 0;
    for (const ObjectObservation* o : observations) {
      const std::optional<Eigen::Vector2d> p = o->plane.Project(position, 1e-3);
      if (!p) continue;
      ++seen;
      // A little slack: outlines are noisy and points sit on the rim.
      Ellipse2d grown = o->ellipse;
      grown.semi_axes *= 1.15;
      if (grown.Contains(*p)) ++inside;
    }
    if (seen >= min_views && inside >= min_inside_share * seen) kept.push_back(position);
  }
  return kept;
}

std::optional<Eigen::Vector3d> Centroid(const std::vector<Eigen::Vector3d>& points,
                                        size_t min_points) {
  if (points.size() < std::max<size_t>(1, min_points)) return std::nullopt;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : points) sum += p;
  return Eigen::Vector3d(sum / static_cast<double>(points.size()));
}

// The axis-aligned ellipse inscribed in the extent, on `plane`, of the
// ellipsoid's bounding box (its 8 corners): what the extent model observes
// of a box-shaped object. nullopt when a corner is not in front of the plane.
std::optional<Ellipse2d> ProjectBoxExtent(const Ellipsoid& ellipsoid, const LocalPlane& plane) {
  Eigen::Vector2d low = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector2d high = -low;
  for (int corner = 0; corner < 8; ++corner) {
    const Eigen::Vector3d local((corner & 1) ? 1.0 : -1.0, (corner & 2) ? 1.0 : -1.0,
                                (corner & 4) ? 1.0 : -1.0);
    const Eigen::Vector3d world =
        ellipsoid.center + ellipsoid.rotation * local.cwiseProduct(ellipsoid.semi_axes);
    const Eigen::Vector3d p = plane.plane_from_world * world;
    if (!(p.z() > 1e-3)) return std::nullopt;
    const Eigen::Vector2d q = p.head<2>() / p.z();
    low = low.cwiseMin(q);
    high = high.cwiseMax(q);
  }
  Ellipse2d ellipse;
  ellipse.center = 0.5 * (low + high);
  ellipse.semi_axes = 0.5 * (high - low);
  ellipse.angle = 0.0;
  return ellipse;
}

// An extent observation of a box-shaped object turned into one of its
// inscribed ellipsoid, as seen through the current `estimate`: the observed
// extent scaled, per plane axis, by (the ellipsoid's over the box's
// projected extent)^weight, and moved by weight times the difference of
// their centres (weight 1: a true box; see box_silhouette_weight). nullopt
// for observations of another ellipse model (angle != 0) or no prediction.
std::optional<ObjectObservation> BoxToEllipsoidObservation(const ObjectObservation& observation,
                                                           const Ellipsoid& estimate,
                                                           double weight) {
  if (observation.ellipse.angle != 0.0) return std::nullopt;
  const std::optional<Ellipse2d> box = ProjectBoxExtent(estimate, observation.plane);
  const std::optional<Ellipse2d> outline = ProjectEllipsoid(estimate, observation.plane);
  if (!box || !outline) return std::nullopt;
  const Gaussian2d gaussian = EllipseToGaussian(*outline);
  const Eigen::Vector2d outline_extent(std::sqrt(gaussian.covariance(0, 0)),
                                       std::sqrt(gaussian.covariance(1, 1)));
  if (!(box->semi_axes.minCoeff() > 0.0) || !outline_extent.allFinite()) return std::nullopt;
  ObjectObservation corrected;
  corrected.keyframe_id = observation.keyframe_id;
  corrected.camera = observation.camera;
  corrected.plane = observation.plane;
  corrected.ellipse = observation.ellipse;
  const Eigen::Vector2d ratio = outline_extent.cwiseQuotient(box->semi_axes);
  corrected.ellipse.semi_axes = observation.ellipse.semi_axes.cwiseProduct(
      Eigen::Vector2d(std::pow(ratio.x(), weight), std::pow(ratio.y(), weight)));
  corrected.ellipse.center = observation.ellipse.center - weight * (box->center - gaussian.mean);
  corrected.gaussian = EllipseToGaussian(corrected.ellipse);
  return corrected;
}

// Fragments kept for GatherFragments() (between kMaxFragments and twice
// that, the newest).
constexpr size_t kMaxFragments = 20000;

// The largest angle (degrees) between two of the unit `directions` (0 for
// fewer than two).
double LargestAngleDeg(const std::vector<Eigen::Vector3d>& directions) {
  double min_cos = 1.0;
  for (size_t i = 0; i < directions.size(); ++i) {
    for (size_t j = i + 1; j < directions.size(); ++j) {
      min_cos = std::min(min_cos, directions[i].dot(directions[j]));
    }
  }
  return std::acos(std::clamp(min_cos, -1.0, 1.0)) * 180.0 / 3.14159265358979323846;
}

// Outlines that give a sight ray: not truncated, a proper ellipse.
bool GivesSightRay(const ObjectObservation& o) {
  return !o.truncated && o.ellipse.semi_axes.minCoeff() > 0.0;
}

SightRay SightRayOf(const ObjectObservation& o) {
  // Plane units grow by 1 + r^2 (1 / cos^2) off the plane's axis.
  const double off_axis = 1.0 + o.ellipse.center.squaredNorm();
  return {CameraCentre(o.plane), CentreRay(o), std::sqrt(o.ellipse.semi_axes.prod()) / off_axis};
}

}  // namespace

std::optional<RayMeeting> MeetSightRays(const std::vector<SightRay>& rays,
                                        const ObjectMapperOptions& options) {
  if (rays.size() < 2) return std::nullopt;
  std::vector<Eigen::Vector3d> directions;
  directions.reserve(rays.size());
  for (const SightRay& r : rays) directions.push_back(r.direction);
  if (LargestAngleDeg(directions) < options.gather_min_parallax_deg) return std::nullopt;
  // Least squares on the perpendicular offsets; then again with each
  // weighted by its outline's size at the first depth (angular offsets in
  // units of the outline's size).
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  for (int pass = 0; pass < 2; ++pass) {
    Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
    Eigen::Vector3d b = Eigen::Vector3d::Zero();
    for (const SightRay& r : rays) {
      double weight = 1.0;
      if (pass == 1) {
        const double depth = (point - r.origin).dot(r.direction);
        if (!(depth > 0.0)) return std::nullopt;
        weight = 1.0 / std::pow(std::max(r.size * depth, 1e-6), 2);
      }
      const Eigen::Matrix3d p =
          weight * (Eigen::Matrix3d::Identity() - r.direction * r.direction.transpose());
      a += p;
      b += p * r.origin;
    }
    Eigen::LDLT<Eigen::Matrix3d> ldlt(a);
    if (ldlt.info() != Eigen::Success) return std::nullopt;
    point = ldlt.solve(b);
    if (!point.allFinite()) return std::nullopt;
  }
  double min_size = std::numeric_limits<double>::infinity();
  double max_size = 0.0;
  double offsets = 0.0;
  for (const SightRay& r : rays) {
    const Eigen::Vector3d to_point = point - r.origin;
    const double depth = to_point.dot(r.direction);
    if (!(depth > 0.5)) return std::nullopt;
    if (options.max_range_m > 0.0 && to_point.norm() > options.max_range_m) return std::nullopt;
    const double offset = (to_point - depth * r.direction).norm() / depth / r.size;
    if (!(offset <= options.gather_max_offset)) return std::nullopt;
    offsets += offset;
    min_size = std::min(min_size, r.size * depth);
    max_size = std::max(max_size, r.size * depth);
  }
  if (!(max_size <= options.gather_max_size_ratio * min_size)) return std::nullopt;
  return RayMeeting{point, offsets / static_cast<double>(rays.size())};
}

ObjectMapper::ObjectMapper(const ObjectMapperOptions& options) : options_(options) {
  options_.Check();
}

const ObjectLandmark* ObjectMapper::FindObject(ObjectId id) const {
  const auto it = objects_.find(id);
  return it == objects_.end() ? nullptr : &it->second;
}

std::optional<Ellipse2d> ObjectMapper::PredictEllipse(const ObjectLandmark& object,
                                                      const ObjectObservation& observation) const {
  if (!object.initialized) return std::nullopt;
  std::optional<Ellipse2d> outline = ProjectEllipsoid(object.ellipsoid, observation.plane);
  if (outline && IsBoxLike(object) && observation.ellipse.angle == 0.0) {
    const std::optional<Ellipse2d> box = ProjectBoxExtent(object.ellipsoid, observation.plane);
    if (!box) return std::nullopt;
    // The extent between the ellipsoid's outline and the box's, as the
    // refinement models it (box_silhouette_weight).
    const Gaussian2d gaussian = EllipseToGaussian(*outline);
    const Eigen::Vector2d extent(std::sqrt(gaussian.covariance(0, 0)),
                                 std::sqrt(gaussian.covariance(1, 1)));
    const double w = options_.box_silhouette_weight;
    Ellipse2d predicted;
    predicted.center = gaussian.mean + w * (box->center - gaussian.mean);
    for (int k = 0; k < 2; ++k) {
      predicted.semi_axes[k] = std::pow(extent[k], 1.0 - w) * std::pow(box->semi_axes[k], w);
    }
    predicted.angle = 0.0;
    return predicted;
  }
  return outline;
}

namespace {

constexpr double kGroundCell = 4.0;  // metres, cells of the ground point grid

int64_t GroundCellKey(int64_t x, int64_t y, int64_t z) {
  // 21 bits per axis: +-4000 km at 4 m cells.
  constexpr int64_t kMask = (int64_t{1} << 21) - 1;
  return ((x & kMask) << 42) | ((y & kMask) << 21) | (z & kMask);
}

int64_t GroundCellIndex(double value) {
  return static_cast<int64_t>(std::floor(value / kGroundCell));
}

}  // namespace

void ObjectMapper::SetGroundPoints(std::vector<Eigen::Vector3d> points_world) {
  ground_points_.clear();
  ground_grid_.clear();
  for (const Eigen::Vector3d& p : points_world) {
    if (!p.allFinite()) continue;
    ground_grid_[GroundCellKey(GroundCellIndex(p.x()), GroundCellIndex(p.y()),
                               GroundCellIndex(p.z()))]
        .push_back(ground_points_.size());
    ground_points_.push_back(p);
  }
}

void ObjectMapper::SetBodyHeight(double body_height_m) {
  if (!(body_height_m > 0.0) || !std::isfinite(body_height_m)) {
    ThrowInputError("body height", "must be finite and > 0");
  }
  body_height_m_ = body_height_m;
}

const Rigid3d* ObjectMapper::NearestKeyframe(const ObjectLandmark& object) const {
  const Rigid3d* nearest = nullptr;
  if (object.initialized) {
    double best = std::numeric_limits<double>::infinity();
    for (const auto& [id, pose] : keyframe_poses_) {
      const double d = (pose.translation - object.ellipsoid.center).squaredNorm();
      if (d < best) {
        best = d;
        nearest = &pose;
      }
    }
  } else if (!object.observations.empty()) {
    const auto it = keyframe_poses_.find(object.observations.front().keyframe_id);
    if (it != keyframe_poses_.end()) nearest = &it->second;
  }
  return nearest;
}

double ObjectMapper::BodyHeight() const {
  return options_.body_height_m > 0.0 ? options_.body_height_m : body_height_m_;
}

std::optional<GroundPlane> ObjectMapper::GroundFor(const ObjectLandmark& object) const {
  return GroundFor(object, NearestKeyframe(object));
}

std::optional<GroundPlane> ObjectMapper::GroundFor(const ObjectLandmark& object,
                                                   const Rigid3d* nearest) const {
  const double height = BodyHeight();
  if (!options_.ground_support || !(height > 0.0) || nearest == nullptr) return std::nullopt;
  if (options_.ground_labels.count(object.label) == 0) return std::nullopt;
  if (object.initialized && options_.ground_max_distance_m > 0.0) {
    double closest = std::numeric_limits<double>::infinity();
    for (const ObjectObservation& o : object.observations) {
      const Eigen::Vector3d camera = CameraCentre(o.plane);
      closest = std::min(closest, (camera - object.ellipsoid.center).norm());
    }
    if (closest > options_.ground_max_distance_m) return std::nullopt;
  }
  const Eigen::Vector3d up = nearest->rotation * options_.BodyUp();
  GroundPlane ground = GroundPlane::Through(nearest->translation - height * up, up);
  if (!object.initialized || ground_points_.empty()) return ground;
  // The local ground around the footprint.
  const Ellipsoid& e = object.ellipsoid;
  const Eigen::Matrix3d r = e.rotation.toRotationMatrix();
  double footprint = 0.0;  // largest horizontal extent
  for (int k = 0; k < 3; ++k) {
    footprint = std::max(footprint, e.semi_axes[k] * (r.col(k) - r.col(k).dot(up) * up).norm());
  }
  const double reach = footprint + options_.local_ground_margin_m;
  // Candidates: the grid cells of the cube around the centre that holds the
  // footprint's ring and the ground below the object.
  const double half = reach + e.semi_axes.maxCoeff() + options_.local_ground_max_step_m;
  std::vector<double> heights;
  const int64_t x0 = GroundCellIndex(e.center.x() - half),
                x1 = GroundCellIndex(e.center.x() + half);
  const int64_t y0 = GroundCellIndex(e.center.y() - half),
                y1 = GroundCellIndex(e.center.y() + half);
  const int64_t z0 = GroundCellIndex(e.center.z() - half),
                z1 = GroundCellIndex(e.center.z() + half);
  std::vector<size_t> candidates;
  for (int64_t x = x0; x <= x1; ++x) {
    for (int64_t y = y0; y <= y1; ++y) {
      for (int64_t z = z0; z <= z1; ++z) {
        const auto cell = ground_grid_.find(GroundCellKey(x, y, z));
        if (cell != ground_grid_.end()) {
          candidates.insert(candidates.end(), cell->second.begin(), cell->second.end());
        }
      }
    }
  }
  for (const size_t index : candidates) {
    const Eigen::Vector3d& p = ground_points_[index];
    const Eigen::Vector3d d = p - e.center;
    const double along = d.dot(up);
    if ((d - along * up).squaredNorm() > reach * reach) continue;
    const double h = ground.Height(p);
    if (std::abs(h) > options_.local_ground_max_step_m) continue;
    // Outside the (10% enlarged) ellipsoid: not the object's own points.
    const Eigen::Vector3d local = r.transpose() * d;
    if (local.cwiseQuotient(1.1 * e.semi_axes).squaredNorm() <= 1.0) continue;
    heights.push_back(h);
  }
  if (static_cast<int>(heights.size()) < options_.local_ground_min_points) return ground;
  std::nth_element(heights.begin(), heights.begin() + heights.size() / 2, heights.end());
  ground.offset -= heights[heights.size() / 2];
  return ground;
}

EllipsoidRefineOptions ObjectMapper::RefineOptionsFor(const ObjectLandmark& object) const {
  EllipsoidRefineOptions refine = options_.refine;
  // (An O(keyframes) scan, on every estimation: only when something uses it.)
  const Rigid3d* nearest =
      options_.ground_support || options_.use_aspect_priors ? NearestKeyframe(object) : nullptr;
  if (!refine.ground) refine.ground = GroundFor(object, nearest);
  const auto prior = options_.size_priors.find(object.label);
  // The up of a body frame is trusted once the ground was found beneath it
  // (a body height given or estimated along body_up): a rig whose body
  // frame is not z-up (KITTI's cam0, z forward) gets no aspect prior.
  if (options_.use_aspect_priors && BodyHeight() > 0.0 && nearest != nullptr &&
      prior != options_.size_priors.end() && !refine.up) {
    refine.up = nearest->rotation * options_.BodyUp();
    refine.shape_prior_log_aspect = prior->second.log_aspect;
    refine.shape_prior_log_horizontal_aspect = prior->second.log_horizontal_aspect;
  }
  if (!options_.use_size_priors) return refine;
  if (prior != options_.size_priors.end() && refine.size_prior_m == 0.0) {
    refine.size_prior_m = prior->second.semi_axis_m;
    refine.size_prior_log_sigma = prior->second.log_sigma;
  }
  return refine;
}

bool ObjectMapper::IsBoxLike(const ObjectLandmark& object) const {
  return options_.box_passes > 0 && options_.box_labels.count(object.label) != 0;
}

std::vector<ObjectObservation> ObjectMapper::CorrectedObservations(
    const ObjectLandmark& object, const std::vector<const ObjectObservation*>& observations,
    const Ellipsoid& ellipsoid, bool box_like, bool widen_cut_sides) const {
  std::vector<ObjectObservation> corrected;
  corrected.reserve(observations.size());
  ObjectLandmark probe;
  probe.initialized = true;
  probe.label = object.label;
  probe.ellipsoid = ellipsoid;
  for (const ObjectObservation* o : observations) {
    ObjectObservation c = *o;
    if (widen_cut_sides && o->cut_sides != 0) {
      if (const std::optional<Ellipse2d> predicted = PredictEllipse(probe, *o)) {
        c = WidenCutSides(*o, *predicted);
      }
    }
    if (!box_like) {
      corrected.push_back(std::move(c));
    } else if (std::optional<ObjectObservation> b =
                   BoxToEllipsoidObservation(c, ellipsoid, options_.box_silhouette_weight)) {
      corrected.push_back(std::move(*b));
    }
  }
  return corrected;
}

void ObjectMapper::RefineBoxSilhouette(ObjectLandmark* object,
                                       const std::vector<const ObjectObservation*>& observations,
                                       const std::optional<Eigen::Vector3d>& centroid,
                                       int max_iterations, bool widen_cut_sides) {
  const bool box_like = IsBoxLike(*object);
  const bool cut = widen_cut_sides && options_.occlusion_passes > 0 &&
                   std::any_of(observations.begin(), observations.end(),
                               [](const ObjectObservation* o) { return o->cut_sides != 0; });
  if (!box_like && !cut) return;
  Ellipsoid ellipsoid = object->ellipsoid;
  // Options for the object as it is now (its ground follows the estimate).
  EllipsoidRefineOptions refine = RefineOptionsFor(*object);
  refine.max_iterations = max_iterations;
  EllipsoidRefineSummary summary;
  // Fixed point: the correction depends on the estimate (its orientation
  // relative to each view, what of it the occluders hide), the estimate on
  // the corrected outlines.
  const int passes = std::max(box_like ? options_.box_passes : 0, cut ? options_.occlusion_passes : 0);
  for (int pass = 0; pass < passes; ++pass) {
    const std::vector<ObjectObservation> corrected =
        CorrectedObservations(*object, observations, ellipsoid, box_like, cut);
    if (corrected.size() < 3) return;
    std::vector<const ObjectObservation*> pointers;
    pointers.reserve(corrected.size());
    for (const ObjectObservation& c : corrected) pointers.push_back(&c);
    summary = RefineEllipsoid(pointers, centroid, refine, &ellipsoid);
    if (summary.residuals == 0) return;
  }
  object->ellipsoid = ellipsoid;
  StoreFit(summary, object);
}

double ObjectMapper::Score(const ObjectLandmark& object,
                           const ObjectObservation& observation) const {
  return Score(object, observation, options_.association.score);
}

double ObjectMapper::Score(const ObjectLandmark& object, const ObjectObservation& observation,
                           AssociationScore score) const {
  const std::optional<Ellipse2d> predicted = PredictEllipse(object, observation);
  if (!predicted) return 0.0;
  // C grows with the observed ellipse for large (near) objects, so that the
  // Wasserstein factor judges a near object's error relative to its size as
  // it does a far one's.
  const double scale = std::max(options_.association.wasserstein_scale,
                                options_.association.relative_wasserstein_scale *
                                    std::sqrt(observation.ellipse.semi_axes.prod()));
  // 96-gons: IoU within about 1e-3, plenty for a score, and 7x cheaper to
  // clip than the 256-gons of the accurate EllipseIoU.
  constexpr int kScoreVertices = 96;
  switch (score) {
    case AssociationScore::kWeighted: {
      // The Wasserstein factor bounds the score: skip the clipping when it
      // alone rules the pair out.
      const double w2 = Wasserstein2Squared(EllipseToGaussian(*predicted), observation.gaussian);
      const double factor = std::exp(-std::sqrt(w2) / scale);
      if (factor < 1e-4) return 0.0;
      return factor * EllipseIoU(*predicted, observation.ellipse, kScoreVertices);
    }
    case AssociationScore::kIoU:
      return EllipseIoU(*predicted, observation.ellipse, kScoreVertices);
    case AssociationScore::kWasserstein: {
      const double w2 = Wasserstein2Squared(EllipseToGaussian(*predicted), observation.gaussian);
      return std::exp(-std::sqrt(w2) / scale);
    }
  }
  return 0.0;
}

double ObjectMapper::GroupScore(const ObjectLandmark& object,
                                const std::vector<ObjectObservation>& observations,
                                const Group& group) const {
  double sum = 0.0;
  for (const size_t member : group.members) sum += Score(object, observations[member]);
  return sum / static_cast<double>(std::max<size_t>(1, group.members.size()));
}

ObjectId ObjectMapper::NewObject() {
  const ObjectId id = next_id_++;
  ObjectLandmark& object = objects_[id];
  object.id = id;
  return id;
}

void ObjectMapper::UpdateLabel(ObjectLandmark* object) const {
  double total = 0.0;
  double best = -1.0;
  for (const auto& [label, votes] : object->label_votes) {
    total += votes;
    if (votes > best) {
      best = votes;
      object->label = label;
    }
  }
  object->label_score = total > 0.0 ? best / total : 0.0;
}

void ObjectMapper::AddObservation(ObjectLandmark* object, ObjectObservation observation) {
  if (object->observations.empty()) {
    object->first_seen_ns = observation.timestamp_ns;
    object->first_keyframe = observation.keyframe_id;
  }
  object->first_seen_ns = std::min(object->first_seen_ns, observation.timestamp_ns);
  object->last_seen_ns = std::max(object->last_seen_ns, observation.timestamp_ns);
  object->last_keyframe = std::max(object->last_keyframe, observation.keyframe_id);
  object->label_votes[observation.label] += std::max(observation.score, 1e-3);
  for (size_t k = 0; k < observation.point_ids.size(); ++k) {
    object->points[observation.point_ids[k]] = observation.point_positions[k];
  }
  if (observation.track_id) {
    track_memory_[{observation.camera, *observation.track_id}] = {object->id,
                                                                  observation.timestamp_ns};
  }
  object->observations.push_back(std::move(observation));
  object->centre_covariance.reset();  // until the next Optimize()
  UpdateLabel(object);
}

FusedEmbedding ObjectMapper::ObjectEmbedding(const ObjectLandmark& object) const {
  std::vector<const std::vector<float>*> vectors;
  std::vector<double> weights;
  vectors.reserve(object.observations.size());
  weights.reserve(object.observations.size());
  for (const ObjectObservation& o : object.observations) {
    vectors.push_back(o.embedding.get());
    weights.push_back(o.score);
  }
  return FuseEmbeddings(vectors, weights, options_.embedding);
}

KeyframeObjectsReport ObjectMapper::AddKeyframe(
    int64_t keyframe_id, int64_t timestamp_ns, const Rigid3d& world_from_body, const Rig& rig,
    const std::vector<CameraPerception>& detections_per_camera, const PointsInDetections* points) {
  const AssociationOptions& association = options_.association;
  keyframe_poses_[keyframe_id] = world_from_body;
  ++keyframe_count_;
  KeyframeObjectsReport report;

  // 1. Observations.
  std::vector<ObjectObservation> observations;
  for (size_t c = 0; c < detections_per_camera.size(); ++c) {
    const CameraPerception& perception = detections_per_camera[c];
    const int camera = perception.camera_index >= 0 ? perception.camera_index : static_cast<int>(c);
    if (camera < 0 || camera >= static_cast<int>(rig.size())) {
      ThrowInputError("perception camera " + std::to_string(camera),
                      "no such camera in the rig (" + std::to_string(rig.size()) + " cameras)");
    }
    const RigCamera& rig_camera = rig.camera(static_cast<size_t>(camera));
    // Occlusion is judged on image rows and columns when the camera is
    // upright (its y axis within 30 degrees of the body's down).
    const Eigen::Vector3d up_in_camera =
        rig_camera.body_from_cam.rotation.conjugate() * options_.BodyUp();
    const bool upright = -up_in_camera.y() > std::cos(30.0 * 3.14159265358979323846 / 180.0);
    for (size_t k = 0; k < perception.detections.size(); ++k) {
      const Detection& detection = perception.detections[k];
      DetectionAssociation entry;
      entry.camera = camera;
      entry.detection = static_cast<int>(k);
      report.detections.push_back(entry);
      if (detection.score < association.min_detection_score) continue;
      std::optional<ObjectObservation> observation =
          MakeObservation(detection, *rig_camera.model, world_from_body, rig_camera.body_from_cam,
                          options_.observation, options_.BodyUp());
      if (!observation) continue;
      if (upright && options_.occlusion_passes > 0) {
        observation->cut_sides =
            CutSides(perception.detections, k, association.min_detection_score);
      }
      observation->keyframe_id = keyframe_id;
      observation->timestamp_ns = timestamp_ns;
      observation->camera = camera;
      observation->detection = static_cast<int>(k);
      if (std::vector<float> embedding = DetectionEmbedding(detection, options_.embedding);
          !embedding.empty()) {
        const int dimension = static_cast<int>(embedding.size());
        if (embedding_dimension_ == 0) embedding_dimension_ = dimension;
        if (dimension == embedding_dimension_) {
          observation->embedding = std::make_shared<const std::vector<float>>(std::move(embedding));
        } else if (embedding_mismatches_++ == 0) {
          spdlog::warn(
              "objects: keyframe {} camera {} detection {}: a {}-d embedding where the earlier "
              "ones are {}-d; such embeddings are left out",
              keyframe_id, camera, k, dimension, embedding_dimension_);
        }
      }
      if (points != nullptr && c < points->size() && k < (*points)[c].size()) {
        const DetectionPoints& inside = (*points)[c][k];
        const size_t count = std::min(inside.ids.size(), inside.positions.size());
        observation->point_ids.assign(inside.ids.begin(), inside.ids.begin() + count);
        observation->point_positions.assign(inside.positions.begin(),
                                            inside.positions.begin() + count);
      }
      observations.push_back(std::move(*observation));
    }
  }
  auto report_index = [&](const ObjectObservation& o) -> DetectionAssociation& {
    for (DetectionAssociation& d : report.detections) {
      if (d.camera == o.camera && d.detection == o.detection) return d;
    }
    return report.detections.front();  // unreachable: every observation has an entry
  };

  // 2. Groups: one per view group, singletons without one.
  std::vector<Group> groups;
  {
    std::map<int64_t, size_t> by_view_group;
    for (size_t i = 0; i < observations.size(); ++i) {
      const ObjectObservation& o = observations[i];
      if (o.view_group) {
        const auto [it, inserted] = by_view_group.emplace(*o.view_group, groups.size());
        if (inserted) groups.emplace_back();
        groups[it->second].members.push_back(i);
      } else {
        groups.emplace_back();
        groups.back().members.push_back(i);
      }
    }
    for (Group& group : groups) {
      double best = -1.0;
      for (const size_t m : group.members) {
        if (observations[m].score > best) {
          best = observations[m].score;
          group.label = observations[m].label;
        }
      }
    }
  }

  // 3. Temporal memory: the object each group's tracker links lead to.
  // Links to objects without an ellipsoid yet cannot be checked and are
  // kept (two groups following links to one such object: the larger keeps
  // it); the others are checked in step 4.
  const int64_t horizon_ns = static_cast<int64_t>(association.memory_horizon_s * 1e9);
  std::map<ObjectId, size_t> claimed;  // object -> group
  std::vector<ObjectId> linked(groups.size(), kNoObject);
  for (size_t g = 0; g < groups.size(); ++g) {
    Group& group = groups[g];
    std::map<ObjectId, int> votes;
    for (const size_t m : group.members) {
      const ObjectObservation& o = observations[m];
      if (!o.track_id) continue;
      const auto it = track_memory_.find({o.camera, *o.track_id});
      if (it == track_memory_.end()) continue;
      if (timestamp_ns - it->second.second > horizon_ns) continue;
      if (objects_.count(it->second.first) == 0) continue;
      ++votes[it->second.first];
    }
    ObjectId candidate = kNoObject;
    int best_votes = 0;
    for (const auto& [id, count] : votes) {
      if (count > best_votes || (count == best_votes && objects_.at(id).last_seen_ns >
                                                            objects_.at(candidate).last_seen_ns)) {
        best_votes = count;
        candidate = id;
      }
    }
    if (candidate == kNoObject) continue;
    if (objects_.at(candidate).initialized) {
      linked[g] = candidate;
      continue;
    }
    const auto previous = claimed.find(candidate);
    if (previous != claimed.end()) {
      Group& other = groups[previous->second];
      if (group.members.size() <= other.members.size()) continue;
      other.object = kNoObject;
      other.stage = AssociationStage::kIgnored;
    }
    group.object = candidate;
    group.stage = AssociationStage::kMemory;
    claimed[candidate] = g;
  }

  // 4. Geometric check, one assignment over every group not yet placed and
  // every nearby object with an ellipsoid: a group may stay on the object
  // its tracker link leads to (when it scores at least accept_score there;
  // worth its score plus link_bonus), move to another (at least
  // assign_score, or relink_score in an exchange with a group linked to
  // that object), or start an object. So a link is broken when the group is
  // explained clearly better elsewhere (two tracks that swapped their ids
  // at an occlusion both move back), not only when it fails outright.
  std::vector<size_t> open_groups;
  for (size_t g = 0; g < groups.size(); ++g) {
    if (groups[g].object == kNoObject) open_groups.push_back(g);
  }
  // Columns: the initialized objects within reach, and the objects the
  // open groups' links lead to (reachable beyond it by their own links only).
  std::vector<ObjectId> candidates;
  std::set<ObjectId> in_reach;
  for (const auto& [id, object] : objects_) {
    if (!object.initialized || claimed.count(id) != 0) continue;
    if ((object.ellipsoid.center - world_from_body.translation).norm() >
        association.max_candidate_distance_m) {
      continue;
    }
    candidates.push_back(id);
    in_reach.insert(id);
  }
  std::map<ObjectId, std::vector<int>> linking_rows;  // object -> rows whose link leads there
  for (size_t i = 0; i < open_groups.size(); ++i) {
    const ObjectId link = linked[open_groups[i]];
    if (link == kNoObject) continue;
    if (linking_rows.count(link) == 0 && in_reach.count(link) == 0) candidates.push_back(link);
    linking_rows[link].push_back(static_cast<int>(i));
  }
  if (!open_groups.empty() && !candidates.empty()) {
    const int rows = static_cast<int>(open_groups.size());
    const int cols = static_cast<int>(candidates.size());
    Eigen::MatrixXd score = Eigen::MatrixXd::Zero(rows, cols);  // the groups' scores
    // What the assignment maximizes; 0 = not allowed (so a pair scoring
    // exactly 0 is never made, whatever the thresholds).
    Eigen::MatrixXd value = Eigen::MatrixXd::Zero(rows, cols);
    std::vector<std::pair<int, int>> exchanges;  // pairs allowed only as an exchange
    for (int i = 0; i < rows; ++i) {
      const size_t g = open_groups[static_cast<size_t>(i)];
      const Group& group = groups[g];
      for (int j = 0; j < cols; ++j) {
        const ObjectLandmark& object = objects_.at(candidates[static_cast<size_t>(j)]);
        if (object.id == linked[g]) {
          // The tracker's link is followed whatever the label vote says.
          const double s = GroupScore(object, observations, group);
          score(i, j) = s;
          if (s >= association.accept_score) value(i, j) = s + association.link_bonus;
          continue;
        }
        if (in_reach.count(object.id) == 0) continue;
        double factor = 1.0;
        if (object.label != group.label) {
          factor = association.cross_label_factor;
          if (factor <= 0.0) continue;
        }
        const double s = factor * GroupScore(object, observations, group);
        score(i, j) = s;
        if (s >= association.assign_score) {
          value(i, j) = s;
        } else if (s >= association.relink_score && linked[g] != kNoObject &&
                   linking_rows.count(object.id) != 0) {
          // Taking the object another group's link leads to, while this
          // group's link leads elsewhere: allowed lower when it is the
          // exchange that undoes a swap of their track ids (checked below).
          value(i, j) = s;
          exchanges.emplace_back(i, j);
        }
      }
    }
    // An exchange pair stands only when a group linked to that object takes
    // this group's linked object in turn; the others are dropped and the
    // assignment solved again (each round drops at least one pair).
    std::vector<int> assignment;
    for (;;) {
      assignment = MaximizeAssignment(value, std::numeric_limits<double>::min());
      bool dropped = false;
      for (const auto& [i, j] : exchanges) {
        // A dropped pair (value 0) is never assigned, so it is not seen again.
        if (assignment[static_cast<size_t>(i)] != j) continue;
        const ObjectId own_link = linked[open_groups[static_cast<size_t>(i)]];
        bool mutual = false;
        for (const int h : linking_rows.at(candidates[static_cast<size_t>(j)])) {
          const int taken = assignment[static_cast<size_t>(h)];
          mutual |= taken >= 0 && candidates[static_cast<size_t>(taken)] == own_link;
        }
        if (!mutual) {
          value(i, j) = 0.0;
          dropped = true;
        }
      }
      if (!dropped) break;
    }
    for (int i = 0; i < rows; ++i) {
      const size_t g = open_groups[static_cast<size_t>(i)];
      Group& group = groups[g];
      const int j = assignment[static_cast<size_t>(i)];
      const bool followed = j >= 0 && candidates[static_cast<size_t>(j)] == linked[g];
      if (linked[g] != kNoObject && !followed) {
        group.rejected_link = true;
        ++report.rejected_links;
      }
      if (j < 0) continue;
      group.object = candidates[static_cast<size_t>(j)];
      group.stage = followed ? AssociationStage::kMemory : AssociationStage::kGeometric;
      group.score = score(i, j);
      claimed[group.object] = g;
      if (!followed) ++report.reassigned;
    }
  }

  // 5. New objects for what is left; then record everything.
  std::set<ObjectId> touched;
  for (Group& group : groups) {
    if (group.object == kNoObject) {
      group.object = NewObject();
      group.stage = AssociationStage::kNewObject;
      ++report.new_objects;
    }
    ObjectLandmark& object = objects_.at(group.object);
    for (const size_t m : group.members) {
      DetectionAssociation& entry = report_index(observations[m]);
      entry.object = group.object;
      entry.stage = group.stage;
      entry.score = group.score;
      entry.rejected_link = group.rejected_link;
      AddObservation(&object, std::move(observations[m]));
    }
    touched.insert(group.object);
  }
  std::vector<ObjectLandmark*> estimated;
  estimated.reserve(touched.size());
  for (const ObjectId id : touched) estimated.push_back(&objects_.at(id));
  EstimateAll(estimated, /*force=*/false, /*widen_cut_sides=*/false);
  Prune(false);
  return report;
}

void ObjectMapper::Estimate(ObjectLandmark* object, bool force, bool widen_cut_sides) {
  std::vector<const ObjectObservation*> usable;
  std::set<std::pair<int64_t, int>> views;
  std::set<int64_t> keyframes;
  for (const ObjectObservation& o : object->observations) {
    if (o.truncated || o.outlier) continue;
    usable.push_back(&o);
    keyframes.insert(o.keyframe_id);
    views.insert({o.keyframe_id, o.camera});
  }
  const int count = static_cast<int>(usable.size());
  // The consistent map points, only once a refinement is due (they cost a
  // projection per point and observation).
  std::vector<Eigen::Vector3d> positions;
  std::optional<Eigen::Vector3d> centroid;
  auto gather_points = [&]() {
    if (object->points.empty()) return;
    positions = ConsistentPositions(*object, usable);
    centroid = Centroid(positions, static_cast<size_t>(options_.init.min_points));
  };
  if (!object->initialized) {
    if (count < options_.min_init_observations) return;
    object->centre_covariance.reset();
    if (static_cast<int>(keyframes.size()) < options_.min_init_keyframes &&
        static_cast<int>(views.size()) < options_.min_init_keyframes + 1) {
      return;
    }
    gather_points();
    // Every initializer competes; the one whose projections fit best after
    // a short refinement wins and is refined fully.
    const std::vector<const ObjectObservation*> subset =
        SpreadSubset(usable, options_.max_refine_observations);
    std::vector<Ellipsoid> starts;
    if (auto e = InitializeEllipsoidFromConics(SpreadSubset(usable, 12), options_.init)) {
      starts.push_back(*e);
    }
    if (auto e = InitializeEllipsoidFromRays(subset, options_.init)) starts.push_back(*e);
    if (auto e = InitializeEllipsoidFromPoints(positions, options_.init)) starts.push_back(*e);
    if (const std::optional<GroundPlane> ground = GroundFor(*object)) {
      if (auto e = InitializeEllipsoidOnGround(subset, *ground, options_.init)) {
        starts.push_back(*e);
      }
    }
    if (starts.empty()) return;
    const EllipsoidRefineOptions full = RefineOptionsFor(*object);
    EllipsoidRefineOptions quick = full;
    quick.max_iterations = std::min(quick.max_iterations, options_.incremental_iterations);
    // The start that fits best (lowest relative RMS) after its refinement.
    std::optional<EllipsoidRefineSummary> best_fit;
    Ellipsoid best;
    for (Ellipsoid start : starts) {
      const EllipsoidRefineSummary summary =
          RefineEllipsoid(subset, centroid, starts.size() > 1 ? quick : full, &start);
      if (summary.residuals == 0) continue;
      const double best_rms =
          best_fit ? best_fit->relative_rms : std::numeric_limits<double>::infinity();
      if (summary.relative_rms < best_rms) {
        best_fit = summary;
        best = start;
      }
    }
    if (!best_fit) return;
    if (starts.size() > 1) {
      const EllipsoidRefineSummary summary = RefineEllipsoid(subset, centroid, full, &best);
      if (summary.residuals > 0) best_fit = summary;
    }
    object->ellipsoid = best;
    StoreFit(*best_fit, object);
    object->initialized = true;
    object->observations_at_refine = count;
    RefineBoxSilhouette(object, subset, centroid, options_.incremental_iterations, false);
    return;
  }
  const int grown = count - object->observations_at_refine;
  const bool due = count < options_.refine_always_below ||
                   grown >= std::max(options_.refine_interval, object->observations_at_refine / 4);
  if (!force && (!due || grown == 0)) return;
  object->centre_covariance.reset();
  gather_points();
  Ellipsoid ellipsoid = object->ellipsoid;
  EllipsoidRefineOptions refine = RefineOptionsFor(*object);
  if (!force) {
    refine.max_iterations = std::min(refine.max_iterations, options_.incremental_iterations);
  }
  const std::vector<const ObjectObservation*> subset =
      SpreadSubset(usable, (force ? 2 : 1) * options_.max_refine_observations);
  const EllipsoidRefineSummary summary = RefineEllipsoid(subset, centroid, refine, &ellipsoid);
  if (summary.residuals == 0) return;
  object->ellipsoid = ellipsoid;
  StoreFit(summary, object);
  object->observations_at_refine = count;
  RefineBoxSilhouette(object, subset, centroid, refine.max_iterations, widen_cut_sides);
}

void ObjectMapper::UpdateKeyframePoses(const std::map<int64_t, Rigid3d>& world_from_body) {
  for (const auto& [keyframe, pose] : world_from_body) {
    const auto it = keyframe_poses_.find(keyframe);
    if (it != keyframe_poses_.end()) it->second = pose;
  }
  const std::map<int64_t, Rigid3d>& poses = keyframe_poses_;
  auto move_planes = [&](ObjectLandmark& object) {
    for (ObjectObservation& o : object.observations) {
      const auto it = poses.find(o.keyframe_id);
      if (it == poses.end()) continue;
      o.plane.plane_from_world = o.plane_from_body * it->second.Inverse();
    }
  };
  for (auto& [id, object] : objects_) {
    object.centre_covariance.reset();  // until the next Optimize()
    move_planes(object);
  }
  for (ObjectLandmark& fragment : fragments_) move_planes(fragment);
}

void ObjectMapper::UpdatePointPositions(const std::map<int64_t, Eigen::Vector3d>& positions) {
  auto move_points = [&](ObjectLandmark& object) {
    for (auto& [point, position] : object.points) {
      const auto it = positions.find(point);
      if (it != positions.end()) position = it->second;
    }
  };
  for (auto& [id, object] : objects_) {
    object.centre_covariance.reset();  // until the next Optimize()
    move_points(object);
  }
  for (ObjectLandmark& fragment : fragments_) move_points(fragment);
}

void ObjectMapper::EstimateAll(const std::vector<ObjectLandmark*>& objects, bool force,
                               bool widen_cut_sides) {
  // Each estimation reads the shared state (poses, ground) and writes only
  // its own object.
  ParallelFor(objects.size(), static_cast<size_t>(WorkerCount(options_.threads)),
              [&](size_t i) { Estimate(objects[i], force, widen_cut_sides); });
}

OptimizeReport ObjectMapper::Optimize() {
  OptimizeReport report;
  GatherFragments(&report);
  std::vector<ObjectLandmark*> all;
  all.reserve(objects_.size());
  for (auto& [id, object] : objects_) {
    // Every outline counts until the outlier pass below judges it again.
    for (ObjectObservation& o : object.observations) o.outlier = false;
    all.push_back(&object);
  }
  EstimateAll(all, /*force=*/true, /*widen_cut_sides=*/false);
  // An estimate that is degenerate from all its observations (an axis over
  // max_semi_axis_m, a needle, a fit off by max_relative_median) is
  // removed before the merging: it explains any outline along its rays, so
  // it took well-fitted neighbours in (four far trees of the default drive
  // in one blob, itself pruned at the end).
  std::vector<ObjectId> degenerate;
  for (const auto& [id, object] : objects_) {
    if (IsDegenerate(object, /*by_median=*/true)) degenerate.push_back(id);
  }
  for (const ObjectId id : degenerate) RemoveObject(id);
  report.degenerate_removed = static_cast<int>(degenerate.size());
  report.merges = static_cast<int>(MergeDuplicates().size());
  // The occluded outlines' cut sides widened in a last refinement, after the
  // merging: the association and the merging see the outlines as they are.
  if (options_.occlusion_passes > 0) {
    std::vector<ObjectLandmark*> cut;
    for (auto& [id, object] : objects_) {
      if (std::any_of(object.observations.begin(), object.observations.end(),
                      [](const ObjectObservation& o) { return o.cut_sides != 0; })) {
        cut.push_back(&object);
      }
    }
    EstimateAll(cut, /*force=*/true, /*widen_cut_sides=*/true);
  }
  // The outlines the final estimates explain far worse than their objects'
  // others set aside (all unmarked since the start), and those objects
  // estimated again. (The merging erased some of `all`.)
  if (options_.outlier_factor > 0.0) {
    std::vector<ObjectLandmark*> all_objects;
    for (auto& [id, object] : objects_) all_objects.push_back(&object);
    std::vector<char> changed(all_objects.size(), 0);
    ParallelFor(all_objects.size(), static_cast<size_t>(WorkerCount(options_.threads)),
                [&](size_t i) { changed[i] = MarkOutliers(all_objects[i]) ? 1 : 0; });
    std::vector<ObjectLandmark*> marked;
    for (size_t i = 0; i < all_objects.size(); ++i) {
      if (changed[i] != 0) marked.push_back(all_objects[i]);
    }
    EstimateAll(marked, /*force=*/true, /*widen_cut_sides=*/options_.occlusion_passes > 0);
  }
  Prune(/*final=*/false, /*by_median=*/true);
  // Each object's centre covariance at its final estimate (each reads the
  // shared state and writes only its own object).
  std::vector<ObjectLandmark*> estimated;
  for (auto& [id, object] : objects_) {
    if (object.initialized) estimated.push_back(&object);
  }
  ParallelFor(estimated.size(), static_cast<size_t>(WorkerCount(options_.threads)),
              [&](size_t i) { ComputeCentreCovariance(estimated[i]); });
  return report;
}

std::vector<Eigen::Vector3d> ObjectMapper::ConsistentPositions(
    const ObjectLandmark& object, const std::vector<const ObjectObservation*>& usable) const {
  return ConsistentPoints(object, SpreadSubset(usable, 20), options_.point_min_views,
                          options_.point_min_inside_share);
}

void ObjectMapper::ComputeCentreCovariance(ObjectLandmark* object) const {
  std::vector<const ObjectObservation*> usable;
  for (const ObjectObservation& o : object->observations) {
    if (!o.truncated && !o.outlier) usable.push_back(&o);
  }
  // The observations and the centre term of the final refinement.
  std::optional<Eigen::Vector3d> centroid;
  if (!object->points.empty()) {
    centroid = Centroid(ConsistentPositions(*object, usable),
                        static_cast<size_t>(options_.init.min_points));
  }
  // The outlines as the last refinement saw them: box silhouettes turned
  // into the ellipsoid's, and cut sides widened (Optimize's last pass
  // widens every object with cut observations), at the final estimate.
  const std::vector<const ObjectObservation*> subset =
      SpreadSubset(usable, 2 * options_.max_refine_observations);
  const bool box_like = IsBoxLike(*object);
  const bool cut = options_.occlusion_passes > 0 &&
                   std::any_of(subset.begin(), subset.end(),
                               [](const ObjectObservation* o) { return o->cut_sides != 0; });
  std::vector<ObjectObservation> corrected;
  std::vector<const ObjectObservation*> used = subset;
  if (box_like || cut) {
    corrected = CorrectedObservations(*object, subset, object->ellipsoid, box_like, cut);
    // (With fewer than 3 the passes are skipped: the raw outlines were fitted.)
    if (corrected.size() >= 3) {
      used.clear();
      for (const ObjectObservation& o : corrected) used.push_back(&o);
    }
  }
  object->centre_covariance =
      CentreCovariance(used, centroid, RefineOptionsFor(*object), object->ellipsoid);
}

bool ObjectMapper::IsDegenerate(const ObjectLandmark& object, bool by_median) const {
  if (!object.initialized) return false;
  const Eigen::Vector3d& axes = object.ellipsoid.semi_axes;
  if (!axes.allFinite() || !object.ellipsoid.center.allFinite()) return true;
  if (axes.maxCoeff() > options_.max_semi_axis_m) return true;
  if (axes.maxCoeff() > options_.max_axis_ratio * axes.minCoeff()) return true;
  return by_median ? object.relative_median > options_.max_relative_median
                   : object.relative_rms > options_.max_relative_rms;
}

bool ObjectMapper::MarkOutliers(ObjectLandmark* object) const {
  if (!object->initialized) return false;
  // Each usable outline's relative error. A box-like object's outlines are
  // judged as the box-silhouette passes turn them (an oblique box's
  // silhouette exceeds the ellipsoid's outline by 20-40%); one that cannot
  // be turned (a rotated outline fit) as it is, which is how the
  // refinement fits it. Cut sides are not widened: the outline of a part
  // seen through a gap is what this looks for (widened first, the seven
  // test sequences lost 0.005 of precision and visible recall).
  const bool box_like = IsBoxLike(*object);
  std::vector<std::pair<double, ObjectObservation*>> errors;
  for (ObjectObservation& o : object->observations) {
    if (o.truncated) continue;
    const std::vector<ObjectObservation> turned =
        box_like ? CorrectedObservations(*object, {&o}, object->ellipsoid, true, false)
                 : std::vector<ObjectObservation>();
    errors.emplace_back(
        RelativeWasserstein2(turned.empty() ? o : turned.front(), object->ellipsoid), &o);
  }
  if (static_cast<int>(errors.size()) < options_.outlier_min_observations) return false;
  std::vector<double> values;
  values.reserve(errors.size());
  for (const auto& [error, o] : errors) {
    values.push_back(std::isnan(error) ? std::numeric_limits<double>::infinity() : error);
  }
  const auto middle = values.begin() + static_cast<std::ptrdiff_t>(values.size() / 2);
  std::nth_element(values.begin(), middle, values.end());
  // Squared errors: the limits squared.
  const double limit = std::max(options_.outlier_factor * options_.outlier_factor * *middle,
                                options_.outlier_min_error * options_.outlier_min_error);
  size_t outliers = 0;
  for (const auto& [error, o] : errors) outliers += !(error <= limit);
  if (4 * outliers > errors.size()) return false;  // the estimate is at fault
  for (auto& [error, o] : errors) o->outlier = !(error <= limit);
  return outliers > 0;
}

double ObjectMapper::ParallaxSpanDeg(const ObjectLandmark& object) const {
  std::vector<const ObjectObservation*> all;
  all.reserve(object.observations.size());
  for (const ObjectObservation& o : object.observations) all.push_back(&o);
  std::vector<Eigen::Vector3d> rays;
  for (const ObjectObservation* o : SpreadSubset(all, 2 * options_.max_refine_observations)) {
    const Eigen::Vector3d camera = CameraCentre(o->plane);
    const Eigen::Vector3d ray = object.ellipsoid.center - camera;
    if (ray.norm() > 1e-9) rays.push_back(ray.normalized());
  }
  return LargestAngleDeg(rays);
}

void ObjectMapper::GatherFragments(OptimizeReport* report) {
  if (!options_.gather_fragments) {
    fragments_.clear();
    return;
  }
  std::vector<ObjectLandmark> stashed = std::move(fragments_);
  fragments_.clear();
  // The pieces: stashed fragments and under-observed live objects.
  struct Piece {
    ObjectLandmark* object = nullptr;
    bool live = false;
    std::vector<SightRay> rays;  // of its usable outlines
  };
  std::vector<Piece> pieces;
  auto add = [&](ObjectLandmark* object, bool live) {
    Piece piece{object, live, {}};
    for (const ObjectObservation& o : object->observations) {
      if (GivesSightRay(o)) piece.rays.push_back(SightRayOf(o));
    }
    if (!piece.rays.empty()) pieces.push_back(std::move(piece));
  };
  for (ObjectLandmark& f : stashed) add(&f, false);
  for (auto& [id, object] : objects_) {
    if (object.observation_count() < options_.min_observations) add(&object, true);
  }
  report->fragments = static_cast<int>(pieces.size());
  // Agglomerative: each piece starts a cluster; the pair of same-label
  // clusters never seen in one image whose rays meet best (lowest mean
  // offset) merges, until no pair meets. Single pieces rarely span the
  // parallax alone, so pairs far apart in time join first.
  struct Cluster {
    std::string label;
    std::vector<size_t> members;  // into pieces
    std::vector<SightRay> rays;
    std::set<std::pair<int64_t, int>> views;
    int version = 0;  // bumped on each merge: queued pairs with an older one are stale
    bool alive = true;
  };
  std::vector<Cluster> clusters;
  clusters.reserve(pieces.size());
  for (size_t p = 0; p < pieces.size(); ++p) {
    Cluster cluster;
    cluster.label = pieces[p].object->label;
    cluster.members = {p};
    cluster.rays = pieces[p].rays;
    for (const ObjectObservation& o : pieces[p].object->observations) {
      cluster.views.insert({o.keyframe_id, o.camera});
    }
    clusters.push_back(std::move(cluster));
  }
  struct Pair {
    double offset;
    size_t a, b;
    int version_a, version_b;
    bool operator>(const Pair& other) const { return offset > other.offset; }
  };
  std::priority_queue<Pair, std::vector<Pair>, std::greater<Pair>> queue;
  auto consider = [&](size_t a, size_t b) {
    const Cluster& ca = clusters[a];
    const Cluster& cb = clusters[b];
    if (ca.label != cb.label) return;
    for (const auto& v : cb.views) {
      if (ca.views.count(v) != 0) return;  // seen together in one image: two objects
    }
    std::vector<SightRay> rays = ca.rays;
    rays.insert(rays.end(), cb.rays.begin(), cb.rays.end());
    if (const auto meeting = MeetSightRays(rays, options_)) {
      queue.push({meeting->offset, a, b, ca.version, cb.version});
    }
  };
  // Rays meet within max_range_m of every camera (MeetSightRays), so two
  // clusters whose first cameras lie farther apart than twice that cannot
  // meet: a grid of that cell size on the first camera (kept when a
  // cluster grows) pairs neighbours only. No range: one cell.
  const double cell = options_.max_range_m > 0.0 ? 2.0 * options_.max_range_m : 0.0;
  auto cell_of = [&](const Cluster& c) -> std::array<int64_t, 3> {
    if (cell <= 0.0) return {0, 0, 0};
    const Eigen::Vector3d& o = c.rays.front().origin;
    return {static_cast<int64_t>(std::floor(o.x() / cell)),
            static_cast<int64_t>(std::floor(o.y() / cell)),
            static_cast<int64_t>(std::floor(o.z() / cell))};
  };
  std::map<std::array<int64_t, 3>, std::vector<size_t>> grid;
  for (size_t c = 0; c < clusters.size(); ++c) grid[cell_of(clusters[c])].push_back(c);
  auto neighbours = [&](size_t a, const auto& visit) {
    const std::array<int64_t, 3> key = cell_of(clusters[a]);
    const int64_t reach = cell > 0.0 ? 1 : 0;
    for (int64_t dx = -reach; dx <= reach; ++dx) {
      for (int64_t dy = -reach; dy <= reach; ++dy) {
        for (int64_t dz = -reach; dz <= reach; ++dz) {
          const auto it = grid.find({key[0] + dx, key[1] + dy, key[2] + dz});
          if (it == grid.end()) continue;
          for (const size_t b : it->second) {
            if (b != a && clusters[b].alive) visit(b);
          }
        }
      }
    }
  };
  for (size_t a = 0; a < clusters.size(); ++a) {
    neighbours(a, [&](size_t b) {
      if (a < b) consider(a, b);
    });
  }
  while (!queue.empty()) {
    const Pair pair = queue.top();
    queue.pop();
    Cluster& ca = clusters[pair.a];
    Cluster& cb = clusters[pair.b];
    if (!ca.alive || !cb.alive || ca.version != pair.version_a || cb.version != pair.version_b) {
      continue;
    }
    ca.members.insert(ca.members.end(), cb.members.begin(), cb.members.end());
    ca.rays.insert(ca.rays.end(), cb.rays.begin(), cb.rays.end());
    ca.views.insert(cb.views.begin(), cb.views.end());
    ++ca.version;
    cb.alive = false;
    neighbours(pair.a, [&](size_t c) { consider(std::min(c, pair.a), std::max(c, pair.a)); });
  }
  // Each cluster of several pieces with enough observations becomes an object.
  std::vector<ObjectId> gathered_live;
  for (const Cluster& cluster : clusters) {
    if (!cluster.alive || cluster.members.size() < 2) continue;
    int64_t count = 0;
    for (const size_t p : cluster.members) count += pieces[p].object->observation_count();
    if (count < std::max(options_.min_observations, options_.gather_min_observations)) continue;
    // Pieces of an object the map holds are left to the merging.
    const bool known = std::any_of(objects_.begin(), objects_.end(), [&](const auto& entry) {
      const ObjectLandmark& other = entry.second;
      return other.initialized && other.label == cluster.label && RaysPointAt(cluster.rays, other);
    });
    if (known) continue;
    ObjectLandmark& object = objects_.at(NewObject());
    ++report->gathered_objects;
    report->gathered_fragments += static_cast<int>(cluster.members.size());
    for (const size_t p : cluster.members) {
      ObjectLandmark* piece = pieces[p].object;
      for (ObjectObservation& o : piece->observations) AddObservation(&object, std::move(o));
      piece->observations.clear();
      for (const auto& [point, position] : piece->points) object.points[point] = position;
      if (pieces[p].live) gathered_live.push_back(piece->id);
    }
    std::sort(object.observations.begin(), object.observations.end(),
              [](const ObjectObservation& a, const ObjectObservation& b) {
                return a.timestamp_ns < b.timestamp_ns;
              });
  }
  for (const ObjectId id : gathered_live) RemoveObject(id);
  // The others wait for a later Optimize() (called mid-run, their rays may
  // meet later ones).
  for (ObjectLandmark& f : stashed) {
    if (!f.observations.empty()) fragments_.push_back(std::move(f));
  }
}

void ObjectMapper::RemoveObject(ObjectId id) {
  objects_.erase(id);
  for (auto it = track_memory_.begin(); it != track_memory_.end();) {
    it = it->second.first == id ? track_memory_.erase(it) : std::next(it);
  }
}

std::vector<ObjectId> ObjectMapper::Prune(bool final) { return Prune(final, final); }

std::vector<ObjectId> ObjectMapper::Prune(bool final, bool by_median) {
  std::vector<ObjectId> removed;
  // The newest keyframe id seen, to measure how long an object has been unseen.
  int64_t newest = -1;
  for (const auto& [id, pose] : keyframe_poses_) newest = std::max(newest, id);
  for (auto& [id, object] : objects_) {
    bool remove = false;
    if (IsDegenerate(object, by_median)) {
      if (final) {
        remove = true;
      } else if (options_.reset_degenerate) {
        object.initialized = false;
      }
    }
    if (!remove && object.observation_count() < options_.min_observations) {
      // Keyframe ids are ordered; count keyframes since the last sighting.
      const int64_t unseen = static_cast<int64_t>(
          std::distance(keyframe_poses_.upper_bound(object.last_keyframe), keyframe_poses_.end()));
      remove = final || unseen >= options_.prune_after_keyframes;
    }
    if (!remove && final && !object.initialized) remove = true;
    if (!remove && final && options_.min_parallax_span_deg > 0.0 &&
        ParallaxSpanDeg(object) < options_.min_parallax_span_deg) {
      remove = true;
    }
    if (!remove && final && options_.max_range_m > 0.0) {
      const Rigid3d* nearest = NearestKeyframe(object);
      remove = nearest != nullptr &&
               !((nearest->translation - object.ellipsoid.center).norm() <= options_.max_range_m);
    }
    if (remove) removed.push_back(id);
  }
  for (const ObjectId id : removed) {
    // Under-observed during the run: kept aside for GatherFragments().
    if (!final && options_.gather_fragments) fragments_.push_back(std::move(objects_.at(id)));
    // Bounded: a long drive keeps its newest fragments.
    if (fragments_.size() > 2 * kMaxFragments) {
      fragments_.erase(fragments_.begin(), fragments_.end() - kMaxFragments);
    }
    RemoveObject(id);
  }
  if (final) fragments_.clear();
  return removed;
}

void ObjectMapper::MergeInto(ObjectLandmark* kept, ObjectLandmark* merged) {
  for (ObjectObservation& o : merged->observations) {
    if (o.track_id) track_memory_[{o.camera, *o.track_id}] = {kept->id, o.timestamp_ns};
    AddObservation(kept, std::move(o));
  }
  merged->observations.clear();
  std::sort(kept->observations.begin(), kept->observations.end(),
            [](const ObjectObservation& a, const ObjectObservation& b) {
              return a.timestamp_ns < b.timestamp_ns;
            });
  for (auto& [point, position] : merged->points) kept->points[point] = position;
  kept->first_seen_ns = std::min(kept->first_seen_ns, merged->first_seen_ns);
  kept->first_keyframe = std::min(kept->first_keyframe, merged->first_keyframe);
}

bool ObjectMapper::RaysPointAt(const ObjectLandmark& piece, const ObjectLandmark& object) const {
  std::vector<SightRay> rays;
  rays.reserve(piece.observations.size());
  for (const ObjectObservation& o : piece.observations) rays.push_back(SightRayOf(o));
  return RaysPointAt(rays, object);
}

bool ObjectMapper::RaysPointAt(const std::vector<SightRay>& rays,
                               const ObjectLandmark& object) const {
  if (rays.empty()) return false;
  const Ellipsoid& e = object.ellipsoid;
  const double radius = std::cbrt(e.semi_axes.prod());
  const double reach = e.semi_axes.maxCoeff();
  int pointing = 0;
  for (const SightRay& r : rays) {
    const Eigen::Vector3d to_centre = e.center - r.origin;
    const double depth = to_centre.dot(r.direction);
    if (!(depth > 0.0)) continue;
    // The ray passes through the object ...
    if ((to_centre - depth * r.direction).norm() > reach + std::max(1.0, 0.05 * depth)) continue;
    // ... and the outline, at its depth, is no larger than the object (a
    // piece may see part of it).
    if (r.size * depth > options_.merge_ray_max_size_ratio * radius) continue;
    ++pointing;
  }
  return pointing >= static_cast<int>(std::ceil(0.8 * rays.size()));
}

double ObjectMapper::ExplainScore(const ObjectLandmark& explainer, const ObjectLandmark& explained,
                                  double threshold) const {
  std::vector<const ObjectObservation*> all;
  all.reserve(explained.observations.size());
  for (const ObjectObservation& o : explained.observations) all.push_back(&o);
  const std::vector<const ObjectObservation*> subset =
      SpreadSubset(all, options_.merge_score_observations);
  if (subset.empty()) return 0.0;
  // Most pairs are far apart: one observation in the middle tells.
  // Merging judges by the weighted score whatever the association's score
  // (options.association.score): comparing scores varies the association
  // alone.
  constexpr AssociationScore kMergeScore = AssociationScore::kWeighted;
  const double first = Score(explainer, *subset[subset.size() / 2], kMergeScore);
  if (first < 0.25 * threshold) return first;
  double sum = 0.0;
  for (const ObjectObservation* o : subset) sum += Score(explainer, *o, kMergeScore);
  return sum / static_cast<double>(subset.size());
}

std::optional<ObjectMapper::MergeCandidate> ObjectMapper::FindMergeCandidate(
    const ObjectLandmark& a, const ObjectLandmark& b,
    const std::set<std::pair<int64_t, int>>& a_views) const {
  // Seen together in one image: two objects, however close.
  for (const ObjectObservation& o : b.observations) {
    if (a_views.count({o.keyframe_id, o.camera}) != 0) return std::nullopt;
  }
  const double threshold = options_.merge_score;
  const double a_explains_b = ExplainScore(a, b, threshold);
  const double b_explains_a = ExplainScore(b, a, threshold);
  MergeCandidate candidate;
  candidate.merit = std::max(a_explains_b, b_explains_a);
  // Either the ellipsoids overlap, or one's centre lies well inside the
  // other (a piece of a split object often overlaps little with the whole,
  // but sits in it): the one with more observations is kept.
  const Ellipsoid& ea = a.ellipsoid;
  const Ellipsoid& eb = b.ellipsoid;
  const double distance = (ea.center - eb.center).norm();
  if (distance < options_.merge_centre_factor *
                     std::max(ea.semi_axes.minCoeff(), eb.semi_axes.minCoeff()) ||
      EllipsoidIoU(ea, eb, 4000) >= options_.merge_iou) {
    candidate.rule = MergeCandidate::Rule::kOverlap;
    candidate.a_keeps = a.observation_count() >= b.observation_count();
    return candidate;
  }
  // ... or a small piece's outlines look at the other object
  // (merge_ray_max_observations): the other is kept.
  const bool a_bigger = a.observation_count() >= b.observation_count();
  const ObjectLandmark& big = a_bigger ? a : b;
  const ObjectLandmark& small = a_bigger ? b : a;
  if (options_.merge_ray_max_observations > 0 &&
      small.observation_count() <= options_.merge_ray_max_observations &&
      small.observation_count() * 3 <= big.observation_count() && RaysPointAt(small, big)) {
    candidate.rule = MergeCandidate::Rule::kRays;
    candidate.a_keeps = a_bigger;
    return candidate;
  }
  // ... or one explains the other's outlines: the explainer is kept (the
  // better placed one).
  if (threshold <= 0.0 || candidate.merit < threshold) return std::nullopt;
  candidate.rule = MergeCandidate::Rule::kExplain;
  candidate.a_keeps = a_explains_b >= b_explains_a;
  // An explainer seen at most a third as often as the object it explains,
  // which in turn explains none of its outlines, is another object along
  // the same rays (a far one whose depth ran off explains any outline in
  // its direction), not a piece of it: the whole explains a piece's
  // outlines.
  const ObjectLandmark& keeper = candidate.a_keeps ? a : b;
  const ObjectLandmark& other = candidate.a_keeps ? b : a;
  if (3 * keeper.observation_count() <= other.observation_count() &&
      (candidate.a_keeps ? b_explains_a : a_explains_b) < options_.merge_min_reverse_score) {
    return std::nullopt;
  }
  return candidate;
}

std::vector<std::pair<ObjectId, ObjectId>> ObjectMapper::MergeDuplicates() {
  std::vector<std::pair<ObjectId, ObjectId>> merges;
  // Every pair that one of the rules (overlap or nesting, rays, explained
  // outlines) would merge is a candidate; the best-explained candidate
  // merges first, one at a time, so a piece that two neighbours could take
  // (a tree between two trees, a revisited object beside a look-alike)
  // joins the one explaining it better. A pair is tested again only once
  // either object has changed (the key holds both observation counts).
  using PairKey = std::tuple<ObjectId, ObjectId, int64_t, int64_t>;
  std::set<PairKey> distinct;
  std::map<PairKey, MergeCandidate> candidates;
  // Each object's (keyframe, camera) views, until it changes.
  std::map<ObjectId, std::set<std::pair<int64_t, int>>> object_views;
  const auto views_of = [&](const ObjectLandmark& object) -> const auto& {
    auto [found, added] = object_views.try_emplace(object.id);
    if (added) {
      for (const ObjectObservation& o : object.observations) {
        found->second.insert({o.keyframe_id, o.camera});
      }
    }
    return found->second;
  };
  const auto key_of = [](const ObjectLandmark& a, const ObjectLandmark& b) {
    return PairKey(a.id, b.id, a.observation_count(), b.observation_count());
  };
  while (true) {
    // The pairs not tested in their current state, tested in parallel
    // (each reads both objects and the shared state only).
    struct Open {
      const ObjectLandmark* a;
      const ObjectLandmark* b;
      const std::set<std::pair<int64_t, int>>* a_views;
      std::optional<MergeCandidate> candidate;
    };
    std::vector<Open> open;
    for (auto a = objects_.begin(); a != objects_.end(); ++a) {
      if (!a->second.initialized) continue;
      for (auto b = std::next(a); b != objects_.end(); ++b) {
        if (!b->second.initialized || a->second.label != b->second.label) continue;
        const PairKey key = key_of(a->second, b->second);
        if (distinct.count(key) != 0 || candidates.count(key) != 0) continue;
        open.push_back({&a->second, &b->second, &views_of(a->second), std::nullopt});
      }
    }
    ParallelFor(open.size(), static_cast<size_t>(WorkerCount(options_.threads)), [&](size_t i) {
      open[i].candidate = FindMergeCandidate(*open[i].a, *open[i].b, *open[i].a_views);
    });
    for (const Open& pair : open) {
      const PairKey key = key_of(*pair.a, *pair.b);
      if (pair.candidate) {
        candidates.emplace(key, *pair.candidate);
      } else {
        distinct.insert(key);
      }
    }
    // The best candidate whose objects are as they were when it was
    // tested (in key order: the first of equal merits); the others are stale.
    ObjectLandmark* kept = nullptr;
    ObjectLandmark* merged = nullptr;
    MergeCandidate best;
    best.merit = -1.0;
    for (auto it = candidates.begin(); it != candidates.end();) {
      const auto& [a_id, b_id, a_count, b_count] = it->first;
      const auto a = objects_.find(a_id);
      const auto b = objects_.find(b_id);
      if (a == objects_.end() || b == objects_.end() || a->second.observation_count() != a_count ||
          b->second.observation_count() != b_count) {
        it = candidates.erase(it);
        continue;
      }
      if (it->second.merit > best.merit) {
        best = it->second;
        kept = best.a_keeps ? &a->second : &b->second;
        merged = best.a_keeps ? &b->second : &a->second;
      }
      ++it;
    }
    if (merged == nullptr) break;
    const ObjectId merged_id = merged->id;
    spdlog::debug("objects: {} merged into {} ({}, explain score {:.3f})", merged_id, kept->id,
                  best.rule == MergeCandidate::Rule::kOverlap ? "overlap"
                  : best.rule == MergeCandidate::Rule::kRays  ? "rays"
                                                              : "explained",
                  best.merit);
    MergeInto(kept, merged);
    Estimate(kept, /*force=*/true);
    merges.emplace_back(kept->id, merged_id);
    object_views.erase(kept->id);
    object_views.erase(merged_id);
    objects_.erase(merged_id);
  }
  return merges;
}

}  // namespace mcoo::objects
