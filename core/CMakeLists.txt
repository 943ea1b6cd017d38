# brickray_core: what every layer uses (errors, logging, progress, small math, Morton codes,
# byte sizes). Depends on nothing of ours.
add_library(brickray_core STATIC error.cpp log.cpp progress.cpp math.cpp bytes.cpp)
target_include_directories(brickray_core PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(brickray_core PUBLIC fmt::fmt)

if(BRICKRAY_BUILD_TESTS)
  add_executable(core_tests core_test.cpp morton_test.cpp)
  target_link_libraries(core_tests PRIVATE brickray_core GTest::gtest_main)
  gtest_discover_tests(core_tests DISCOVERY_TIMEOUT 60)
endif()
