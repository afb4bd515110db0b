# Every tests/<module>/<name>_test.cc becomes one GoogleTest executable.
include(GoogleTest)

file(GLOB_RECURSE MCOO_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)

foreach(test_source ${MCOO_TEST_SOURCES})
  get_filename_component(test_name ${test_source} NAME_WE)
  add_executable(${test_name} ${test_source})
  target_include_directories(${test_name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(${test_name} PRIVATE mcoo_cli GTest::gtest GTest::gtest_main
    yaml-cpp opencv_core opencv_imgproc opencv_imgcodecs opencv_calib3d opencv_ccalib)
  target_compile_definitions(${test_name} PRIVATE
    MCOO_SHARED_DATA_DIR="${MCOO_SHARED_DATA_DIR}"
    MCOO_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    MCOO_BINARY="$<TARGET_FILE:mcoo>")
  target_compile_options(${test_name} PRIVATE ${MCOO_WARNINGS})
  add_dependencies(${test_name} mcoo)
  gtest_discover_tests(${test_name}
    TEST_PREFIX "${test_name}."
    WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
    DISCOVERY_TIMEOUT 60
    PROPERTIES TIMEOUT 300)
endforeach()
