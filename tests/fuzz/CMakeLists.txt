# Fuzz targets for the readers. The regression runner (every build) replays the saved inputs;
# the libFuzzer binaries need clang: cmake -DCMAKE_CXX_COMPILER=clang++ -DBRICKRAY_BUILD_FUZZERS=ON
# (see tools/fuzz.sh).
add_library(brickray_fuzz_targets STATIC fuzz_targets.cpp)
target_link_libraries(brickray_fuzz_targets PUBLIC brickray_ingest)
add_executable(fuzz_regressions regression_main.cpp)
target_link_libraries(fuzz_regressions PRIVATE brickray_fuzz_targets)
add_test(NAME fuzz_regressions COMMAND fuzz_regressions ${CMAKE_CURRENT_SOURCE_DIR}/regressions)
set_tests_properties(fuzz_regressions PROPERTIES TIMEOUT 300)

if(BRICKRAY_BUILD_FUZZERS)
  foreach(_t store nifti nrrd raw zarray brick)
    add_executable(fuzz_${_t} fuzz_main.cpp)
    target_compile_definitions(fuzz_${_t} PRIVATE BRICKRAY_FUZZ_TARGET="${_t}")
    target_compile_options(fuzz_${_t} PRIVATE -fsanitize=fuzzer)
    target_link_options(fuzz_${_t} PRIVATE -fsanitize=fuzzer)
    target_link_libraries(fuzz_${_t} PRIVATE brickray_fuzz_targets)
  endforeach()
endif()
