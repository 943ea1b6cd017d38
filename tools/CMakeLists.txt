add_executable(brickray main.cpp cmd_ingest.cpp cmd_store.cpp cmd_bench.cpp cmd_bench_render.cpp cmd_bench_fusion.cpp cmd_bench_error.cpp plot.cpp cmd_render.cpp cmd_view.cpp cmd_movie.cpp cmd_tf.cpp scene.cpp)
target_link_libraries(brickray PRIVATE brickray_ingest brickray_paging brickray_render brickray_viewer CLI11::CLI11 nlohmann_json::nlohmann_json)
target_compile_options(brickray PRIVATE -Wno-missing-field-initializers)
