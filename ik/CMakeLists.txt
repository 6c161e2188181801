# ik: skeleton model, forward kinematics, motion files, IK solvers.
add_library(muybridge_ik
  src/skeleton.cc
  src/kinematics.cc
  src/motion.cc)
target_include_directories(muybridge_ik PUBLIC include)
target_link_libraries(muybridge_ik PUBLIC muybridge_capture Ceres::ceres)
