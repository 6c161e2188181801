# retarget: joint mapping, rest-pose alignment, retargeting, glTF and BVH export.
add_library(muybridge_retarget
  src/export_gltf.cc
  src/export_bvh.cc
  src/bvh_import.cc
  src/retarget.cc
  src/target.cc
  src/tiny_gltf_impl.cc)
target_include_directories(muybridge_retarget PUBLIC include)
# The shipped joint maps: found in the source tree by the build, installed beside the
# program for an installed one (retarget.h, MapSearchPath).
target_compile_definitions(muybridge_retarget
  PRIVATE MUYBRIDGE_RETARGET_MAPS_DIR="${CMAKE_CURRENT_SOURCE_DIR}/maps")
install(DIRECTORY maps/ DESTINATION share/muybridge/maps FILES_MATCHING PATTERN "*.json")
# tinygltf is header-only here (/usr/include/tiny_gltf.h); src/tiny_gltf_impl.cc is the one
# translation unit that compiles its implementation, against the system nlohmann json. Our
# files hold no images: the stb image code is left out, and every file that includes
# tiny_gltf.h must see the same switches (the inline TinyGLTF constructor depends on them),
# hence PUBLIC.
target_link_libraries(muybridge_retarget PUBLIC muybridge_ik nlohmann_json::nlohmann_json Ceres::ceres)
target_compile_definitions(muybridge_retarget
  PUBLIC TINYGLTF_NO_STB_IMAGE TINYGLTF_NO_STB_IMAGE_WRITE TINYGLTF_NO_EXTERNAL_IMAGE)

if(MUYBRIDGE_BUILD_TESTS)
  add_executable(muybridge_retarget_test tests/export_test.cc tests/bvh_import_test.cc
    tests/retarget_test.cc tests/target_test.cc)
  target_link_libraries(muybridge_retarget_test PRIVATE muybridge_retarget GTest::gtest_main)
  # Real files (../shared/data/: the Khronos Fox, CMU BVH clips); tests skip when absent.
  target_compile_definitions(muybridge_retarget_test
    PRIVATE MUYBRIDGE_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data"
            MUYBRIDGE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_test(NAME retarget COMMAND muybridge_retarget_test)

  # A sample clip of the test skeleton, checked by the JavaScript tools in tests/js/ (the
  # Khronos glTF validator and three.js playback). CI runs `npm ci` in tests/js first.
  add_executable(muybridge_export_sample tests/export_sample.cc)
  target_link_libraries(muybridge_export_sample PRIVATE muybridge_retarget)
  set(_sample_glb ${CMAKE_CURRENT_BINARY_DIR}/sample/clip.glb)
  set(_js_dir ${PROJECT_SOURCE_DIR}/tests/js)
  add_test(NAME retarget_sample_clip COMMAND muybridge_export_sample ${_sample_glb})
  set_tests_properties(retarget_sample_clip PROPERTIES FIXTURES_SETUP retarget_sample)

  # node and tests/js/node_modules are checked when the tests run (tests/run_node.cmake), so
  # that a missing one fails the test with a message instead of skipping it.
  # The same checks on a clip retargeted onto the Khronos Fox (textured: play_textured.mjs);
  # skipped when ../shared/data is absent.
  add_executable(muybridge_retarget_sample tests/retarget_sample.cc)
  target_link_libraries(muybridge_retarget_sample PRIVATE muybridge_retarget)
  set(_fox_glb ${CMAKE_CURRENT_BINARY_DIR}/sample/fox_retarget.glb)
  add_test(NAME retarget_fox_clip
           COMMAND muybridge_retarget_sample ${PROJECT_SOURCE_DIR}/../shared/data/gltf/Fox.glb
                   ${_fox_glb})
  set_tests_properties(retarget_fox_clip PROPERTIES FIXTURES_SETUP retarget_fox SKIP_RETURN_CODE 77)

  find_program(MUYBRIDGE_NODE node)
  foreach(_tool validate play)
    add_test(NAME retarget_gltf_${_tool}
             COMMAND ${CMAKE_COMMAND}
                     -DNODE=${MUYBRIDGE_NODE} -DJS_DIR=${_js_dir}
                     -DSCRIPT=${_tool}.mjs -DFILE=${_sample_glb}
                     -P ${CMAKE_CURRENT_SOURCE_DIR}/tests/run_node.cmake)
    set_tests_properties(retarget_gltf_${_tool} PROPERTIES FIXTURES_REQUIRED retarget_sample)
  endforeach()
  foreach(_tool validate play_textured)
    add_test(NAME retarget_fox_${_tool}
             COMMAND ${CMAKE_COMMAND}
                     -DNODE=${MUYBRIDGE_NODE} -DJS_DIR=${_js_dir}
                     -DSCRIPT=${_tool}.mjs -DFILE=${_fox_glb} -DSKIP_IF_MISSING=1
                     -P ${CMAKE_CURRENT_SOURCE_DIR}/tests/run_node.cmake)
    set_tests_properties(retarget_fox_${_tool} PROPERTIES FIXTURES_REQUIRED retarget_fox
                         SKIP_REGULAR_EXPRESSION "SKIPPED:")
  endforeach()
endif()
