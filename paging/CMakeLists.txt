# brickray_paging: store-backed brick provider, host brick cache, loader threads, the GPU
# brick and node pools. Depends on brickray_ingest and brickray_vk (and core through them).
add_library(brickray_paging STATIC brick_provider.cpp host_cache.cpp brick_loader.cpp
  coarse_pin.cpp gpu_pager.cpp budget_split.cpp)
target_include_directories(brickray_paging PUBLIC ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR})
target_link_libraries(brickray_paging PUBLIC brickray_ingest brickray_vk Threads::Threads)
target_compile_options(brickray_paging PRIVATE -Wno-missing-field-initializers)
add_dependencies(brickray_paging brickray_shaders)

if(BRICKRAY_BUILD_TESTS)
  add_executable(paging_tests host_cache_test.cpp brick_loader_test.cpp store_paging_test.cpp
    budget_split_test.cpp)
  target_link_libraries(paging_tests PRIVATE brickray_paging GTest::gtest_main)
  gtest_discover_tests(paging_tests DISCOVERY_TIMEOUT 60 TEST_FILTER -GpuPaging.*)
  add_executable(gpu_paging_tests gpu_pager_test.cpp)
  target_link_libraries(gpu_paging_tests PRIVATE brickray_paging GTest::gtest_main)
  target_compile_options(gpu_paging_tests PRIVATE -Wno-missing-field-initializers)
  gtest_discover_tests(gpu_paging_tests DISCOVERY_TIMEOUT 60
    PROPERTIES LABELS gpu TIMEOUT 600 ENVIRONMENT XDG_RUNTIME_DIR=/tmp)
endif()
