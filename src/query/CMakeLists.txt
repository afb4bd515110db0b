# query: search and relational queries over the graph store, and the HTTP
# server. Reads the graph only; never links slam.
find_package(PkgConfig REQUIRED)
# Debian ships cpp-httplib as a compiled shared library (pkg-config only);
# its header stays out of the public headers of this target.
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)

add_library(mcoo_query
  deadline.cc
  admission.cc
  text_match.cc
  query_engine.cc
  query_api.cc
  json_body.cc
  map_service.cc
  event_server.cc
  http_server.cc
  openapi.cc
  query_client.cc
)
target_include_directories(mcoo_query PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_link_libraries(mcoo_query
  PUBLIC mcoo_graph nlohmann_json::nlohmann_json
  # Public: the CLI's --server client and the HTTP tests use httplib::Client.
  PkgConfig::HTTPLIB
  PRIVATE spdlog::spdlog Threads::Threads)
target_compile_options(mcoo_query PRIVATE ${MCOO_WARNINGS})
