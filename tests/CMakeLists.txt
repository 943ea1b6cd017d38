# Cross-module tests: the CLI end to end on real data (Colin27 from mricron-data), bad inputs,
# crash safety and corruption detection.
add_executable(cli_tests cli_test.cpp)
target_link_libraries(cli_tests PRIVATE brickray_ingest GTest::gtest_main NIFTI::niftiio)
target_compile_definitions(cli_tests PRIVATE BRICKRAY_EXE="$<TARGET_FILE:brickray>"
  BRICKRAY_TEMPLATES="/usr/share/mricron/templates")
add_dependencies(cli_tests brickray)
gtest_discover_tests(cli_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)

# The format spec is sufficient: an independent Python reader written from FORMAT.md decodes a
# store of Colin27 and checks it against nibabel's reading of the NIfTI.
add_test(NAME store_fixture_ch2
  COMMAND brickray ingest /usr/share/mricron/templates/ch2.nii.gz -o ${CMAKE_CURRENT_BINARY_DIR}/fixture_ch2.brk --force -q --compress zstd)
set_tests_properties(store_fixture_ch2 PROPERTIES FIXTURES_SETUP ch2_store)
add_test(NAME independent_reader_ch2
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/independent_reader.py
          ${CMAKE_CURRENT_BINARY_DIR}/fixture_ch2.brk /usr/share/mricron/templates/ch2.nii.gz)
set_tests_properties(independent_reader_ch2 PROPERTIES FIXTURES_REQUIRED ch2_store TIMEOUT 300)
