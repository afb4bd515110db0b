#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "graph/geometry/rigid3.h"
#include "slam/camera/camera_model.h"
#include "slam/objects/ellipse.h"
#include "slam/objects/ellipsoid.h"
#include "slam/sequence/perception.h"

namespace mcoo::objects {

using ObjectId = int64_t;
constexpr ObjectId kNoObject = -1;

// One detection turned into a measurement of an object: its outline's
// ellipse on the local normalized plane of that (camera, keyframe).
// ObjectObservation::cut_sides bits: the extent's -x, +x, -y (top), +y (bottom) sides.
constexpr uint8_t kCutLeft = 1, kCutRight = 2, kCutTop = 4, kCutBottom = 8;

struct ObjectObservation {
  int64_t keyframe_id = -1;
  int64_t timestamp_ns = 0;
  int camera = -1;     // rig camera index
  int detection = -1;  // index in that camera's detection list
  std::string label;
  double score = 0.0;
  std::optional<int64_t> track_id;
  std::optional<int64_t> view_group;
  LocalPlane plane;         // where `ellipse` lives; moves with the keyframe pose
  Rigid3d plane_from_body;  // fixed part of the plane: re-derive `plane` after pose updates
  Ellipse2d ellipse;        // fitted to the back-projected outline
  Gaussian2d gaussian;      // its Gaussian form
  // The outline touched the image border (or left the lens's valid region):
  // the fit extrapolates, so estimation ignores it; association still uses it.
  bool truncated = false;
  // Sides of the outline's extent cut by a detection in front (its box
  // overlaps that edge and reaches lower in the image: nearer on the
  // ground), as kCut* bits on the plane's axes: the object may continue
  // behind the occluder, so there the outline bounds its extent from inside
  // only (ObjectMapper widens those sides to the prediction when it is
  // larger).
  uint8_t cut_sides = 0;
  // The final estimate explains this outline far worse than the object's
  // others (ObjectMapperOptions::outlier_factor): estimation ignores it,
  // association and the label still use it.
  bool outlier = false;
  double fit_inlier_ratio = 0.0;
  std::vector<int64_t> point_ids;                // map points inside the detection
  std::vector<Eigen::Vector3d> point_positions;  // their world positions (same order)
  // The detection's open-vocabulary embedding, unit length (see
  // DetectionEmbedding); null when it has none. Shared: observations are
  // copied during estimation and the vector never changes.
  std::shared_ptr<const std::vector<float>> embedding;
};

// Which ellipse stands for a detection's outline on its local plane.
enum class EllipseModel {
  // The axis-aligned ellipse inscribed in the outline's extent on the plane:
  // the ground-truth convention (the ellipsoid inscribed in the object's
  // box) for upright objects, and stable for silhouettes that are no
  // ellipse (a tree's crown on its trunk, a lamp's pole and arm).
  kExtent,
  // The ellipse of the filled outline's area moments (mean, 4 x covariance).
  kMoments,
  // A robust (RANSAC) ellipse fit to the outline points.
  kOutlineFit,
};
std::string EllipseModelName(EllipseModel model);  // "extent", "moments", "outline_fit"
std::optional<EllipseModel> ParseEllipseModel(const std::string& name);

struct ObservationOptions {
  EllipseModel ellipse_model = EllipseModel::kExtent;
  // Given the body's up (MakeObservation's body_up), orient each local
  // plane so that its y axis is the body's down there (PlaneFromCamRotation):
  // the extent of an upright object is then taken along its own height and
  // width, not along the camera's x and y, which off the image centre of a
  // fisheye run across it.
  bool upright_plane = true;
  int contour_samples = 72;  // outline points after uniform resampling along the polygon
  // Outline points move this far outward (along the outline's normal)
  // before back-projection: contours traced on a mask (cv::findContours,
  // SAM2 polygons) run through the centres of its boundary pixels, half a
  // pixel inside the silhouette. Left uncorrected, far objects (10-20 px)
  // look 5-10% smaller, and since the pixel shortfall does not shrink with
  // distance the looming is overestimated: their ellipsoids come out too
  // near and too small. 0 for outlines that already are the silhouette.
  double outline_offset_px = 0.5;
  double border_margin_px = 2.0;       // outline points this close to the image edge are dropped
  double max_dropped_fraction = 0.15;  // more dropped outline points than this = truncated
  // An outline spanning less than this share of its box's width or height
  // is one part of a mask in several (a thin pole between head and base, an
  // object cut in two by an occluder in front): the box, which holds every
  // part, is used instead. 0 keeps every outline.
  double min_box_coverage = 0.9;
  double min_plane_z = 0.1;     // bearings at or beyond ~84 deg off the plane axis are dropped
  double max_semi_axis = 2.5;   // larger fitted ellipses (plane units) are refused
  double min_semi_axis = 1e-3;  // smaller ones too
  // Outline points within this many pixels of the fitted ellipse are inliers
  // however small the detection (converted to plane units per detection).
  double inlier_distance_px = 1.5;
  EllipseFitOptions fit;

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

// Builds the observation of `detection` seen by `camera` at world_from_cam:
// resamples its outline (the contour, else the mask's outer contour, else
// the ellipse inscribed in the box; the box too when the outline covers
// less than min_box_coverage of it), back-projects it with the inverse
// camera model, puts the bearings on the local plane through their mean
// direction (well-conditioned at any angle off the optical axis, beyond 90
// degrees included) and fits an ellipse robustly. nullopt when too little of
// the outline unprojects or no ellipse fits. `body_from_cam` defines the
// fixed part of the plane (see ObjectObservation::plane_from_body);
// `body_up` (the body frame's up) orients it when options.upright_plane
// (PlaneFromCamRotation), else the plane keeps the camera's x.
std::optional<ObjectObservation> MakeObservation(
    const Detection& detection, const CameraModel& camera, const Rigid3d& world_from_body,
    const Rigid3d& body_from_cam, const ObservationOptions& options = {},
    const std::optional<Eigen::Vector3d>& body_up = {});

// The camera centre of the plane's (camera, keyframe), in the world.
Eigen::Vector3d CameraCentre(const LocalPlane& plane);
// The unit world direction of the ray through the observation's ellipse centre.
Eigen::Vector3d CentreRay(const ObjectObservation& observation);

// Points uniformly spaced along a closed polygon's perimeter.
std::vector<Eigen::Vector2d> ResamplePolygon(const Polygon2d& polygon, int count);

// The smaller of the shares of the box's width and height that the
// outline's extent (through pixel centres, so one pixel is added) spans, at
// most 1; 1 for an empty box.
double OutlineBoxCoverage(const Polygon2d& outline, const std::array<double, 4>& bbox);

}  // namespace mcoo::objects
