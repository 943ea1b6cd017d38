# Cross-module tests: the CLI end to end on real data (Colin27 from mricron-data), bad inputs,
# crash safety and corruption detection.
add_executable(cli_tests cli_test.cpp)
target_link_libraries(cli_tests PRIVATE brickray_ingest GTest::gtest_main NIFTI::niftiio)
target_compile_definitions(cli_tests PRIVATE BRICKRAY_EXE="$<TARGET_FILE:brickray>"
  BRICKRAY_TEMPLATES="/usr/share/mricron/templates")
add_dependencies(cli_tests brickray)
gtest_discover_tests(cli_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
