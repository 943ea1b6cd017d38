# brickray_paging: store-backed brick provider, host brick cache, loader threads.
# Depends on brickray_ingest only (the GPU pool arrives with render/vk).
add_library(brickray_paging STATIC brick_provider.cpp host_cache.cpp brick_loader.cpp
  coarse_pin.cpp)
target_include_directories(brickray_paging PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(brickray_paging PUBLIC brickray_ingest Threads::Threads)

if(BRICKRAY_BUILD_TESTS)
  add_executable(paging_tests host_cache_test.cpp brick_loader_test.cpp store_paging_test.cpp)
  target_link_libraries(paging_tests PRIVATE brickray_paging GTest::gtest_main)
  gtest_discover_tests(paging_tests DISCOVERY_TIMEOUT 60)
endif()
