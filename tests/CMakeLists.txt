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

# The web viewer's browser test (web/tests/viewer.test.mjs): playwright-core
# drives Debian's chromium against a live `mcoo serve`. It exits 77 (skipped)
# when web/'s npm packages (scripts/build_web.sh) or chromium are missing;
# the screenshots land in <build>/tests/web_viewer/.
find_program(MCOO_NODE node)
if(MCOO_NODE)
  add_test(NAME web_viewer
    COMMAND ${MCOO_NODE} ${PROJECT_SOURCE_DIR}/web/tests/viewer.test.mjs
            --mcoo $<TARGET_FILE:mcoo> --out ${CMAKE_CURRENT_BINARY_DIR}
    WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
else()
  add_test(NAME web_viewer COMMAND sh -c "echo 'SKIPPED: node is not installed'; exit 77")
endif()
set_tests_properties(web_viewer PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600 LABELS browser)
