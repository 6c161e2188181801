# End-to-end tests: the real program on small synthetic takes.
add_executable(muybridge_e2e_test e2e_test.cc)
target_link_libraries(muybridge_e2e_test PRIVATE GTest::gtest_main nlohmann_json::nlohmann_json)
target_compile_definitions(muybridge_e2e_test PRIVATE
  MUYBRIDGE_BIN="$<TARGET_FILE:muybridge>"
  MUYBRIDGE_E2E_DIR="${CMAKE_BINARY_DIR}/e2e"
  MUYBRIDGE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(muybridge_e2e_test muybridge)
add_test(NAME e2e COMMAND muybridge_e2e_test)
set_tests_properties(e2e PROPERTIES FIXTURES_SETUP e2e_results TIMEOUT 900)

# The e2e clip through the Khronos validator and three.js (tests/js, installed by npm ci).
find_program(NODE_EXECUTABLE node)
if(NODE_EXECUTABLE)
  add_test(NAME e2e_clip_validator
           COMMAND ${NODE_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/js/validate.mjs
                   ${CMAKE_BINARY_DIR}/e2e/out/take/clip.glb)
  add_test(NAME e2e_clip_threejs
           COMMAND ${NODE_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/js/play.mjs
                   ${CMAKE_BINARY_DIR}/e2e/out/take/clip.glb)
  set_tests_properties(e2e_clip_validator e2e_clip_threejs PROPERTIES FIXTURES_REQUIRED e2e_results)
endif()
