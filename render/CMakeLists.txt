# brickray_render: transfer functions, render settings, the GPU octree raycaster, the CPU
# double-precision reference renderer and image output.
add_library(brickray_render STATIC transfer_function.cpp render_settings.cpp raycaster.cpp
  reference.cpp image_io.cpp labels.cpp fusion.cpp tiles.cpp diagnostics.cpp
  pass_resources.cpp camera.cpp fusion_reference.cpp viewer_script.cpp tf_formats.cpp colormaps.cpp annotations.cpp slice.cpp
  slice_views.cpp registration.cpp mesh.cpp mesh_io.cpp mesh_layers.cpp mesh_trace.cpp decompose.cpp)
target_include_directories(brickray_render PUBLIC ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR})
target_link_libraries(brickray_render PUBLIC brickray_paging
  PRIVATE OpenImageIO::OpenImageIO OpenVDB::openvdb nlohmann_json::nlohmann_json assimp::assimp)
target_compile_options(brickray_render PRIVATE -Wno-missing-field-initializers)
add_dependencies(brickray_render brickray_shaders)

# brickray_viewer: the streaming viewer (window, HUD, panel, scripts); links GLFW and ImGui.
add_library(brickray_viewer STATIC viewer.cpp viewer_ui.cpp)
target_link_libraries(brickray_viewer PUBLIC brickray_render brickray_window
  PRIVATE nlohmann_json::nlohmann_json)
target_compile_options(brickray_viewer PRIVATE -Wno-missing-field-initializers)

if(BRICKRAY_BUILD_TESTS)
  # A GPU test executable over brickray_render (runs on lavapipe when there is no GPU).
  function(brickray_render_test name)
    add_executable(${name} ${ARGN})
    target_link_libraries(${name} PRIVATE brickray_render GTest::gtest_main)
    target_compile_options(${name} PRIVATE -Wno-missing-field-initializers)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60
      PROPERTIES LABELS gpu TIMEOUT 900 ENVIRONMENT XDG_RUNTIME_DIR=/tmp)
  endfunction()
  brickray_render_test(render_tests raycaster_test.cpp fault_test.cpp image_io_test.cpp)
  # CPU-only unit tests of the settings, transfer functions and label tables (no device).
  add_executable(render_settings_tests render_settings_test.cpp transfer_function_test.cpp
    labels_test.cpp viewer_script_test.cpp tf_formats_test.cpp colormaps_test.cpp
    annotations_test.cpp decompose_test.cpp slice_views_test.cpp mesh_test.cpp)
  target_link_libraries(render_settings_tests PRIVATE brickray_render GTest::gtest_main)
  gtest_discover_tests(render_settings_tests DISCOVERY_TIMEOUT 60)
  brickray_render_test(stability_tests stability_test.cpp)
  brickray_render_test(fusion_tests fusion_test.cpp)
  brickray_render_test(lighting_tests lighting_test.cpp)
  brickray_render_test(hybrid_tests hybrid_test.cpp)
endif()
