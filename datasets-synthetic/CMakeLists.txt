# datasets-synthetic: scenes, camera rigs, the software renderer, synthetic take folders.
add_library(muybridge_synth
  src/scene.cc
  src/scene_building.cc
  src/horse.cc
  src/human.cc
  src/rig.cc
  src/render.cc
  src/synthesize.cc
  src/board.cc
  src/contact_sheet.cc)
target_include_directories(muybridge_synth PUBLIC include)
target_link_libraries(muybridge_synth
  PUBLIC muybridge_capture muybridge_ik muybridge_tracking ${OpenCV_LIBS}
  PRIVATE Threads::Threads)
if(TARGET muybridge_retarget)
  target_link_libraries(muybridge_synth PUBLIC muybridge_retarget)
endif()

if(MUYBRIDGE_BUILD_TESTS)
  add_executable(muybridge_synth_test tests/synth_test.cc tests/rigs_test.cc tests/horse_test.cc
    tests/human_test.cc tests/realism_test.cc)
  target_link_libraries(muybridge_synth_test PRIVATE muybridge_synth GTest::gtest_main)
  # The CMU BVH clips (human_test skips its --bvh test when they are absent).
  target_compile_definitions(muybridge_synth_test
    PRIVATE MUYBRIDGE_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
  add_test(NAME synth COMMAND muybridge_synth_test)
endif()

if(MUYBRIDGE_BUILD_BENCHMARKS)
  # Renders the leg take and measures render time, detection rate and corner error.
  add_executable(muybridge_synth_bench bench/synth_bench.cc)
  target_link_libraries(muybridge_synth_bench PRIVATE muybridge_synth)
endif()
