# ctest install_consumer: installs the build tree into a fresh prefix, then configures, builds and runs the
# consumer project of this folder against it (find_package(osteomap) the way a user's project does).
#   cmake -DBUILD_DIR=<osteomap build> -DSOURCE_DIR=<this folder> -DWORK_DIR=<scratch folder>
#         [-DGENERATOR=<generator>] [-DCXX_COMPILER=<compiler>] [-DBUILD_TYPE=Release] -P run_install_test.cmake
foreach(var BUILD_DIR SOURCE_DIR WORK_DIR)
  if(NOT DEFINED ${var} OR "${${var}}" STREQUAL "")
    message(FATAL_ERROR "run_install_test.cmake: -D${var}=... is required")
  endif()
endforeach()
if(NOT BUILD_TYPE)
  set(BUILD_TYPE Release)
endif()

set(prefix "${WORK_DIR}/prefix")
set(consumer_build "${WORK_DIR}/build")
file(REMOVE_RECURSE "${WORK_DIR}")
file(MAKE_DIRECTORY "${WORK_DIR}")

function(run_step what)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "install_consumer: ${what} failed (${rc}):\n${out}\n${err}")
  endif()
  set(step_output "${out}" PARENT_SCOPE)
endfunction()

# 1. Install (Release configuration for multi-config generators).
run_step("cmake --install" "${CMAKE_COMMAND}" --install "${BUILD_DIR}" --prefix "${prefix}" --config ${BUILD_TYPE})
if(NOT EXISTS "${prefix}/lib/cmake/osteomap/osteomapConfig.cmake" AND
   NOT EXISTS "${prefix}/lib64/cmake/osteomap/osteomapConfig.cmake")
  file(GLOB_RECURSE found "${prefix}/*osteomapConfig.cmake")
  if(NOT found)
    message(FATAL_ERROR "install_consumer: no osteomapConfig.cmake under ${prefix}")
  endif()
endif()

# The program is installed too and runs from the prefix.
run_step("running the installed osteomap --version" "${prefix}/bin/osteomap" --version)
if(NOT step_output MATCHES "^osteomap [0-9]")
  message(FATAL_ERROR "install_consumer: unexpected output of osteomap --version: ${step_output}")
endif()

# 2. Configure the consumer against the prefix only (no package registry, no build tree).
set(configure_args -S "${SOURCE_DIR}" -B "${consumer_build}" "-DCMAKE_PREFIX_PATH=${prefix}"
    "-DCMAKE_BUILD_TYPE=${BUILD_TYPE}" -DCMAKE_FIND_USE_PACKAGE_REGISTRY=OFF)
if(GENERATOR)
  list(APPEND configure_args -G "${GENERATOR}")
endif()
if(CXX_COMPILER)
  list(APPEND configure_args "-DCMAKE_CXX_COMPILER=${CXX_COMPILER}")
endif()
run_step("configuring the consumer" "${CMAKE_COMMAND}" ${configure_args})
file(READ "${consumer_build}/CMakeCache.txt" cache)
string(REGEX MATCH "osteomap_DIR:PATH=[^\n]*" osteomap_dir "${cache}")
message(STATUS "install_consumer: ${osteomap_dir}")
string(FIND "${osteomap_dir}" "osteomap_DIR:PATH=${prefix}/" at)
if(NOT at EQUAL 0)
  message(FATAL_ERROR "install_consumer: the consumer found osteomap outside the prefix: ${osteomap_dir}")
endif()

# 3. Build and run it.
run_step("building the consumer" "${CMAKE_COMMAND}" --build "${consumer_build}" --config ${BUILD_TYPE})
set(exe "${consumer_build}/osteomap_consumer")
if(NOT EXISTS "${exe}")
  set(exe "${consumer_build}/${BUILD_TYPE}/osteomap_consumer")
endif()
run_step("running the consumer" "${exe}")
message(STATUS "${step_output}")
if(NOT step_output MATCHES "faces, closed")
  message(FATAL_ERROR "install_consumer: unexpected output: ${step_output}")
endif()
file(REMOVE_RECURSE "${WORK_DIR}")
