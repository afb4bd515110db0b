cmake_minimum_required(VERSION 3.18)
project(mcoo VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(MCOO_BUILD_TESTS "Build the GoogleTest suite" ON)
option(MCOO_WERROR "Treat warnings as errors" OFF)

# Warnings on for our code only (imported targets are SYSTEM includes).
set(MCOO_WARNINGS -Wall -Wextra -Wno-unused-parameter)
if(MCOO_WERROR)
  list(APPEND MCOO_WARNINGS -Werror)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs features2d calib3d ccalib)
find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(Threads REQUIRED)

# Where the third-party test data lives (read at test time, never copied).
set(MCOO_SHARED_DATA_DIR "${CMAKE_SOURCE_DIR}/../shared/data" CACHE PATH
    "Folder with third-party test data; tests that need it skip when absent")

add_subdirectory(src/graph)
add_subdirectory(src/slam)
add_subdirectory(src/query)
add_subdirectory(src/cli)

if(MCOO_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()

option(MCOO_BUILD_BENCH "Build benchmarks" OFF)
if(MCOO_BUILD_BENCH)
  add_subdirectory(bench)
endif()
