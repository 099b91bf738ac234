cmake_minimum_required(VERSION 3.18)
project(osteomap VERSION 0.1.0 DESCRIPTION "Bone surfaces and texture mapping from CT/MRI" LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(OSTEOMAP_BUILD_TESTS "Build the Catch2 test suite" ON)
option(OSTEOMAP_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(OSTEOMAP_WERROR "Treat warnings as errors" OFF)
option(OSTEOMAP_BUILD_PYTHON "Build the Python module (when pybind11 and the Python headers are found)" ON)

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(TBB REQUIRED)
find_package(CGAL REQUIRED)
include(CGAL_TBB_support)
include(cmake/osteomapNifti.cmake)
include(cmake/osteomapGdcm.cmake)
find_package(nlohmann_json REQUIRED)
find_package(CLI11 REQUIRED)
# libcrypto (Debian libssl-dev) for the sha256 of the inputs in every summary.json (io/provenance.h).
find_package(OpenSSL REQUIRED COMPONENTS Crypto)

# Warnings for our own targets only (no global flags).
function(osteomap_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wno-unused-parameter)
  if(OSTEOMAP_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()

# A precompiled header of CGAL's kernel and Surface_mesh for the sources that parse them (those that include
# CGAL, core/mesh.h or an internal header built on it: 22 of the 58 library and program sources, and the
# CGAL-heavy tests): each then loads the parsed headers instead of parsing them again (~5 s of CPU per source
# here). The light sources skip it (loading costs more than they parse). Off by default under a compiler
# launcher such as ccache, which does not cache PCH builds without extra configuration.
if(CMAKE_CXX_COMPILER_LAUNCHER)
  set(_osteomap_pch_default OFF)
else()
  set(_osteomap_pch_default ON)
endif()
option(OSTEOMAP_PCH "Precompiled CGAL headers for the CGAL-heavy sources" ${_osteomap_pch_default})
set(OSTEOMAP_MESH_SOURCE_REGEX
  "CGAL/|osteomap/core/mesh\\.h|internal/(mesh_measures|surface_arrays|texture_mapper|vertex_normals)\\.h")
function(osteomap_mesh_pch target)
  if(NOT OSTEOMAP_PCH)
    return()
  endif()
  target_precompile_headers(${target} PRIVATE ${ARGN}
    <CGAL/Exact_predicates_inexact_constructions_kernel.h> <CGAL/Surface_mesh.h>)
  get_target_property(srcs ${target} SOURCES)
  foreach(src IN LISTS srcs)
    if(NOT src MATCHES "\\.cpp$")
      continue()
    endif()
    set(text "")
    if(NOT src MATCHES "/generated/")
      file(READ ${src} text)
    endif()
    if(src MATCHES "main\\.cpp$" OR NOT text MATCHES "${OSTEOMAP_MESH_SOURCE_REGEX}")
      set_source_files_properties(${src} TARGET_DIRECTORY ${target} PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
    endif()
  endforeach()
endfunction()

# One library per module; sources are every .cpp of the module's src/ folder.
function(osteomap_module name)
  cmake_parse_arguments(M "" "" "PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  file(GLOB_RECURSE srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${name}/src/*.cpp)
  add_library(osteomap_${name} ${srcs})
  add_library(osteomap::${name} ALIAS osteomap_${name})
  set_target_properties(osteomap_${name} PROPERTIES EXPORT_NAME ${name} POSITION_INDEPENDENT_CODE ON)
  target_compile_features(osteomap_${name} PUBLIC cxx_std_17)
  target_include_directories(osteomap_${name} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/${name}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
    PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/${name}/src)
  target_link_libraries(osteomap_${name} PUBLIC ${M_PUBLIC_DEPS} PRIVATE ${M_PRIVATE_DEPS})
  osteomap_warnings(osteomap_${name})
  install(DIRECTORY ${name}/include/osteomap DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
endfunction()

osteomap_module(core PUBLIC_DEPS Eigen3::Eigen PRIVATE_DEPS TBB::tbb)
# Layers: core ← algorithms (the methods, on data in memory) ← io (files, reports, the commands' jobs) ← cli.
osteomap_module(algorithms PUBLIC_DEPS osteomap::core
  PRIVATE_DEPS CGAL::CGAL CGAL::TBB_support TBB::tbb nlohmann_json::nlohmann_json)
osteomap_module(io PUBLIC_DEPS osteomap::algorithms osteomap::core
  PRIVATE_DEPS CGAL::CGAL osteomap_niftilib osteomap_gdcm nlohmann_json::nlohmann_json TBB::tbb OpenSSL::Crypto)
target_compile_definitions(osteomap_core PUBLIC OSTEOMAP_VERSION="${PROJECT_VERSION}")
osteomap_mesh_pch(osteomap_algorithms)
osteomap_mesh_pch(osteomap_io)
# The build's version record for summary.json (io/provenance.h): `git describe --always --dirty` of the
# source folder, PROJECT_VERSION outside a git checkout. One generated source of osteomap_io, re-made at every
# build by a script that rewrites it only when its text changes: a new commit recompiles that one file, not
# every user of a -D.
set(OSTEOMAP_VERSION_CPP ${CMAKE_CURRENT_BINARY_DIR}/generated/osteomap_version.cpp)
set(_osteomap_version_args -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR} -DOUTPUT=${OSTEOMAP_VERSION_CPP}
  -DPROJECT_VERSION=${PROJECT_VERSION} "-DCOMPILER=${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER_VERSION}")
execute_process(COMMAND ${CMAKE_COMMAND} ${_osteomap_version_args} -DBUILD_TYPE=${CMAKE_BUILD_TYPE}
  -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/osteomapVersion.cmake)
add_custom_target(osteomap_version
  COMMAND ${CMAKE_COMMAND} ${_osteomap_version_args} -DBUILD_TYPE=$<CONFIG>
          -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/osteomapVersion.cmake
  BYPRODUCTS ${OSTEOMAP_VERSION_CPP} VERBATIM)
target_sources(osteomap_io PRIVATE ${OSTEOMAP_VERSION_CPP})
add_dependencies(osteomap_io osteomap_version)

# The interactive report (io/report_html.h): the page's HTML/CSS/JS from io/src/report_assets/ embedded at
# build time, and three.js, inlined into each report at write time, found here (Debian libjs-three or npm's
# three); OSTEOMAP_THREE_JS in the environment overrides it at run time.
set(_report_assets ${CMAKE_CURRENT_SOURCE_DIR}/io/src/report_assets)
set(_report_assets_cpp ${CMAKE_CURRENT_BINARY_DIR}/generated/report_assets.cpp)
add_custom_command(OUTPUT ${_report_assets_cpp}
  COMMAND ${CMAKE_COMMAND} -DASSETS=${_report_assets} -DOUT=${_report_assets_cpp}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_report_assets.cmake
  DEPENDS ${_report_assets}/report.html ${_report_assets}/report.css ${_report_assets}/report.js ${_report_assets}/report_cohort.js
          ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_report_assets.cmake
  COMMENT "Embedding the report's HTML, CSS and JS")
target_sources(osteomap_io PRIVATE ${_report_assets_cpp})
find_file(OSTEOMAP_THREE_JS three.min.js
  PATHS /usr/share/javascript/three /usr/lib/node_modules/three/build /usr/local/lib/node_modules/three/build
  DOC "three.js (three.min.js) inlined into osteomap's HTML reports" NO_DEFAULT_PATH)
if(NOT OSTEOMAP_THREE_JS)
  message(WARNING "three.min.js not found (apt-get install libjs-three): osteomap report will need OSTEOMAP_THREE_JS")
  set(_three_default /usr/share/javascript/three/three.min.js)
else()
  set(_three_default ${OSTEOMAP_THREE_JS})
endif()
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/io/src/report_html.cpp PROPERTIES
  COMPILE_DEFINITIONS "OSTEOMAP_THREE_JS_DEFAULT=\"${_three_default}\"")
target_link_libraries(osteomap_io PRIVATE ZLIB::ZLIB)
if(TARGET osteomap_libdeflate)
  target_link_libraries(osteomap_io PRIVATE osteomap_libdeflate)
  target_compile_definitions(osteomap_io PRIVATE OSTEOMAP_HAVE_LIBDEFLATE=1)
else()
  message(STATUS "libdeflate not found (apt-get install libdeflate-dev): .nii.gz files are inflated by zlib")
endif()

# Command-line program.
file(GLOB cli_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli/*.cpp)
add_executable(osteomap ${cli_srcs})
target_link_libraries(osteomap PRIVATE osteomap::io osteomap::algorithms osteomap::core CLI11::CLI11
  CGAL::CGAL TBB::tbb)
osteomap_warnings(osteomap)
# cli/ as one translation unit: every cmd_*.cpp includes CLI11, whose header alone costs ~6 s per translation
# unit at -O3 (its validators are objects with constructors, compiled into each); one unit compiles the 11
# sources in 41 s instead of 133 s of CPU. The sources are written to allow it (no clashing names in their
# anonymous namespaces). OFF: one unit per source, with the CGAL precompiled header.
option(OSTEOMAP_UNITY_CLI "Compile cli/ as one translation unit" ON)
if(OSTEOMAP_UNITY_CLI)
  set_target_properties(osteomap PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 0)
else()
  osteomap_mesh_pch(osteomap)
endif()

# Installable package: find_package(osteomap) gives osteomap::core, osteomap::io, osteomap::algorithms.
install(TARGETS osteomap_core osteomap_io osteomap_algorithms EXPORT osteomapTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(TARGETS osteomap RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(EXPORT osteomapTargets NAMESPACE osteomap:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/osteomap)
configure_package_config_file(cmake/osteomapConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/osteomapConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/osteomap)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/osteomapConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES cmake/osteomapNifti.cmake cmake/osteomapGdcm.cmake ${CMAKE_CURRENT_BINARY_DIR}/osteomapConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/osteomapConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/osteomap)

if(OSTEOMAP_BUILD_PYTHON)
  add_subdirectory(python)
endif()
if(OSTEOMAP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(OSTEOMAP_BUILD_BENCH)
  add_subdirectory(bench)
endif()
option(OSTEOMAP_BUILD_FUZZ "Build the fuzz targets of fuzz/ (libFuzzer with clang, replay programs otherwise)" OFF)
if(OSTEOMAP_BUILD_FUZZ)
  add_subdirectory(fuzz)
endif()
