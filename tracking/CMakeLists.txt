# tracking: AprilTag detection, 2D tracks, triangulation, 3D marker trajectories (CSV, TRC).
# Debian splits image_u8_destroy (needed to free apriltag_to_image's result) into
# libapriltag-utils, which apriltag.pc does not list.
find_library(APRILTAG_UTILS_LIBRARY apriltag-utils HINTS ${APRILTAG_LIBRARY_DIRS})
add_library(muybridge_tracking
  src/apriltag.cc
  src/tracks.cc
  src/temporal.cc
  src/trajectories.cc
  src/offsets.cc
  src/guided.cc
  src/small_tags.cc
  src/square_check.cc)
target_include_directories(muybridge_tracking PUBLIC include)
target_link_libraries(muybridge_tracking
  PUBLIC muybridge_capture PkgConfig::APRILTAG Ceres::ceres ${OpenCV_LIBS} Threads::Threads)
if(APRILTAG_UTILS_LIBRARY)
  target_link_libraries(muybridge_tracking PUBLIC ${APRILTAG_UTILS_LIBRARY})
endif()

if(MUYBRIDGE_BUILD_TESTS)
  add_executable(muybridge_tracking_test tests/tracking_test.cc tests/small_tags_test.cc)
  target_link_libraries(muybridge_tracking_test PRIVATE muybridge_tracking GTest::gtest_main)
  target_include_directories(muybridge_tracking_test PRIVATE src)  # track_internal.h
  add_test(NAME tracking COMMAND muybridge_tracking_test)
endif()

# A program, not a Google Benchmark: it times TrackTake on a whole take folder.
if(MUYBRIDGE_BUILD_BENCHMARKS)
  add_executable(muybridge_track_bench bench/track_bench.cc)
  target_link_libraries(muybridge_track_bench
    PRIVATE muybridge_tracking CLI11::CLI11 nlohmann_json::nlohmann_json)
endif()
