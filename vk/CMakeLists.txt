# brickray_vk: the thin RAII layer over Vulkan; the only code that calls vk*. It depends on
# nothing of ours but core/, so paging (GPU brick pool) and render can both use it.
add_library(brickray_vk STATIC context.cpp buffer.cpp image.cpp pipeline.cpp command.cpp
  raster.cpp)
target_include_directories(brickray_vk PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(brickray_vk PUBLIC brickray_core Vulkan::Vulkan fmt::fmt)
target_compile_options(brickray_vk PRIVATE -Wno-missing-field-initializers)

# brickray_window: a GLFW window with a Vulkan swapchain and the Dear ImGui overlay (the
# viewer); separate so headless code never links GLFW.
find_package(glfw3 3.3 CONFIG REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(IMGUI REQUIRED IMPORTED_TARGET imgui)
add_library(brickray_window STATIC window.cpp)
target_link_libraries(brickray_window PUBLIC brickray_vk glfw PkgConfig::IMGUI)
target_compile_options(brickray_window PRIVATE -Wno-missing-field-initializers)
