#include "slam/pipeline/slam_options.h"

#include <array>
#include <charconv>
#include <cmath>
#include <fstream>
#include <functional>
#include <optional>
#include <set>
#include <sstream>
#include <variant>
#include <vector>

#include <yaml-cpp/yaml.h>

#include "graph/util/error.h"

namespace mcoo {
namespace {

void RequireRange(double value, double low, double high, const char* field) {
  if (!(std::isfinite(value) && value >= low && value <= high)) {
    std::ostringstream rule;
    rule << "must be in [" << low << ", " << high << "]";
    ThrowInputError(field, rule.str());
  }
}

// One configurable field: its dotted key and where it lives.
using LabelSet = std::set<std::string>;
using FieldPointer =
    std::variant<int*, double*, bool*, RobustLoss*, objects::AssociationScore*,
                 objects::EllipseModel*, LabelSet*, std::optional<Eigen::Vector3d>*>;
struct Field {
  std::string key;
  FieldPointer pointer;
};

// The table behind ReadSlamConfig and SlamConfigToYaml: one line per option,
// so reading and writing cannot drift apart.
std::vector<Field> Fields(SlamOptions* o) {
  TrackingOptions& t = o->tracking;
  KeyframeOptions& k = o->keyframes;
  MappingOptions& m = o->mapping;
  InitializationOptions& i = o->initialization;
  objects::ObjectMapperOptions& ob = o->objects;
  std::vector<Field> fields = {
      {"threads", &o->threads},
      {"threshold_pixel_deg", &o->threshold_pixel_deg},
      {"tracking.search_radius_px", &t.match.search_radius_px},
      {"tracking.wide_search_radius_px", &t.wide_search_radius_px},
      {"tracking.fine_search_radius_px", &t.fine_search_radius_px},
      {"tracking.max_descriptor_distance", &t.match.max_distance},
      {"tracking.max_ratio", &t.match.max_ratio},
      {"tracking.local_keyframes", &t.local_keyframes},
      {"tracking.min_inliers", &t.min_inliers},
      {"tracking.ransac.max_error_deg", &t.ransac.ransac_max_error_deg},
      {"tracking.ransac.max_iterations", &t.ransac.ransac_max_iterations},
      {"tracking.ransac.confidence", &t.ransac.ransac_confidence},
      {"tracking.refinement.loss", &t.refinement.loss},
      {"tracking.refinement.loss_scale_deg", &t.refinement.loss_scale_deg},
      {"tracking.refinement.max_error_deg", &t.refinement.max_error_deg},
      {"tracking.refinement.rounds", &t.refinement.rounds},
      {"tracking.refinement.max_iterations", &t.refinement.max_iterations},
      {"tracking.relocalization_keyframes", &t.relocalization_keyframes},
      {"tracking.relocalization_min_inliers", &t.relocalization_min_inliers},
      {"keyframes.max_distance_m", &k.max_distance_m},
      {"keyframes.max_rotation_deg", &k.max_rotation_deg},
      {"keyframes.max_frames", &k.max_frames},
      {"keyframes.min_tracked_ratio", &k.min_tracked_ratio},
      {"keyframes.min_frames", &k.min_frames},
      {"mapping.async", &m.async},
      {"mapping.max_queued_keyframes", &m.max_queued_keyframes},
      {"mapping.max_keyframes_without_ba", &m.max_keyframes_without_ba},
      {"mapping.triangulation.min_parallax_deg", &m.triangulation.min_parallax_deg},
      {"mapping.triangulation.max_error_deg", &m.triangulation.max_error_deg},
      {"mapping.max_descriptor_distance", &m.match.max_distance},
      {"mapping.max_ratio", &m.match.max_ratio},
      {"mapping.triangulation_keyframes", &m.triangulation_keyframes},
      {"mapping.intra_frame_triangulation", &m.intra_frame_triangulation},
      {"mapping.object_aided_matching", &m.object_aided_matching},
      {"mapping.fusion_radius_px", &m.fusion_radius_px},
      {"mapping.local_ba_keyframes", &m.local_ba_keyframes},
      {"mapping.bundle_adjustment.loss", &m.bundle_adjustment.loss},
      {"mapping.bundle_adjustment.loss_scale_deg", &m.bundle_adjustment.loss_scale_deg},
      {"mapping.bundle_adjustment.max_iterations", &m.bundle_adjustment.max_iterations},
      {"mapping.bundle_adjustment.bearing_sigma_deg", &m.bundle_adjustment.bearing_sigma_deg},
      {"mapping.bundle_adjustment.outlier_chi2", &m.bundle_adjustment.outlier_chi2},
      {"mapping.culling.min_found_ratio", &m.culling.min_found_ratio},
      {"mapping.culling.min_keyframes_since_creation", &m.culling.min_keyframes_since_creation},
      {"mapping.culling.min_observing_keyframes", &m.culling.min_observing_keyframes},
      {"initialization.min_stereo_points", &i.min_stereo_points},
      {"initialization.min_matches", &i.min_matches},
      {"initialization.min_parallax_deg", &i.min_parallax_deg},
      {"initialization.min_points", &i.min_points},
      {"initialization.homography_ratio", &i.homography_ratio},
      {"initialization.max_frames", &i.max_frames},
      {"objects.min_init_observations", &ob.min_init_observations},
      {"objects.min_init_keyframes", &ob.min_init_keyframes},
      {"objects.min_observations", &ob.min_observations},
      {"objects.prune_after_keyframes", &ob.prune_after_keyframes},
      {"objects.reset_degenerate", &ob.reset_degenerate},
      {"objects.max_semi_axis_m", &ob.max_semi_axis_m},
      {"objects.max_axis_ratio", &ob.max_axis_ratio},
      {"objects.point_min_views", &ob.point_min_views},
      {"objects.point_min_inside_share", &ob.point_min_inside_share},
      {"objects.min_parallax_span_deg", &ob.min_parallax_span_deg},
      {"objects.max_range_m", &ob.max_range_m},
      {"objects.refine_always_below", &ob.refine_always_below},
      {"objects.refine_interval", &ob.refine_interval},
      {"objects.max_refine_observations", &ob.max_refine_observations},
      {"objects.incremental_iterations", &ob.incremental_iterations},
      {"objects.max_relative_rms", &ob.max_relative_rms},
      {"objects.max_relative_median", &ob.max_relative_median},
      {"objects.merge_iou", &ob.merge_iou},
      {"objects.merge_centre_factor", &ob.merge_centre_factor},
      {"objects.merge_score", &ob.merge_score},
      {"objects.merge_score_observations", &ob.merge_score_observations},
      {"objects.merge_ray_max_observations", &ob.merge_ray_max_observations},
      {"objects.merge_ray_max_size_ratio", &ob.merge_ray_max_size_ratio},
      {"objects.merge_min_reverse_score", &ob.merge_min_reverse_score},
      {"objects.outlier_factor", &ob.outlier_factor},
      {"objects.outlier_min_error", &ob.outlier_min_error},
      {"objects.outlier_min_observations", &ob.outlier_min_observations},
      {"objects.gather_fragments", &ob.gather_fragments},
      {"objects.gather_min_observations", &ob.gather_min_observations},
      {"objects.gather_max_offset", &ob.gather_max_offset},
      {"objects.gather_max_size_ratio", &ob.gather_max_size_ratio},
      {"objects.gather_min_parallax_deg", &ob.gather_min_parallax_deg},
      {"objects.box_silhouette_weight", &ob.box_silhouette_weight},
      {"objects.box_passes", &ob.box_passes},
      {"objects.body_up", &ob.body_up},
      {"objects.use_size_priors", &ob.use_size_priors},
      {"objects.use_aspect_priors", &ob.use_aspect_priors},
      {"objects.refine.sigma", &ob.refine.sigma},
      {"objects.refine.relative_sigma", &ob.refine.relative_sigma},
      {"objects.refine.shape_prior_weight", &ob.refine.shape_prior_weight},
      {"objects.refine.max_iterations", &ob.refine.max_iterations},
      {"objects.refine.huber_scale", &ob.refine.huber_scale},
      {"objects.refine.min_semi_axis_m", &ob.refine.min_semi_axis_m},
      {"objects.refine.max_semi_axis_m", &ob.refine.max_semi_axis_m},
      {"objects.refine.centre_weight_per_observation", &ob.refine.centre_weight_per_observation},
      {"objects.refine.max_centre_weight", &ob.refine.max_centre_weight},
      {"objects.refine.size_prior_weight_per_observation",
       &ob.refine.size_prior_weight_per_observation},
      {"objects.refine.gravity_aligned", &ob.refine.gravity_aligned},
      {"objects.refine.ground_sigma_m", &ob.refine.ground_sigma_m},
      {"objects.refine.ground_weight_per_observation", &ob.refine.ground_weight_per_observation},
      {"objects.ground_support", &ob.ground_support},
      {"objects.body_height_m", &ob.body_height_m},
      {"objects.ground_max_distance_m", &ob.ground_max_distance_m},
      {"objects.occlusion_passes", &ob.occlusion_passes},
      {"objects.threads", &ob.threads},
      {"objects.local_ground_margin_m", &ob.local_ground_margin_m},
      {"objects.local_ground_max_step_m", &ob.local_ground_max_step_m},
      {"objects.local_ground_min_points", &ob.local_ground_min_points},
      {"objects.ground_labels", &ob.ground_labels},
      {"objects.box_labels", &ob.box_labels},
      {"objects.observation.min_box_coverage", &ob.observation.min_box_coverage},
      {"objects.observation.upright_plane", &ob.observation.upright_plane},
      {"objects.observation.outline_offset_px", &ob.observation.outline_offset_px},
      {"objects.observation.ellipse_model", &ob.observation.ellipse_model},
      {"objects.observation.contour_samples", &ob.observation.contour_samples},
      {"objects.observation.border_margin_px", &ob.observation.border_margin_px},
      {"objects.observation.max_dropped_fraction", &ob.observation.max_dropped_fraction},
      {"objects.observation.inlier_distance_px", &ob.observation.inlier_distance_px},
      {"objects.observation.fit.ransac_iterations", &ob.observation.fit.ransac_iterations},
      {"objects.observation.fit.inlier_threshold", &ob.observation.fit.inlier_threshold},
      {"objects.observation.fit.min_inlier_ratio", &ob.observation.fit.min_inlier_ratio},
      {"objects.association.score", &ob.association.score},
      {"objects.association.wasserstein_scale", &ob.association.wasserstein_scale},
      {"objects.association.relative_wasserstein_scale",
       &ob.association.relative_wasserstein_scale},
      {"objects.association.accept_score", &ob.association.accept_score},
      {"objects.association.assign_score", &ob.association.assign_score},
      {"objects.association.link_bonus", &ob.association.link_bonus},
      {"objects.association.relink_score", &ob.association.relink_score},
      {"objects.association.cross_label_factor", &ob.association.cross_label_factor},
      {"objects.association.min_detection_score", &ob.association.min_detection_score},
      {"objects.association.max_candidate_distance_m", &ob.association.max_candidate_distance_m},
      {"objects.association.memory_horizon_s", &ob.association.memory_horizon_s},
      {"objects.embedding.outlier_sigmas", &ob.embedding.outlier_sigmas},
      {"objects.embedding.min_outlier_margin", &ob.embedding.min_outlier_margin},
      {"objects.embedding.iterations", &ob.embedding.iterations},
      {"objects.embedding.full_crop_weight", &ob.embedding.full_crop_weight},
      {"objects.embedding.masked_crop_weight", &ob.embedding.masked_crop_weight},
      {"objects.embedding.masked_no_bg_crop_weight", &ob.embedding.masked_no_bg_crop_weight},
  };
  for (const auto& [prefix, f] :
       {std::pair<std::string, FeatureExtractorOptions*>{"features.", &o->features},
        std::pair<std::string, FeatureExtractorOptions*>{"features_narrow_rig.",
                                                         &o->features_narrow_rig}}) {
    const std::vector<Field> feature_fields = {
        {prefix + "max_features", &f->max_features},
        {prefix + "grid_cols", &f->grid_cols},
        {prefix + "grid_rows", &f->grid_rows},
        {prefix + "candidates_factor", &f->candidates_factor},
        {prefix + "pyramid_levels", &f->pyramid_levels},
        {prefix + "scale_factor", &f->scale_factor},
        {prefix + "fast_threshold", &f->fast_threshold},
        {prefix + "min_fast_threshold", &f->min_fast_threshold},
        {prefix + "edge_threshold_px", &f->edge_threshold_px},
    };
    fields.insert(fields.begin() + (prefix == "features." ? 2 : 11), feature_fields.begin(),
                  feature_fields.end());
  }
  return fields;
}

void SetField(const Field& field, const YAML::Node& value, const std::string& source) {
  const auto fail = [&](const std::string& expected) {
    ThrowInputError(source + ": " + field.key, "expected " + expected + ", got '" +
                                                   (value.IsScalar() ? value.Scalar() : "a map") +
                                                   "'");
  };
  if (auto* labels = std::get_if<LabelSet*>(&field.pointer)) {
    if (!value.IsSequence()) fail("a list of labels");
    LabelSet parsed;
    for (const YAML::Node& item : value) {
      if (!item.IsScalar() || item.Scalar().empty()) fail("a list of labels");
      parsed.insert(item.Scalar());
    }
    **labels = std::move(parsed);
    return;
  }
  if (auto* vector = std::get_if<std::optional<Eigen::Vector3d>*>(&field.pointer)) {
    const auto fail_vector = [&] {
      ThrowInputError(source + ": " + field.key, "expected a list of three finite numbers");
    };
    if (value.IsNull()) {  // `body_up: null` / `~`: unset (the rig's)
      (*vector)->reset();
      return;
    }
    if (!value.IsSequence() || value.size() != 3) fail_vector();
    Eigen::Vector3d parsed;
    for (size_t k = 0; k < 3; ++k) {
      try {
        parsed[static_cast<Eigen::Index>(k)] = value[k].as<double>();
      } catch (const YAML::Exception&) {
        fail_vector();
      }
    }
    if (!parsed.allFinite()) fail_vector();
    **vector = parsed;
    return;
  }
  if (!value.IsScalar()) fail("a value");
  std::visit(
      [&](auto* pointer) {
        using T = std::remove_pointer_t<decltype(pointer)>;
        if constexpr (std::is_same_v<T, LabelSet> ||
                      std::is_same_v<T, std::optional<Eigen::Vector3d>>) {
          // (read above: a list, not a scalar)
        } else if constexpr (std::is_same_v<T, RobustLoss>) {
          const auto loss = ParseRobustLoss(value.Scalar());
          if (!loss) fail("none, huber or cauchy");
          *pointer = *loss;
        } else if constexpr (std::is_same_v<T, objects::AssociationScore>) {
          const auto score = objects::ParseAssociationScore(value.Scalar());
          if (!score) fail("weighted, iou or wasserstein");
          *pointer = *score;
        } else if constexpr (std::is_same_v<T, objects::EllipseModel>) {
          const auto model = objects::ParseEllipseModel(value.Scalar());
          if (!model) fail("extent, moments or outline_fit");
          *pointer = *model;
        } else {
          try {
            *pointer = value.as<T>();
          } catch (const YAML::Exception&) {
            fail(std::is_same_v<T, bool>  ? "true or false"
                 : std::is_same_v<T, int> ? "an integer"
                                          : "a number");
          }
          if constexpr (std::is_same_v<T, double>) {
            if (!std::isfinite(*pointer)) fail("a finite number");
          }
        }
      },
      field.pointer);
}

// The shortest text that reads back to the same double.
std::string ShortestDouble(double value) {
  std::array<char, 32> text{};
  const std::to_chars_result end = std::to_chars(text.data(), text.data() + text.size(), value);
  return std::string(text.data(), end.ptr);
}

void Walk(const YAML::Node& node, const std::string& prefix, const std::vector<Field>& fields,
          const std::string& source) {
  for (const auto& entry : node) {
    const std::string key = prefix + entry.first.as<std::string>();
    const Field* match = nullptr;
    for (const Field& field : fields) {
      if (field.key == key) match = &field;
    }
    // A map under an option's own key is a wrong value, not a section.
    if (match == nullptr && entry.second.IsMap()) {
      Walk(entry.second, key + ".", fields, source);
      continue;
    }
    if (match == nullptr) ThrowInputError(source + ": " + key, "unknown option");
    SetField(*match, entry.second, source);
  }
}

}  // namespace

FeatureExtractorOptions SlamFeatureDefaults() {
  FeatureExtractorOptions options;
  options.max_features = 800;
  options.pyramid_levels = 5;
  options.candidates_factor = 4;
  return options;
}

BundleAdjustmentOptions LocalBundleAdjustmentDefaults() {
  BundleAdjustmentOptions options;
  options.max_iterations = 5;
  options.function_tolerance = 1e-6;
  options.bearing_sigma_deg = 0.15;
  return options;
}

void TrackingOptions::Check() const {
  match.Check();
  RequireRange(wide_search_radius_px, match.search_radius_px, 500.0,
               "tracking.wide_search_radius_px (>= search_radius_px)");
  RequireRange(fine_search_radius_px, 0.5, 500.0, "tracking.fine_search_radius_px");
  RequireRange(local_keyframes, 1, 200, "tracking.local_keyframes");
  ransac.Check();
  refinement.Check();
  RequireRange(min_inliers, 6, 100000, "tracking.min_inliers");
  RequireRange(relocalization_keyframes, 1, 10000, "tracking.relocalization_keyframes");
  RequireRange(relocalization_min_inliers, 6, 100000, "tracking.relocalization_min_inliers");
}

void KeyframeOptions::Check() const {
  RequireRange(max_distance_m, 1e-3, 1e6, "keyframes.max_distance_m");
  RequireRange(max_rotation_deg, 0.1, 360.0, "keyframes.max_rotation_deg");
  RequireRange(max_frames, 1, 100000, "keyframes.max_frames");
  RequireRange(min_tracked_ratio, 0.0, 1.0, "keyframes.min_tracked_ratio");
  RequireRange(min_frames, 0, max_frames, "keyframes.min_frames (<= max_frames)");
}

void MappingOptions::Check() const {
  triangulation.Check();
  match.Check();
  RequireRange(triangulation_keyframes, 1, 100, "mapping.triangulation_keyframes");
  RequireRange(fusion_radius_px, 0.0, 100.0, "mapping.fusion_radius_px");
  RequireRange(local_ba_keyframes, 1, 200, "mapping.local_ba_keyframes");
  RequireRange(max_queued_keyframes, 1, 1000, "mapping.max_queued_keyframes");
  RequireRange(max_keyframes_without_ba, 1, 1000, "mapping.max_keyframes_without_ba");
  bundle_adjustment.Check();
  culling.Check();
}

void InitializationOptions::Check() const {
  RequireRange(min_stereo_points, 6, 100000, "initialization.min_stereo_points");
  RequireRange(min_matches, 8, 100000, "initialization.min_matches");
  RequireRange(min_parallax_deg, 0.0, 90.0, "initialization.min_parallax_deg");
  RequireRange(min_points, 6, 100000, "initialization.min_points");
  RequireRange(homography_ratio, 0.0, 1.0, "initialization.homography_ratio");
  RequireRange(max_frames, 1, 100000, "initialization.max_frames");
  relative_pose.Check();
}

void SlamOptions::Check() const {
  features.Check();
  features_narrow_rig.Check();
  tracking.Check();
  keyframes.Check();
  mapping.Check();
  initialization.Check();
  RequireRange(threads, 0, 256, "threads");
  RequireRange(threshold_pixel_deg, 0.0, 10.0, "threshold_pixel_deg");
  try {
    objects.Check();
  } catch (const InputError& error) {
    // Its fields are named within the object options.
    throw InputError("objects." + std::string(error.what()));
  }
}

SlamOptions ScaleAngularThresholds(const SlamOptions& options, double factor) {
  SlamOptions scaled = options;
  for (double* angle : {&scaled.tracking.ransac.ransac_max_error_deg,
                        &scaled.tracking.ransac.refinement.loss_scale_deg,
                        &scaled.tracking.ransac.refinement.max_error_deg,
                        &scaled.tracking.refinement.loss_scale_deg,
                        &scaled.tracking.refinement.max_error_deg,
                        &scaled.mapping.triangulation.max_error_deg,
                        &scaled.mapping.bundle_adjustment.loss_scale_deg,
                        &scaled.mapping.bundle_adjustment.bearing_sigma_deg,
                        &scaled.initialization.relative_pose.ransac_max_error_deg,
                        &scaled.initialization.relative_pose.loss_scale_deg,
                        &scaled.initialization.relative_pose.max_error_deg}) {
    *angle *= factor;
  }
  return scaled;
}

void ParseSlamConfig(const std::string& yaml, const std::string& source, SlamOptions* options) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml);
  } catch (const YAML::Exception& error) {
    ThrowInputError(source, std::string("malformed YAML: ") + error.what());
  }
  if (root.IsNull()) return;  // an empty file overrides nothing
  if (!root.IsMap()) ThrowInputError(source, "expected a map of options at the top level");
  SlamOptions updated = *options;
  Walk(root, "", Fields(&updated), source);
  try {
    updated.Check();
  } catch (const InputError& error) {
    ThrowInputError(source, error.what());
  }
  *options = updated;
}

