# Cross-module tests: the CLI end to end on real data (Colin27 from mricron-data), bad inputs,
# crash safety and corruption detection.
add_executable(cli_tests cli_test.cpp cli_defects_test.cpp cli_movie_test.cpp cli_interop_test.cpp
  cli_hybrid_test.cpp levelset_fixture.cpp)
target_link_libraries(cli_tests PRIVATE brickray_ingest brickray_render GTest::gtest_main NIFTI::niftiio
  GDCM::gdcm OpenVDB::openvdb)
target_compile_definitions(cli_tests PRIVATE BRICKRAY_EXE="$<TARGET_FILE:brickray>"
  BRICKRAY_TEMPLATES="/usr/share/mricron/templates")
add_dependencies(cli_tests brickray)
gtest_discover_tests(cli_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300 ENVIRONMENT XDG_RUNTIME_DIR=/tmp)

# The format spec is sufficient: an independent Python reader written from FORMAT.md decodes a
# store of Colin27 and checks it against nibabel's reading of the NIfTI.
add_test(NAME store_fixture_ch2
  COMMAND brickray ingest /usr/share/mricron/templates/ch2.nii.gz -o ${CMAKE_CURRENT_BINARY_DIR}/fixture_ch2.brk --force -q --compress zstd)
set_tests_properties(store_fixture_ch2 PROPERTIES FIXTURES_SETUP ch2_store)
add_test(NAME independent_reader_ch2
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/independent_reader.py
          ${CMAKE_CURRENT_BINARY_DIR}/fixture_ch2.brk /usr/share/mricron/templates/ch2.nii.gz)
set_tests_properties(independent_reader_ch2 PROPERTIES FIXTURES_REQUIRED ch2_store TIMEOUT 300)
# The same for Blosc-coded bricks (byte shuffle + LZ4, decoded by python-blosc) of 16-bit voxels
# in several levels of 16^3 bricks.
add_test(NAME independent_reader_blosc_uint16
  COMMAND bash -c "set -e; d=${CMAKE_CURRENT_BINARY_DIR}/blosc_u16; mkdir -p $d; \
$<TARGET_FILE:brickray> generate 'synthetic:marschner-lobb?dims=67x53x41&dtype=uint16' -o $d/ml.nii -q; \
$<TARGET_FILE:brickray> ingest $d/ml.nii -o $d/ml.brk --brick 16 --compress blosc --force -q; \
/usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/independent_reader.py $d/ml.brk $d/ml.nii 3")
set_tests_properties(independent_reader_blosc_uint16 PROPERTIES TIMEOUT 300)

# Paging contract on a generated sparse 1024^3 store with small budgets (GPU test).
add_test(NAME store_fixture_blobs1024
  COMMAND brickray ingest "synthetic:blobs?dims=1024x1024x1024&count=3000&radius=16" -o ${CMAKE_CURRENT_BINARY_DIR}/fixture_blobs1024.brk --force -q)
set_tests_properties(store_fixture_blobs1024 PROPERTIES FIXTURES_SETUP blobs_store)
add_test(NAME paging_bench_blobs1024
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_paging_bench.py $<TARGET_FILE:brickray>
          ${CMAKE_CURRENT_BINARY_DIR}/fixture_blobs1024.brk 64 32
          $<IF:$<BOOL:${BRICKRAY_SANITIZE}>,-1,200>)
set_tests_properties(paging_bench_blobs1024 PROPERTIES FIXTURES_REQUIRED blobs_store LABELS gpu
  TIMEOUT 600 ENVIRONMENT XDG_RUNTIME_DIR=/tmp)

# The viewer under Xvfb (window, swapchain, HUD): scripted sessions on Colin27 and on the
# generated 1024^3 store; screenshots against headless renders of the same cameras; a slow
# loader (artificial delay per brick) never stalls a frame; the quad layout's slice views
# against `brickray slice`; pipelined frames equal sequential ones. X11 and the driver keep
# allocations until exit, so sanitizer builds skip the leak check for these.
set(_viewer_env XDG_RUNTIME_DIR=/tmp)
set(_viewer_delay 100)
if(BRICKRAY_SANITIZE)
  list(APPEND _viewer_env ASAN_OPTIONS=detect_leaks=0)
  set(_viewer_delay 300)
