# The Python module `brickray` (pybind11): stores, ingest (files and numpy arrays) and renders
# with the CLI's scene options. Importable from the build tree (build/python) and installed by
# `cmake --install` into the interpreter's dist-packages under the install prefix.
if(NOT Python_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3)  # Debian's, which has numpy (not a pyenv shim)
endif()
find_package(Python 3 COMPONENTS Interpreter Development.Module)
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 CONFIG)
if(NOT pybind11_FOUND OR NOT Python_FOUND)
  message(STATUS "brickray: no pybind11 or Python development files: no Python module")
  return()
endif()

pybind11_add_module(brickray_python MODULE brickray_py.cpp)
set_target_properties(brickray_python PROPERTIES OUTPUT_NAME brickray
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/python)
target_link_libraries(brickray_python PRIVATE brickray_cli)
target_compile_options(brickray_python PRIVATE -Wno-missing-field-initializers)
install(TARGETS brickray_python LIBRARY
  DESTINATION lib/python${Python_VERSION_MAJOR}.${Python_VERSION_MINOR}/dist-packages)

if(BRICKRAY_BUILD_TESTS)
  add_test(NAME python_module
    COMMAND ${Python_EXECUTABLE} -m unittest -v test_brickray
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
  set_tests_properties(python_module PROPERTIES LABELS gpu TIMEOUT 600
    ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;XDG_RUNTIME_DIR=/tmp;BRICKRAY_EXE=$<TARGET_FILE:brickray>")
endif()