void ReadSlamConfig(const std::filesystem::path& path, SlamOptions* options) {
  std::ifstream in(path);
  if (!in) ThrowInputError(path.string(), "cannot read the SLAM config file");
  std::ostringstream content;
  content << in.rdbuf();
  ParseSlamConfig(content.str(), path.string(), options);
}

std::string SlamConfigToYaml(const SlamOptions& options) {
  SlamOptions copy = options;
  std::ostringstream out;
  out << "# mcoo run: effective SLAM configuration\n";
  // The table lists keys grouped by their parents, so the nesting can be
  // written as it goes: open the maps a key needs beyond the common prefix.
  std::vector<std::string> open;
  for (const Field& field : Fields(&copy)) {
    // An unset optional (objects.body_up: the rig's) is left out.
    if (const auto* vector = std::get_if<std::optional<Eigen::Vector3d>*>(&field.pointer)) {
      if (!**vector) continue;
    }
    std::vector<std::string> parts;
    std::stringstream split(field.key);
    for (std::string part; std::getline(split, part, '.');) parts.push_back(part);
    size_t common = 0;
    while (common < open.size() && common + 1 < parts.size() && open[common] == parts[common]) {
      ++common;
    }
    open.resize(common);
    for (size_t p = common; p + 1 < parts.size(); ++p) {
      out << std::string(2 * p, ' ') << parts[p] << ":\n";
      open.push_back(parts[p]);
    }
    out << std::string(2 * (parts.size() - 1), ' ') << parts.back() << ": ";
    std::visit(
        [&](auto* pointer) {
          using T = std::remove_pointer_t<decltype(pointer)>;
          if constexpr (std::is_same_v<T, LabelSet>) {
            out << "[";
            for (auto it = pointer->begin(); it != pointer->end(); ++it) {
              out << (it == pointer->begin() ? "\"" : ", \"");
              for (const char c : *it) out << (c == '"' || c == '\\' ? "\\" : "") << c;
              out << '"';
            }
            out << "]";
          } else if constexpr (std::is_same_v<T, RobustLoss>) {
            out << RobustLossName(*pointer);
          } else if constexpr (std::is_same_v<T, objects::AssociationScore>) {
            out << objects::AssociationScoreName(*pointer);
          } else if constexpr (std::is_same_v<T, objects::EllipseModel>) {
            out << objects::EllipseModelName(*pointer);
          } else if constexpr (std::is_same_v<T, bool>) {
            out << (*pointer ? "true" : "false");
          } else if constexpr (std::is_same_v<T, double>) {
            out << ShortestDouble(*pointer);
          } else if constexpr (std::is_same_v<T, std::optional<Eigen::Vector3d>>) {
            const Eigen::Vector3d& v = **pointer;  // (unset ones are skipped above)
            out << "[" << ShortestDouble(v.x()) << ", " << ShortestDouble(v.y()) << ", "
                << ShortestDouble(v.z()) << "]";
          } else {
            out << *pointer;
          }
        },
        field.pointer);
    out << "\n";
  }
  return out.str();
}

}  // namespace mcoo
