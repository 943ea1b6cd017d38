# Finds every third-party dependency and normalises it into an imported target.
# All of these come from Debian 12 packages installed by tools/setup.sh.
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
find_package(ZLIB REQUIRED)
find_package(TBB CONFIG REQUIRED)
find_package(fmt CONFIG REQUIRED)
find_package(nlohmann_json CONFIG REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(zstd CONFIG REQUIRED)
# niftilib: Debian's NIFTIConfig.cmake names /usr/lib/libznz.so.3.0.0, which the package
# installs under the multiarch folder instead; make the targets by hand.
find_library(NIFTIIO_LIBRARY niftiio REQUIRED)
find_library(ZNZ_LIBRARY znz REQUIRED)
find_path(NIFTI_INCLUDE_DIR nifti/nifti1_io.h REQUIRED)
add_library(NIFTI::niftiio SHARED IMPORTED)
set_target_properties(NIFTI::niftiio PROPERTIES IMPORTED_LOCATION ${NIFTIIO_LIBRARY}
  INTERFACE_INCLUDE_DIRECTORIES "${NIFTI_INCLUDE_DIR};${NIFTI_INCLUDE_DIR}/nifti" INTERFACE_LINK_LIBRARIES "${ZNZ_LIBRARY};ZLIB::ZLIB;m")

# OpenVDB: Debian ships only a Find module, which hard-requires Boost iostreams
# (libboost-iostreams-dev, installed by setup.sh). See shared/PLATFORM.md section 4.
list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB)
find_package(OpenVDB REQUIRED)

# Assimp (libassimp-dev): reads the meshes of hybrid renders (OBJ, PLY, STL, glTF...). Its
# Debian config names draco::draco and minizip without defining them: give them the libraries.
find_package(assimp CONFIG REQUIRED)
foreach(_dep draco::draco minizip)
  if(NOT TARGET ${_dep})
    add_library(${_dep} INTERFACE IMPORTED)
  endif()
endforeach()
find_library(BRICKRAY_DRACO_LIB draco)
find_library(BRICKRAY_MINIZIP_LIB minizip)
if(BRICKRAY_DRACO_LIB)
  set_target_properties(draco::draco PROPERTIES INTERFACE_LINK_LIBRARIES ${BRICKRAY_DRACO_LIB})
endif()
if(BRICKRAY_MINIZIP_LIB)
  set_target_properties(minizip PROPERTIES INTERFACE_LINK_LIBRARIES ${BRICKRAY_MINIZIP_LIB})
endif()

# OpenImageIO: the config package names /usr/include/opencv4 even when it does not
# exist (Debian packaging bug); drop include directories that are not there.
find_package(OpenImageIO CONFIG REQUIRED)
foreach(_prop INTERFACE_INCLUDE_DIRECTORIES INTERFACE_SYSTEM_INCLUDE_DIRECTORIES)
  get_target_property(_dirs OpenImageIO::OpenImageIO ${_prop})
  if(_dirs)
    set(_keep "")
    foreach(_d ${_dirs})
      if(EXISTS "${_d}")
        list(APPEND _keep "${_d}")
      endif()
    endforeach()
    set_target_properties(OpenImageIO::OpenImageIO PROPERTIES ${_prop} "${_keep}")
  endif()
endforeach()

# Libraries without CMake packages.
pkg_check_modules(LZ4 REQUIRED IMPORTED_TARGET liblz4)
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)
find_library(TEEM_LIBRARY teem REQUIRED)
find_path(TEEM_INCLUDE_DIR teem/nrrd.h REQUIRED)
add_library(Teem::teem SHARED IMPORTED)
set_target_properties(Teem::teem PROPERTIES IMPORTED_LOCATION ${TEEM_LIBRARY}
  INTERFACE_INCLUDE_DIRECTORIES ${TEEM_INCLUDE_DIR})

# GDCM (DICOM): its config package drags in VTK settings; link the libraries directly.
find_path(GDCM_INCLUDE_DIR gdcmImageReader.h PATH_SUFFIXES gdcm-3.0 REQUIRED)
add_library(GDCM::gdcm INTERFACE IMPORTED)
set(_gdcm_libs "")
foreach(_l gdcmMSFF gdcmIOD gdcmDSED gdcmDICT gdcmCommon)
  find_library(_lib_${_l} ${_l} REQUIRED)
  list(APPEND _gdcm_libs ${_lib_${_l}})
endforeach()
set_target_properties(GDCM::gdcm PROPERTIES INTERFACE_INCLUDE_DIRECTORIES ${GDCM_INCLUDE_DIR}
  INTERFACE_LINK_LIBRARIES "${_gdcm_libs}")

if(BRICKRAY_BUILD_TESTS)
  find_package(GTest CONFIG REQUIRED)
endif()

# MPI and IceT (distributed rendering; optional). Debian ships IceT inside ParaView: headers in
# paraview-dev, the plain icet* C API in libvtkIceTCore/libvtkIceTMPI. Sanitizer builds go
# without (OpenMPI's start-up trips the leak checker).
set(BRICKRAY_HAVE_MPI OFF)
if(BRICKRAY_WITH_MPI AND NOT BRICKRAY_SANITIZE AND NOT BRICKRAY_BUILD_FUZZERS)
  find_package(MPI COMPONENTS C QUIET)
  find_path(ICET_INCLUDE_DIR IceTMPI.h PATH_SUFFIXES paraview-5.11/vtkicet/src/include
    paraview/vtkicet/src/include)
  find_library(ICET_CORE_LIBRARY NAMES IceTCore vtkIceTCore-pv5.11)
  find_library(ICET_MPI_LIBRARY NAMES IceTMPI vtkIceTMPI-pv5.11)
  find_program(MPIEXEC_PROGRAM NAMES mpirun mpiexec)
  if(MPI_C_FOUND AND ICET_INCLUDE_DIR AND ICET_CORE_LIBRARY AND ICET_MPI_LIBRARY AND MPIEXEC_PROGRAM)
    add_library(IceT::IceT INTERFACE IMPORTED)
    set_target_properties(IceT::IceT PROPERTIES INTERFACE_INCLUDE_DIRECTORIES ${ICET_INCLUDE_DIR}
      INTERFACE_LINK_LIBRARIES "${ICET_MPI_LIBRARY};${ICET_CORE_LIBRARY};MPI::MPI_C")
    set(BRICKRAY_HAVE_MPI ON)
    message(STATUS "Distributed rendering: MPI ${MPI_C_VERSION}, IceT ${ICET_CORE_LIBRARY}")
  else()
    message(STATUS "Distributed rendering off (install libopenmpi-dev openmpi-bin paraview-dev)")
  endif()
endif()