endif()
foreach(_case ch2 blobs delay quad pipeline)
  if(_case STREQUAL "blobs")
    set(_store ${CMAKE_CURRENT_BINARY_DIR}/fixture_blobs1024.brk)
    set(_fixture blobs_store)
  else()
    set(_store ${CMAKE_CURRENT_BINARY_DIR}/fixture_ch2.brk)
    set(_fixture ch2_store)
  endif()
  add_test(NAME viewer_${_case}
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_viewer.py $<TARGET_FILE:brickray>
            ${CMAKE_CURRENT_BINARY_DIR}/viewer_${_case} ${_case} ${_store} ${_viewer_delay})
  set_tests_properties(viewer_${_case} PROPERTIES FIXTURES_REQUIRED ${_fixture} LABELS gpu
    TIMEOUT 600 ENVIRONMENT "${_viewer_env}")
endforeach()

# The error-against-time benchmark end to end, small: outputs exist, every knob is swept,
# errors are finite and ordered as they must be, the Pareto front is consistent.
add_test(NAME bench_error_time_ch2
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_error_time.py $<TARGET_FILE:brickray>
          ${CMAKE_CURRENT_BINARY_DIR}/fixture_ch2.brk ${CMAKE_CURRENT_BINARY_DIR}/error_time_ch2)
set_tests_properties(bench_error_time_ch2 PROPERTIES FIXTURES_REQUIRED ch2_store LABELS gpu
  TIMEOUT 600 ENVIRONMENT XDG_RUNTIME_DIR=/tmp)

# The layers read top to bottom (tools -> render -> paging -> (ingest, vk) -> core): no include
# points up a layer; the self-test shows the check finds one.
add_test(NAME include_layers_self_test
  COMMAND /usr/bin/python3 ${CMAKE_SOURCE_DIR}/tools/check_layers.py --self-test)
add_test(NAME include_layers COMMAND /usr/bin/python3 ${CMAKE_SOURCE_DIR}/tools/check_layers.py
  ${CMAKE_SOURCE_DIR})

# Mutual-information registration against known motions of Colin27 (rigid; a synthetic second
# modality; a scaling with 9 dof) and ch2better against ch2 (published aligned).
add_test(NAME registration_ch2
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_registration.py $<TARGET_FILE:brickray>
          ${CMAKE_CURRENT_BINARY_DIR}/registration_ch2)
set_tests_properties(registration_ch2 PROPERTIES TIMEOUT 600)

# brickray slice against nibabel + numpy trilinear resampling of the same planes (axial,
# coronal, sagittal, oblique) at level 0: within 1/255.
add_test(NAME slice_against_numpy
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_slice.py $<TARGET_FILE:brickray>
          ${CMAKE_CURRENT_BINARY_DIR}/slice_against_numpy)
set_tests_properties(slice_against_numpy PROPERTIES TIMEOUT 300)

# Distributed rendering: mpirun -np 1, 2, 4 against one process (ch2better; the sparse 1024^3
# blobs; a thin opaque sheet on a split plane), bytes read per rank, and rank faults.
if(BRICKRAY_HAVE_MPI)
  add_test(NAME mpi_render
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_mpi.py $<TARGET_FILE:brickray>
            ${MPIEXEC_PROGRAM} ${CMAKE_CURRENT_BINARY_DIR}/mpi_render
            /usr/share/mricron/templates/ch2better.nii.gz
            ${CMAKE_CURRENT_BINARY_DIR}/fixture_blobs1024.brk)
  set_tests_properties(mpi_render PROPERTIES FIXTURES_REQUIRED blobs_store LABELS gpu
    TIMEOUT 900 ENVIRONMENT XDG_RUNTIME_DIR=/tmp)
  # Distributed ingest: mpirun -np 2, 3, 4 writes the one-process store byte for byte (every
  # dtype, codecs, one-brick and two-level volumes), each rank reads its share, faults clean up.
  add_test(NAME mpi_ingest
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_mpi_ingest.py
            $<TARGET_FILE:brickray> ${MPIEXEC_PROGRAM} ${CMAKE_CURRENT_BINARY_DIR}/mpi_ingest
            /usr/share/mricron/templates)
  set_tests_properties(mpi_ingest PROPERTIES TIMEOUT 300)
endif()
