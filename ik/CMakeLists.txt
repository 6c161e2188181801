# ik: skeleton model, forward kinematics, motion files, IK solvers.
add_library(muybridge_ik
  src/skeleton.cc
  src/kinematics.cc
  src/motion.cc
  src/solver.cc
  src/solver_ceres.cc
  src/gradient_descent.cc
  src/smoothing.cc)
# Subject calibration and fit to 2D.
target_sources(muybridge_ik PRIVATE src/subject_calibration.cc src/fit2d.cc)
# In-betweening along keyframed effector paths.
target_sources(muybridge_ik PRIVATE src/inbetween.cc)
target_include_directories(muybridge_ik PUBLIC include)
target_link_libraries(muybridge_ik PUBLIC muybridge_capture Ceres::ceres)

if(MUYBRIDGE_BUILD_TESTS)
  add_executable(muybridge_ik_test tests/ik_test.cc tests/ik_smooth_limits_test.cc)
  target_sources(muybridge_ik_test PRIVATE tests/subject_calibration_test.cc tests/fit2d_test.cc)
  target_sources(muybridge_ik_test PRIVATE tests/inbetween_test.cc)
  # The tests also check the solvers' internals (src/solver_internal.h).
  target_include_directories(muybridge_ik_test PRIVATE src)
  target_link_libraries(muybridge_ik_test PRIVATE muybridge_ik GTest::gtest_main)
  add_test(NAME ik COMMAND muybridge_ik_test)
endif()

if(MUYBRIDGE_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_executable(muybridge_ik_bench bench/ik_bench.cc)
  target_include_directories(muybridge_ik_bench PRIVATE src tests)
  target_link_libraries(muybridge_ik_bench PRIVATE muybridge_ik benchmark::benchmark)
endif()
