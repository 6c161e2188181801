# capture: camera model, rig and board files, take folders and video reading, file I/O
# helpers, multi-camera calibration (OpenCV calib3d for the per-camera start, Ceres for the
# bundle adjustment).
add_library(muybridge_capture
  src/io.cc
  src/camera.cc
  src/take.cc
  src/board.cc
  src/calibration.cc)
target_include_directories(muybridge_capture PUBLIC include)
target_link_libraries(muybridge_capture
  PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json ${OpenCV_LIBS}
  PRIVATE Ceres::ceres)
target_include_directories(muybridge_capture PUBLIC ${OpenCV_INCLUDE_DIRS})

if(MUYBRIDGE_BUILD_TESTS)
  add_executable(muybridge_capture_test
    tests/camera_test.cc
    tests/board_test.cc
    tests/calibration_test.cc)
  target_link_libraries(muybridge_capture_test PRIVATE muybridge_capture GTest::gtest_main)
  add_test(NAME capture COMMAND muybridge_capture_test)
endif()
