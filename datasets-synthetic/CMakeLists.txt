# datasets-synthetic: scenes, camera rigs, the software renderer, synthetic take folders.
add_library(muybridge_synth
  src/scene.cc
  src/scene_building.cc
  src/horse.cc
  src/human.cc
  src/human_rom.cc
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
    tests/human_test.cc tests/realism_test.cc tests/calib_path_test.cc)
  target_link_libraries(muybridge_synth_test PRIVATE muybridge_synth GTest::gtest_main)
  # The CMU BVH clips (human_test skips its --bvh test when they are absent).
  target_compile_definitions(muybridge_synth_test
    PRIVATE MUYBRIDGE_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
  add_test(NAME synth COMMAND muybridge_synth_test)

  # The scenes' true motion retargeted onto the real characters in ../shared/data (skipped
  # when absent): horse-gallop onto the Khronos Fox, human-walk onto the CMU skeleton. Each
  # clip goes through the Khronos validator, three.js playback and the contact sheet, whose
  # check fails a clip that does not move or floats above or sinks into the ground by more
  # than a fraction of its height: 5 % for the CMU skeleton, 10 % for the Fox, whose hind
  # paws dip up to 8 % into the ground (their orientation follows the horse's pasterns).
  if(TARGET muybridge_retarget)
    add_executable(muybridge_retarget_scene_sample tests/retarget_scene_sample.cc)
    target_link_libraries(muybridge_retarget_scene_sample PRIVATE muybridge_synth)
    find_program(MUYBRIDGE_NODE node)
    set(_data ${PROJECT_SOURCE_DIR}/../shared/data)
    set(_run_node ${PROJECT_SOURCE_DIR}/retarget/tests/run_node.cmake)
    foreach(_case "fox|horse-gallop|${_data}/gltf/Fox.glb|play_textured|0.05"
                  "cmu|human-walk|${_data}/bvh/cmu_131_01.bvh|play|0.05")
      string(REPLACE "|" ";" _case "${_case}")
      list(GET _case 0 _name)
      list(GET _case 1 _scene)
      list(GET _case 2 _target)
      list(GET _case 3 _player)
      list(GET _case 4 _ground)
      set(_glb ${CMAKE_CURRENT_BINARY_DIR}/sample/${_scene}_${_name}.glb)
      add_test(NAME synth_${_name}_clip
               COMMAND muybridge_retarget_scene_sample ${_scene} ${_target} ${_glb})
      set_tests_properties(synth_${_name}_clip PROPERTIES FIXTURES_SETUP synth_${_name}
                           SKIP_RETURN_CODE 77)
      foreach(_tool validate ${_player} sheet)
        set(_args "")
        if(_tool STREQUAL "sheet")
          set(_args "${CMAKE_CURRENT_BINARY_DIR}/sample/${_scene}_${_name}_sheet.ppm|--ground-tolerance|${_ground}")
        endif()
        add_test(NAME synth_${_name}_${_tool}
                 COMMAND ${CMAKE_COMMAND}
                         -DNODE=${MUYBRIDGE_NODE} -DJS_DIR=${PROJECT_SOURCE_DIR}/tests/js
                         -DSCRIPT=${_tool}.mjs -DFILE=${_glb} -DSKIP_IF_MISSING=1
                         -DARGS=${_args} -P ${_run_node})
        set_tests_properties(synth_${_name}_${_tool} PROPERTIES
                             FIXTURES_REQUIRED synth_${_name} SKIP_REGULAR_EXPRESSION "SKIPPED:")
      endforeach()
    endforeach()
  endif()
endif()

if(MUYBRIDGE_BUILD_BENCHMARKS)
  # Renders the leg take and measures render time, detection rate and corner error.
  add_executable(muybridge_synth_bench bench/synth_bench.cc)
  target_link_libraries(muybridge_synth_bench PRIVATE muybridge_synth)
endif()
