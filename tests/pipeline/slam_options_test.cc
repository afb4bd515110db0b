#include "slam/pipeline/slam_options.h"

#include <set>
#include <string>

#include <gtest/gtest.h>

#include "graph/util/error.h"
#include "slam/pipeline/slam_system.h"
#include "slam/rig/rig_presets.h"
#include "test_util.h"

namespace mcoo {
namespace {

using ::mcoo::testing::TempDir;
using ::mcoo::testing::WriteFile;

TEST(SlamOptions, DefaultsAreValid) { EXPECT_NO_THROW(SlamOptions().Check()); }

TEST(SlamOptions, YamlOverridesOnlyTheNamedFields) {
  SlamOptions options;
  ParseSlamConfig(
      "features: {max_features: 640}\n"
      "mapping:\n"
      "  async: false\n"
      "  bundle_adjustment: {max_iterations: 7, loss: cauchy}\n"
      "keyframes: {max_distance_m: 2.5}\n",
      "slam.yaml", &options);
  EXPECT_EQ(options.features.max_features, 640);
  EXPECT_FALSE(options.mapping.async);
  EXPECT_EQ(options.mapping.bundle_adjustment.max_iterations, 7);
  EXPECT_EQ(options.mapping.bundle_adjustment.loss, RobustLoss::kCauchy);
  EXPECT_DOUBLE_EQ(options.keyframes.max_distance_m, 2.5);
  ParseSlamConfig(
      "objects:\n"
      "  use_size_priors: true\n"
      "  use_aspect_priors: false\n"
      "  min_parallax_span_deg: 10\n"
      "  max_relative_rms: 4\n"
      "  max_relative_median: 2.5\n"
      "  refine: {shape_prior_weight: 0.25}\n"
      "  association: {assign_score: 0.4, score: wasserstein, link_bonus: 0.2, relink_score: "
      "0.15}\n"
      "  embedding: {outlier_sigmas: 2.5, masked_crop_weight: 1}\n",
      "objects.yaml", &options);
  EXPECT_DOUBLE_EQ(options.objects.embedding.outlier_sigmas, 2.5);
  EXPECT_DOUBLE_EQ(options.objects.embedding.masked_crop_weight, 1.0);
  EXPECT_TRUE(options.objects.use_size_priors);
  EXPECT_FALSE(options.objects.use_aspect_priors);
  EXPECT_DOUBLE_EQ(options.objects.min_parallax_span_deg, 10.0);
  EXPECT_DOUBLE_EQ(options.objects.max_relative_rms, 4.0);
  EXPECT_DOUBLE_EQ(options.objects.max_relative_median, 2.5);
  EXPECT_DOUBLE_EQ(options.objects.refine.shape_prior_weight, 0.25);
  EXPECT_DOUBLE_EQ(options.objects.association.assign_score, 0.4);
  EXPECT_DOUBLE_EQ(options.objects.association.link_bonus, 0.2);
  EXPECT_DOUBLE_EQ(options.objects.association.relink_score, 0.15);
  EXPECT_EQ(options.objects.association.score, objects::AssociationScore::kWasserstein);
  ParseSlamConfig(
      "objects: {ground_labels: [car, street lamp], body_height_m: 1.2,"
      " observation: {min_box_coverage: 0.5, upright_plane: false}, merge_ray_max_observations: 6,"
      " threads: 1, body_up: [0, -1, 0], refine_always_below: 4, refine_interval: 3,"
      " max_refine_observations: 36, incremental_iterations: 8, merge_min_reverse_score: 0.01,"
      " refine: {max_iterations: 20, sigma: 0.02, relative_sigma: 0.2},"
      " min_init_keyframes: 3, prune_after_keyframes: 12, reset_degenerate: false,"
      " max_semi_axis_m: 10, max_axis_ratio: 50, point_min_views: 2, point_min_inside_share: 0.7,"
      " merge_centre_factor: 2, merge_score_observations: 8, box_passes: 1,"
      " gather_fragments: false, gather_min_observations: 7, gather_max_offset: 0.4,"
      " gather_max_size_ratio: 3, gather_min_parallax_deg: 8,"
      " association: {cross_label_factor: 0.5, min_detection_score: 0.3,"
      " max_candidate_distance_m: 60, memory_horizon_s: 30}}\n",
      "ground.yaml", &options);
  EXPECT_EQ(options.objects.min_init_keyframes, 3);
  EXPECT_EQ(options.objects.prune_after_keyframes, 12);
  EXPECT_FALSE(options.objects.reset_degenerate);
  EXPECT_DOUBLE_EQ(options.objects.max_semi_axis_m, 10.0);
  EXPECT_DOUBLE_EQ(options.objects.max_axis_ratio, 50.0);
  EXPECT_EQ(options.objects.point_min_views, 2);
  EXPECT_DOUBLE_EQ(options.objects.point_min_inside_share, 0.7);
  EXPECT_DOUBLE_EQ(options.objects.merge_centre_factor, 2.0);
  EXPECT_EQ(options.objects.merge_score_observations, 8);
  EXPECT_EQ(options.objects.box_passes, 1);
  EXPECT_FALSE(options.objects.gather_fragments);
  EXPECT_EQ(options.objects.gather_min_observations, 7);
  EXPECT_DOUBLE_EQ(options.objects.gather_max_offset, 0.4);
  EXPECT_DOUBLE_EQ(options.objects.gather_max_size_ratio, 3.0);
  EXPECT_DOUBLE_EQ(options.objects.gather_min_parallax_deg, 8.0);
  EXPECT_DOUBLE_EQ(options.objects.association.cross_label_factor, 0.5);
  EXPECT_DOUBLE_EQ(options.objects.association.min_detection_score, 0.3);
  EXPECT_DOUBLE_EQ(options.objects.association.max_candidate_distance_m, 60.0);
  EXPECT_DOUBLE_EQ(options.objects.association.memory_horizon_s, 30.0);
  EXPECT_EQ(options.objects.body_up, Eigen::Vector3d(0.0, -1.0, 0.0));
  EXPECT_DOUBLE_EQ(options.objects.observation.min_box_coverage, 0.5);
  EXPECT_EQ(options.objects.merge_ray_max_observations, 6);
  EXPECT_EQ(options.objects.threads, 1);
  EXPECT_EQ(options.objects.refine_always_below, 4);
  EXPECT_EQ(options.objects.refine_interval, 3);
  EXPECT_EQ(options.objects.max_refine_observations, 36);
  EXPECT_EQ(options.objects.incremental_iterations, 8);
  EXPECT_EQ(options.objects.refine.max_iterations, 20);
  EXPECT_FALSE(options.objects.observation.upright_plane);
  EXPECT_DOUBLE_EQ(options.objects.merge_min_reverse_score, 0.01);
  EXPECT_DOUBLE_EQ(options.objects.refine.sigma, 0.02);
  EXPECT_DOUBLE_EQ(options.objects.refine.relative_sigma, 0.2);
  EXPECT_EQ(options.objects.ground_labels, (std::set<std::string>{"car", "street lamp"}));
  EXPECT_DOUBLE_EQ(options.objects.body_height_m, 1.2);
  EXPECT_EQ(options.features.max_features, 640);  // kept from the first file
  const SlamOptions defaults;
  EXPECT_EQ(options.tracking.min_inliers, defaults.tracking.min_inliers);
  EXPECT_EQ(options.features.grid_cols, defaults.features.grid_cols);
  // A third file: the observation's and the refinement's keys, the rest kept.
  ParseSlamConfig(
      "objects: {observation: {ellipse_model: outline_fit, contour_samples: 48,"
      " border_margin_px: 3, max_dropped_fraction: 0.2, inlier_distance_px: 1,"
      " fit: {ransac_iterations: 50, inlier_threshold: 0.05, min_inlier_ratio: 0.6}},"
      " refine: {huber_scale: 2, min_semi_axis_m: 0.02, max_semi_axis_m: 40}}\n",
      "observation.yaml", &options);
  EXPECT_EQ(options.objects.observation.fit.ransac_iterations, 50);
  EXPECT_DOUBLE_EQ(options.objects.observation.fit.inlier_threshold, 0.05);
  EXPECT_DOUBLE_EQ(options.objects.observation.fit.min_inlier_ratio, 0.6);
  EXPECT_DOUBLE_EQ(options.objects.refine.huber_scale, 2.0);
  EXPECT_DOUBLE_EQ(options.objects.refine.min_semi_axis_m, 0.02);
  EXPECT_DOUBLE_EQ(options.objects.refine.max_semi_axis_m, 40.0);
  EXPECT_EQ(options.objects.observation.ellipse_model, objects::EllipseModel::kOutlineFit);
  EXPECT_EQ(options.objects.observation.contour_samples, 48);
  EXPECT_DOUBLE_EQ(options.objects.observation.border_margin_px, 3.0);
  EXPECT_DOUBLE_EQ(options.objects.observation.max_dropped_fraction, 0.2);
  EXPECT_DOUBLE_EQ(options.objects.observation.inlier_distance_px, 1.0);
  for (const objects::EllipseModel model :
       {objects::EllipseModel::kExtent, objects::EllipseModel::kMoments,
        objects::EllipseModel::kOutlineFit}) {
    EXPECT_EQ(objects::ParseEllipseModel(objects::EllipseModelName(model)), model);
  }
  EXPECT_FALSE(options.objects.observation.upright_plane);       // kept from the second file
  EXPECT_DOUBLE_EQ(options.objects.refine.relative_sigma, 0.2);  // ... this one too
}

TEST(SlamOptions, EffectiveConfigRoundTrips) {
  SlamOptions options;
  options.features.max_features = 777;
  options.tracking.refinement.loss = RobustLoss::kCauchy;
  options.keyframes.max_rotation_deg = 12.5;
  options.mapping.async = false;
  options.objects.ground_labels = {"tree", "say \"cheese\"", "back\\slash"};
  options.objects.refine.ground_sigma_m = 0.25;
  options.objects.body_up = Eigen::Vector3d(0.1, -0.3, 1.0 / 3.0);
  options.objects.observation.ellipse_model = objects::EllipseModel::kMoments;
  options.threshold_pixel_deg = 5e-324;  // a subnormal writes and reads back too
  const std::string yaml = SlamConfigToYaml(options);
  SlamOptions read;
  ParseSlamConfig(yaml, "effective.yaml", &read);
  EXPECT_EQ(read.features.max_features, 777);
  EXPECT_EQ(read.tracking.refinement.loss, RobustLoss::kCauchy);
  EXPECT_DOUBLE_EQ(read.keyframes.max_rotation_deg, 12.5);
  EXPECT_FALSE(read.mapping.async);
  EXPECT_EQ(read.objects.ground_labels, options.objects.ground_labels);
  EXPECT_EQ(read.objects.box_labels, options.objects.box_labels);
  EXPECT_DOUBLE_EQ(read.objects.refine.ground_sigma_m, 0.25);
  EXPECT_EQ(read.objects.body_up, options.objects.body_up);  // bit-exact
  EXPECT_EQ(read.objects.observation.ellipse_model, objects::EllipseModel::kMoments);
  EXPECT_EQ(read.threshold_pixel_deg, 5e-324);
  EXPECT_EQ(SlamConfigToYaml(read), yaml);

  // Unset, the body's up is the rig's: the effective config leaves it out.
  options.objects.body_up.reset();
  const std::string unset = SlamConfigToYaml(options);
  EXPECT_EQ(unset.find("body_up"), std::string::npos) << unset;
  SlamOptions read_unset;
  read_unset.objects.body_up = Eigen::Vector3d::UnitX();
  ParseSlamConfig(unset, "effective.yaml", &read_unset);
  EXPECT_EQ(read_unset.objects.body_up, Eigen::Vector3d::UnitX());  // untouched
}

TEST(SlamOptions, ObjectsTakeTheRigsUpUnlessTheConfigSetsIt) {
  SlamOptions options;
  EXPECT_FALSE(options.objects.body_up.has_value());
  EXPECT_EQ(options.objects.BodyUp(), Eigen::Vector3d::UnitZ());
  Rig rig = MakeRigPreset({});
  rig.set_body_up(Eigen::Vector3d(0.0, -2.0, 0.0));
  EXPECT_EQ(ObjectOptionsForRig(options.objects, rig).BodyUp(), Eigen::Vector3d(0.0, -1.0, 0.0));
  rig.set_body_up(std::nullopt);  // neither says: z
  EXPECT_EQ(ObjectOptionsForRig(options.objects, rig).BodyUp(), Eigen::Vector3d::UnitZ());
  rig.set_body_up(Eigen::Vector3d::UnitY());
  ParseSlamConfig("objects: {body_up: [1, 0, 0]}\n", "config.yaml", &options);
  EXPECT_EQ(ObjectOptionsForRig(options.objects, rig).BodyUp(), Eigen::Vector3d::UnitX());
  // A later file's null unsets it again: the rig's.
  ParseSlamConfig("objects: {body_up: ~}\n", "later.yaml", &options);
  EXPECT_FALSE(options.objects.body_up.has_value());
  EXPECT_EQ(ObjectOptionsForRig(options.objects, rig).BodyUp(), Eigen::Vector3d::UnitY());
}

void ExpectConfigError(const std::string& yaml, const std::string& expected) {
  SlamOptions options;
  const SlamOptions before = options;
  try {
    ParseSlamConfig(yaml, "bad.yaml", &options);
    FAIL() << "accepted: " << yaml;
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("bad.yaml"), std::string::npos) << error.what();
    EXPECT_NE(std::string(error.what()).find(expected), std::string::npos) << error.what();
  }
  // A refused file changes nothing.
  EXPECT_EQ(SlamConfigToYaml(options), SlamConfigToYaml(before));
}

TEST(SlamOptions, BadConfigsNameTheKeyAndTheProblem) {
  ExpectConfigError("features: {max_feature: 10}", "features.max_feature");
  ExpectConfigError("features: {max_features: many}", "an integer");
  ExpectConfigError("mapping: {async: maybe}", "true or false");
  ExpectConfigError("tracking: {refinement: {loss: l2}}", "huber");
  ExpectConfigError("features: {max_features: 0}", "features.max_features");
  ExpectConfigError("keyframes: {max_distance_m: .nan}", "finite");
  ExpectConfigError("features: [1, 2]", "features");
  ExpectConfigError("- a\n- b\n", "map of options");
  ExpectConfigError("features: {max_features: 10", "malformed YAML");
  ExpectConfigError("objects: {min_init_observations: 1}", "objects.min_init_observations");
  ExpectConfigError("objects: {use_size_priors: often}", "true or false");
  ExpectConfigError("objects: {association: {score: best}}", "weighted, iou or wasserstein");
  ExpectConfigError("objects: {ground_labels: tree}", "a list of labels");
  ExpectConfigError("objects: {ground_labels: [tree, [car]]}", "a list of labels");
  ExpectConfigError("objects: {refine: {ground_sigma_m: 0}}", "ground_sigma_m");
  ExpectConfigError("objects: {body_height_m: -1}", "body_height_m");
  ExpectConfigError("objects: {body_up: [0, 0]}", "objects.body_up: expected a list of three");
  ExpectConfigError("objects: {body_up: up}", "objects.body_up: expected a list of three");
  ExpectConfigError("objects: {body_up: [0, x, 1]}", "a list of three finite numbers");
  ExpectConfigError("objects: {body_up: [0, .nan, 1]}", "a list of three finite numbers");
  ExpectConfigError("objects: {body_up: [0, 0, 0]}", "objects.body_up: must be a finite non-zero");
  ExpectConfigError("objects: {body_up: [0, 0, 1e200]}", "objects.body_up: must be a finite");
  ExpectConfigError("objects: {body_up: [0, 0, 1e-200]}", "objects.body_up: must be a finite");
  // A map under an option's key is a wrong value, not a section to ignore.
  ExpectConfigError("objects: {body_up: {}}", "objects.body_up: expected a list of three");
  ExpectConfigError("objects: {body_up: {x: 1}}", "objects.body_up: expected a list of three");
  ExpectConfigError("objects: {body_height_m: {}}", "objects.body_height_m: expected a value");
  ExpectConfigError("objects: {ground_labels: {}}", "objects.ground_labels: expected a list");
  ExpectConfigError("objects: {ground_max_distance_m: -5}", "ground_max_distance_m");
  ExpectConfigError("objects: {observation: {min_box_coverage: 2}}", "min_box_coverage");
  ExpectConfigError("objects: {threads: -2}", "threads");
  ExpectConfigError("objects: {merge_ray_max_size_ratio: 0}", "merge_ray_max_size_ratio");
  ExpectConfigError("objects: {max_refine_observations: 2}", "max_refine_observations");
  ExpectConfigError("objects: {incremental_iterations: 0}", "incremental_iterations");
  ExpectConfigError("objects: {refine_interval: 0}", "refine_interval");
  ExpectConfigError("objects: {refine: {max_iterations: -1}}", "refine.max_iterations");
  ExpectConfigError("objects: {refine: {sigma: 0}}", "refine.sigma");
  ExpectConfigError("objects: {refine: {relative_sigma: -0.1}}", "refine.relative_sigma");
  ExpectConfigError("objects: {merge_min_reverse_score: 1.5}", "merge_min_reverse_score");
  ExpectConfigError("objects: {max_range_m: -1}", "max_range_m");
  ExpectConfigError("objects: {max_semi_axis_m: 0}", "max_semi_axis_m");
  ExpectConfigError("objects: {max_axis_ratio: 0.5}", "max_axis_ratio");
  ExpectConfigError("objects: {point_min_inside_share: 2}", "point_min_inside_share");
  ExpectConfigError("objects: {reset_degenerate: maybe}", "objects.reset_degenerate");
  ExpectConfigError("objects: {association: {memory_horizon_s: 2e9}}", "memory_horizon_s");
  ExpectConfigError("objects: {observation: {ellipse_model: circle}}",
                    "objects.observation.ellipse_model: expected extent, moments or outline_fit");
  ExpectConfigError("objects: {observation: {contour_samples: 4}}", "contour_samples");
  ExpectConfigError("objects: {observation: {fit: {inlier_threshold: 1.5}}}", "inlier_threshold");
  ExpectConfigError("objects: {refine: {min_semi_axis_m: 50}}", "refine.max_semi_axis_m");
  ExpectConfigError("objects: {gather_min_observations: 0}", "objects.gather_min_observations");
  ExpectConfigError("objects: {gather_max_offset: 0}", "objects.gather_max_offset");
  ExpectConfigError("objects: {gather_max_size_ratio: 0.5}", "objects.gather_max_size_ratio");
  ExpectConfigError("objects: {gather_min_parallax_deg: 180}", "objects.gather_min_parallax_deg");
  ExpectConfigError("objects: {gather_fragments: sometimes}", "objects.gather_fragments");
}

TEST(SlamOptions, ReadsAFileAndRefusesAMissingOne) {
  TempDir dir;
  const std::filesystem::path path = dir.path() / "slam.yaml";
  WriteFile(path, "tracking: {local_keyframes: 5}\n");
  SlamOptions options;
  ReadSlamConfig(path, &options);
  EXPECT_EQ(options.tracking.local_keyframes, 5);
  EXPECT_THROW(ReadSlamConfig(dir.path() / "absent.yaml", &options), InputError);
  // An empty file overrides nothing.
  WriteFile(path, "");
  EXPECT_NO_THROW(ReadSlamConfig(path, &options));
}

}  // namespace
}  // namespace mcoo
