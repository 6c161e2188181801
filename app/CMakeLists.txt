# app: the muybridge program, pipeline orchestration and reports.
add_library(muybridge_app src/pipeline.cc src/report.cc src/process.cc src/calibrate.cc)
target_include_directories(muybridge_app PUBLIC src)
target_link_libraries(muybridge_app PUBLIC muybridge_capture muybridge_ik muybridge_tracking
                      muybridge_retarget muybridge_synth Threads::Threads)
add_executable(muybridge src/main.cc)
target_compile_definitions(muybridge PRIVATE MUYBRIDGE_VERSION="${PROJECT_VERSION}")
target_link_libraries(muybridge PRIVATE muybridge_app CLI11::CLI11)
