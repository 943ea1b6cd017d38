# brickray_cli: the subcommands, their shared scene options and the scene renderer; linked by
# the brickray executable and by the Python module (which takes the same scene options).
add_library(brickray_cli STATIC cmd_ingest.cpp cmd_store.cpp cmd_bench.cpp cmd_bench_render.cpp
  cmd_bench_fusion.cpp cmd_bench_error.cpp plot.cpp cmd_render.cpp cmd_view.cpp cmd_movie.cpp
  cmd_tf.cpp cmd_slice.cpp cmd_register.cpp cmd_mesh.cpp scene.cpp scene_render.cpp flags.cpp)
target_link_libraries(brickray_cli PUBLIC brickray_ingest brickray_paging brickray_render
  brickray_viewer CLI11::CLI11 nlohmann_json::nlohmann_json)
target_compile_options(brickray_cli PRIVATE -Wno-missing-field-initializers)
if(BRICKRAY_HAVE_MPI)
  target_sources(brickray_cli PRIVATE distributed.cpp)
  target_link_libraries(brickray_cli PUBLIC IceT::IceT)
  target_compile_definitions(brickray_cli PUBLIC BRICKRAY_HAVE_MPI=1 PRIVATE OMPI_SKIP_MPICXX=1
    MPICH_SKIP_MPICXX=1)
endif()

add_executable(brickray main.cpp)
target_link_libraries(brickray PRIVATE brickray_cli)
