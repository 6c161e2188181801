# Runs `node tests/js/<SCRIPT> <FILE>` for ctest, failing with a clear message when node or
# tests/js/node_modules is missing. Called with -DNODE= -DJS_DIR= -DSCRIPT= -DFILE=.
if(NOT NODE)
  message(FATAL_ERROR "node was not found when CMake ran: install Node.js (>= 18), re-run "
                      "cmake, then run 'npm ci' in ${JS_DIR}")
endif()
if(NOT EXISTS "${JS_DIR}/node_modules/gltf-validator" OR NOT EXISTS "${JS_DIR}/node_modules/three")
  message(FATAL_ERROR "${JS_DIR}/node_modules is missing or incomplete: run 'npm ci' in ${JS_DIR}")
endif()
if(NOT EXISTS "${FILE}" AND SKIP_IF_MISSING)
  message("SKIPPED: ${FILE} was not written (its input is absent)")
  return()
endif()
if(NOT EXISTS "${FILE}")
  message(FATAL_ERROR "${FILE}: missing (the retarget_sample_clip test writes it)")
endif()
# ARGS: more arguments after FILE, separated by '|' (a CMake list would split at -D).
string(REPLACE "|" ";" _args "${ARGS}")
execute_process(COMMAND "${NODE}" "${JS_DIR}/${SCRIPT}" "${FILE}" ${_args} RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "${SCRIPT} failed on ${FILE} (exit ${rc})")
endif()
