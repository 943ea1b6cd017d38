# brickray_ingest: readers, pyramid builder, brick store format. Knows nothing of Vulkan.
add_library(brickray_ingest STATIC
  types.cpp file_io.cpp volume_source.cpp raster_source.cpp
  nifti_reader.cpp nrrd_reader.cpp tiff_reader.cpp vdb_reader.cpp synthetic_source.cpp
  open_source.cpp store_format.cpp brick_codec.cpp brick_index.cpp brick_layout.cpp
  store_reader.cpp pyramid_builder.cpp volume_writer.cpp vdb_writer.cpp zarr_reader.cpp
  dicom_reader.cpp)
target_include_directories(brickray_ingest PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(brickray_ingest
  PUBLIC brickray_core fmt::fmt TBB::tbb
  PRIVATE OpenVDB::openvdb OpenImageIO::OpenImageIO NIFTI::niftiio Teem::teem
          nlohmann_json::nlohmann_json zstd::libzstd_shared PkgConfig::LZ4 PkgConfig::XXHASH
          ZLIB::ZLIB Threads::Threads blosc GDCM::gdcm)

if(BRICKRAY_BUILD_TESTS)
  add_executable(ingest_tests types_test.cpp brick_codec_test.cpp pyramid_builder_test.cpp
                 readers_test.cpp zarr_test.cpp dicom_test.cpp file_io_test.cpp)
  target_link_libraries(ingest_tests PRIVATE brickray_ingest GTest::gtest_main
                        NIFTI::niftiio Teem::teem OpenImageIO::OpenImageIO OpenVDB::openvdb
                        nlohmann_json::nlohmann_json zstd::libzstd_shared ZLIB::ZLIB blosc GDCM::gdcm)
  gtest_discover_tests(ingest_tests DISCOVERY_TIMEOUT 60)
endif()
