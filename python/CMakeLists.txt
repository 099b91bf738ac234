# The Python module `osteomap` (pybind11 from Debian: pybind11-dev, python3-pybind11): numpy in, numpy out.
# Built into ${PROJECT_BINARY_DIR}/python (PYTHONPATH=build/python), installed by `cmake --install` into
# <prefix>/lib/python3.X/dist-packages, where Debian's python3 finds it for prefix /usr/local.
#
# The interpreter: -DPython_EXECUTABLE=..., else Debian's /usr/bin/python3 when present (a python3 earlier on
# PATH, e.g. pyenv's, may lack numpy), else the first python3 found.
if(NOT Python_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "Python interpreter of the osteomap module")
endif()
set(PYBIND11_FINDPYTHON ON)
find_package(Python COMPONENTS Interpreter Development.Module)
if(NOT Python_FOUND)
  message(STATUS "Python development files not found (apt-get install python3-dev): no Python module")
  return()
endif()
find_package(pybind11 2.6 CONFIG QUIET)
if(NOT pybind11_FOUND)
  message(STATUS "pybind11 not found (apt-get install pybind11-dev): no Python module")
  return()
endif()
message(STATUS "Python module osteomap for ${Python_EXECUTABLE} (pybind11 ${pybind11_VERSION})")
file(GLOB _py_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
# NO_EXTRAS: no link-time optimisation (a minute of serial link on 2 cores for glue code).
pybind11_add_module(osteomap_python MODULE NO_EXTRAS ${_py_srcs})
set_target_properties(osteomap_python PROPERTIES OUTPUT_NAME osteomap
  LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/python)
target_link_libraries(osteomap_python PRIVATE osteomap::io osteomap::algorithms osteomap::core
  CGAL::CGAL TBB::tbb)
osteomap_warnings(osteomap_python)
# The bindings convert and copy arrays; the methods they call are in the -O3 libraries.
target_compile_options(osteomap_python PRIVATE $<$<CONFIG:Release>:-O1>)
osteomap_mesh_pch(osteomap_python <pybind11/pybind11.h> <pybind11/numpy.h> <pybind11/stl.h>)
set(OSTEOMAP_PYTHON_MODULE_DIR ${PROJECT_BINARY_DIR}/python PARENT_SCOPE)
set(OSTEOMAP_PYTHON_EXECUTABLE ${Python_EXECUTABLE} PARENT_SCOPE)
install(TARGETS osteomap_python
  LIBRARY DESTINATION lib/python3.${Python_VERSION_MINOR}/dist-packages)
