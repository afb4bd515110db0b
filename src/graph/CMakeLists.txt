# graph: bottom layer. Never links OpenCV, Ceres or PCL.
find_package(RocksDB REQUIRED)
find_package(flann REQUIRED)
find_package(TinyGLTF REQUIRED)
find_package(octomap REQUIRED)

add_library(mcoo_graph
  util/error.cc
  util/string_util.cc
  util/time_format.cc
  geometry/rigid3.cc
  trajectory/trajectory_io.cc
  scene/scene_types.cc
  scene/node.cc
  scene/scene_graph.cc
  scene/node_json.cc
  scene/example_scene.cc
  scene/graph_summary.cc
  store/record_codec.cc
  store/map_store.cc
  index/embedding_index.cc
  export/map_export.cc
  export/ply_export.cc
  export/gltf_export.cc
  export/octomap_export.cc
)
target_include_directories(mcoo_graph PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_link_libraries(mcoo_graph
  PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json
  # Public so that tests and tools can read exports back with the same
  # libraries (no public graph header includes them).
  TinyGLTF::TinyGLTF octomap
  # RocksDB::rocksdb is the static archive (drags in gflags, snappy, ...).
  PRIVATE RocksDB::rocksdb-shared flann::flann_cpp Threads::Threads)
target_compile_definitions(mcoo_graph PRIVATE MCOO_GRAPH_VERSION="${PROJECT_VERSION}")
target_compile_options(mcoo_graph PRIVATE ${MCOO_WARNINGS})
