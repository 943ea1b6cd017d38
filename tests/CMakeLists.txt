# Cross-module tests: the CLI end to end on real data (Colin27 from mricron-data), bad inputs,
# crash safety and corruption detection.
add_executable(cli_tests cli_test.cpp)
target_link_libraries(cli_tests PRIVATE brickray_ingest brickray_render GTest::gtest_main NIFTI::niftiio)
target_compile_definitions(cli_tests PRIVATE BRICKRAY_EXE="$<TARGET_FILE:brickray>"
  BRICKRAY_TEMPLATES="/usr/share/mricron/templates")
add_dependencies(cli_tests brickray)
gtest_discover_tests(cli_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300 ENVIRONMENT XDG_RUNTIME_DIR=/tmp)

# The format spec is sufficient: an independent Python reader written from FORMAT.md decodes a
# store of Colin27 and checks it against nibabel's reading of the NIfTI.
add_test(NAME store_fixture_ch2
  COMMAND brickray ingest /usr/share/mricron/templates/ch2.nii.gz -o ${CMAKE_CURRENT_BINARY_DIR}/fixture_ch2.brk --force -q --compress zstd)
set_tests_properties(store_fixture_ch2 PROPERTIES FIXTURES_SETUP ch2_store)
add_test(NAME independent_reader_ch2
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/independent_reader.py
          ${CMAKE_CURRENT_BINARY_DIR}/fixture_ch2.brk /usr/share/mricron/templates/ch2.nii.gz)
set_tests_properties(independent_reader_ch2 PROPERTIES FIXTURES_REQUIRED ch2_store TIMEOUT 300)

# Paging contract on a generated sparse 1024^3 store with small budgets (GPU test).
add_test(NAME store_fixture_blobs1024
  COMMAND brickray ingest "synthetic:blobs?dims=1024x1024x1024&count=3000&radius=16" -o ${CMAKE_CURRENT_BINARY_DIR}/fixture_blobs1024.brk --force -q)
set_tests_properties(store_fixture_blobs1024 PROPERTIES FIXTURES_SETUP blobs_store)
add_test(NAME paging_bench_blobs1024
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_paging_bench.py $<TARGET_FILE:brickray>
          ${CMAKE_CURRENT_BINARY_DIR}/fixture_blobs1024.brk 64 32
          $<IF:$<BOOL:${BRICKRAY_SANITIZE}>,-1,200>)
set_tests_properties(paging_bench_blobs1024 PROPERTIES FIXTURES_REQUIRED blobs_store LABELS gpu
  TIMEOUT 600 ENVIRONMENT XDG_RUNTIME_DIR=/tmp)
