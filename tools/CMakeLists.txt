add_executable(brickray main.cpp cmd_ingest.cpp cmd_store.cpp)
target_link_libraries(brickray PRIVATE brickray_ingest CLI11::CLI11 nlohmann_json::nlohmann_json)
