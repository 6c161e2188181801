cmake_minimum_required(VERSION 3.20)
project(muybridge VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
# The program lands at build/muybridge (DESIGN.md §3).
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})

add_compile_options(-Wall -Wextra -Wno-unused-parameter)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio calib3d video)
find_package(Ceres REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(APRILTAG REQUIRED IMPORTED_TARGET apriltag)

option(MUYBRIDGE_BUILD_TESTS "Build the tests" ON)
option(MUYBRIDGE_BUILD_BENCHMARKS "Build the benchmarks" ON)

if(MUYBRIDGE_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
endif()

# Module order (dependencies point one way): capture -> ik -> tracking -> retarget
# -> datasets-synthetic -> app. See DESIGN.md §1 and docs/ARCHITECTURE.md.
add_subdirectory(capture)
add_subdirectory(ik)
add_subdirectory(tracking)
add_subdirectory(retarget)
add_subdirectory(datasets-synthetic)
add_subdirectory(app)
if(MUYBRIDGE_BUILD_TESTS)
  add_subdirectory(tests)
endif()
