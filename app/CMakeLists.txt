# app: the muybridge program, pipeline orchestration and reports.
add_library(muybridge_app src/pipeline.cc src/report.cc src/process.cc src/calibrate.cc
            src/retarget_stage.cc)
target_include_directories(muybridge_app PUBLIC src)
target_link_libraries(muybridge_app PUBLIC muybridge_capture muybridge_ik muybridge_tracking
                      muybridge_retarget muybridge_synth Threads::Threads)
add_executable(muybridge src/main.cc)
target_compile_definitions(muybridge PRIVATE MUYBRIDGE_VERSION="${PROJECT_VERSION}")
target_link_libraries(muybridge PRIVATE muybridge_app CLI11::CLI11)
# Fit to 2D and subject calibration glue (subject_stage.cc), and the driver comparing fits.
target_sources(muybridge_app PRIVATE src/subject_stage.cc)
# In-betweening along keyframed effector paths (`muybridge inbetween`).
target_sources(muybridge_app PRIVATE src/inbetween.cc)
add_executable(muybridge_fit2d_compare src/fit2d_compare.cc)
target_link_libraries(muybridge_fit2d_compare PRIVATE muybridge_app)
