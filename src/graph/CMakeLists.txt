# graph: bottom layer. Never links OpenCV, Ceres or PCL.
add_library(mcoo_graph
  util/error.cc
  util/string_util.cc
  geometry/rigid3.cc
  trajectory/trajectory_io.cc
)
target_include_directories(mcoo_graph PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_link_libraries(mcoo_graph PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json)
target_compile_options(mcoo_graph PRIVATE ${MCOO_WARNINGS})
