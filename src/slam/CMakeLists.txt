# slam: cameras, rigs, sequences, evaluation (and later tracking and mapping).
find_package(Ceres REQUIRED)
find_package(opengv REQUIRED)

add_library(mcoo_slam
  camera/camera_model.cc
  camera/pinhole_camera.cc
  camera/kannala_brandt_camera.cc
  camera/unified_camera.cc
  camera/double_sphere_camera.cc
  camera/eucm_camera.cc
  rig/rig.cc
  rig/rig_io.cc
  rig/rig_report.cc
  rig/rig_presets.cc
  features/feature_extractor.cc
  map/slam_map.cc
  matching/hamming.cc
  matching/keypoint_grid.cc
  matching/descriptor_matching.cc
  matching/projection_matching.cc
  matching/object_tags.cc
  sequence/perception.cc
  sequence/mask_codec.cc
  sequence/grounded_sam.cc
  sequence/sequence.cc
  sequence/native_sequence.cc
  sequence/euroc_sequence.cc
  sequence/kitti_sequence.cc
  eval/trajectory_eval.cc
  eval/object_eval.cc
  geometry/bearing_residual.cc
  geometry/bearing_scene.cc
  geometry/ceres_costs.cc
  geometry/absolute_pose.cc
  geometry/triangulation.cc
  geometry/relative_pose.cc
  geometry/bundle_adjustment.cc
  geometry/pose_graph.cc
  geometry/robust_loss.cc
  pipeline/slam_options.cc
  pipeline/stage_timer.cc
  pipeline/local_mapping.cc
  pipeline/slam_system.cc
  pipeline/map_writer.cc
  pipeline/run_evaluation.cc
  synthetic/road_network.cc
  synthetic/shapes.cc
  synthetic/bvh.cc
  synthetic/textures.cc
  synthetic/object_catalog.cc
  synthetic/world.cc
  synthetic/drive.cc
  synthetic/renderer.cc
  synthetic/perception_sim.cc
  synthetic/synthetic_sequence.cc
  objects/ellipse.cc
  objects/ellipsoid.cc
  objects/object_observation.cc
  objects/object_embedding.cc
  objects/ellipsoid_estimation.cc
  objects/hungarian.cc
  objects/object_mapper.cc
  objects/ground.cc
  objects/object_graph.cc
  synthetic/gt_scene_graph.cc
)
target_include_directories(mcoo_slam PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_link_libraries(mcoo_slam
  PUBLIC mcoo_graph Eigen3::Eigen opencv_core
  PRIVATE yaml-cpp opencv_imgproc opencv_imgcodecs opencv_features2d opencv_calib3d spdlog::spdlog
          Ceres::ceres opengv)
target_compile_options(mcoo_slam PRIVATE ${MCOO_WARNINGS})
