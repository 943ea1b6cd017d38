cmake_minimum_required(VERSION 3.24)
project(brickray VERSION 0.1.0 LANGUAGES C CXX)

option(BRICKRAY_BUILD_TESTS "Build the test suite" ON)
option(BRICKRAY_BUILD_BENCHMARKS "Build benchmarks" OFF)
option(BRICKRAY_SANITIZE "Sanitizer set: '', address (ASan+UBSan) or thread" "")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
  set(CMAKE_C_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

if(BRICKRAY_SANITIZE STREQUAL "address")
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
elseif(BRICKRAY_SANITIZE STREQUAL "thread")
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()

add_compile_options(-Wall -Wextra -Wno-unused-parameter)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_SOURCE_DIR}/cmake)
include(BrickrayDependencies)

if(BRICKRAY_BUILD_TESTS)
  enable_testing()
  include(GoogleTest)
endif()

add_subdirectory(ingest)
add_subdirectory(tools)
if(BRICKRAY_BUILD_TESTS)
  add_subdirectory(tests)
endif()
