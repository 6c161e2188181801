# capture: camera model, rig files, take folders and video reading, file I/O helpers.
add_library(muybridge_capture
  src/io.cc
  src/camera.cc
  src/take.cc)
target_include_directories(muybridge_capture PUBLIC include)
target_link_libraries(muybridge_capture
  PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json ${OpenCV_LIBS})
target_include_directories(muybridge_capture PUBLIC ${OpenCV_INCLUDE_DIRS})
