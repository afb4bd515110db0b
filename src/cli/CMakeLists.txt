# cli: the single `mcoo` binary. Each subcommand lives in its own file and is
# registered from commands.cc; the library target lets tests call them directly.
add_library(mcoo_cli
  app.cc
  progress.cc
  command_synth.cc
  command_run.cc
  command_eval.cc
  command_info.cc
  command_log.cc
  command_export.cc
  command_merge.cc
  command_query.cc
  command_serve.cc
  command_rig.cc
)
target_include_directories(mcoo_cli PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_link_libraries(mcoo_cli PUBLIC mcoo_slam mcoo_query mcoo_graph
  CLI11::CLI11 spdlog::spdlog nlohmann_json::nlohmann_json)
target_compile_definitions(mcoo_cli PRIVATE MCOO_VERSION="${PROJECT_VERSION}")
target_compile_options(mcoo_cli PRIVATE ${MCOO_WARNINGS})

add_executable(mcoo main.cc)
target_link_libraries(mcoo PRIVATE mcoo_cli)
target_compile_options(mcoo PRIVATE ${MCOO_WARNINGS})
