find_package(Catch2 2 REQUIRED)
include(Catch)
file(GLOB_RECURSE test_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
# For quick development builds: compile only the test files whose path matches this regex (plus main.cpp).
set(OSTEOMAP_TEST_FILTER "" CACHE STRING "Regex of test sources to build (empty = all)")
if(OSTEOMAP_TEST_FILTER)
  list(FILTER test_srcs INCLUDE REGEX "(${OSTEOMAP_TEST_FILTER})|main\\.cpp$")
endif()
add_executable(osteomap_tests ${test_srcs})
target_link_libraries(osteomap_tests PRIVATE Catch2::Catch2 osteomap::algorithms osteomap::io osteomap::core
  CGAL::CGAL CGAL::TBB_support TBB::tbb nlohmann_json::nlohmann_json osteomap_gdcm)
# Tests of internal helpers include them as "internal/<name>.h".
target_include_directories(osteomap_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/algorithms/src)
target_compile_definitions(osteomap_tests PRIVATE
  OSTEOMAP_SHARED_DATA="${PROJECT_SOURCE_DIR}/../shared/data"
  OSTEOMAP_EXE="$<TARGET_FILE:osteomap>")
add_dependencies(osteomap_tests osteomap)
osteomap_warnings(osteomap_tests)
# The test sources themselves at -O1 in Release: the library and the program they test keep -O3; what the
# test sources instantiate (oracles, brute force, mesh set-up) needs little optimisation, and -O1 compiles
# them ~25 % faster (more with the precompiled header), which is what keeps CI's build + tests + sanitizer run
# under 20 minutes on 2 cores.
target_compile_options(osteomap_tests PRIVATE $<$<CONFIG:Release>:-O1>)

# The CGAL-heavy test sources (31 of 56) share a precompiled header of Catch and CGAL's Surface_mesh
# (OSTEOMAP_PCH, ../CMakeLists.txt): about a minute and a half off the 2-core CI build (bench/README "CI timing").
osteomap_mesh_pch(osteomap_tests <catch2/catch.hpp>)
# Real-data tests print "skipped: real data … not found" (support.h) when ../shared/data is absent, the
# browser test "skipped: chromium not found" without chromium: ctest
# reports them as skipped, not passed.
#
# Test cases that share a fixture built once per process (the wrist phantom, its follow-up, the spine phantom's
# analysis: `static` in their file) carry a tag naming it and run as one ctest entry per tag, in one process,
# instead of one process per case that each rebuilt the fixture (~35 s of CPU in CI). Each entry: tag, file.
set(_shared_fixtures
  wrist_followup_shared algorithms/test_followup.cpp
  wrist_phantom_shared algorithms/test_wrist_phantom.cpp
  spine_analysis_shared algorithms/test_spine.cpp)
set(_discover_spec "")
while(_shared_fixtures)
  list(POP_FRONT _shared_fixtures _tag _file)
  string(APPEND _discover_spec "~[${_tag}]")
  if(NOT "${CMAKE_CURRENT_SOURCE_DIR}/${_file}" IN_LIST test_srcs)
    continue()  # OSTEOMAP_TEST_FILTER left the file out
  endif()
  add_test(NAME ${_tag} COMMAND osteomap_tests "[${_tag}]")  # ctest name = the tag
  set_tests_properties(${_tag} PROPERTIES LABELS shared_fixture
    SKIP_REGULAR_EXPRESSION "skipped: real data|skipped: chromium")
endwhile()
# Catch2's [slow] tag is the ctest label `slow` (`ctest -LE slow` leaves those cases out): the cases are
# discovered twice, with and without the tag.
catch_discover_tests(osteomap_tests TEST_SPEC "${_discover_spec}~[slow]"
  PROPERTIES SKIP_REGULAR_EXPRESSION "skipped: real data|skipped: chromium")
catch_discover_tests(osteomap_tests TEST_SPEC "${_discover_spec}[slow]"
  PROPERTIES LABELS slow SKIP_REGULAR_EXPRESSION "skipped: real data|skipped: chromium")

# The installed package works for a user's project: cmake --install into a scratch prefix, then configure,
# build and run tests/install/ against it (find_package(osteomap)). Slow (a CGAL translation unit): `ctest -LE slow`
# skips it.
add_test(NAME install_consumer COMMAND ${CMAKE_COMMAND}
  -DBUILD_DIR=${PROJECT_BINARY_DIR} -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/install
  -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/install_consumer -DBUILD_TYPE=$<CONFIG>
  "-DGENERATOR=${CMAKE_GENERATOR}" -DCXX_COMPILER=${CMAKE_CXX_COMPILER}
  -P ${CMAKE_CURRENT_SOURCE_DIR}/install/run_install_test.cmake)
set_tests_properties(install_consumer PROPERTIES LABELS "slow;install" TIMEOUT 900)
# tests/install/ is a separate project: keep its main.cpp (picked up by the glob above) out of osteomap_tests.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/install/main.cpp PROPERTIES HEADER_FILE_ONLY TRUE)

# Style: every C++ file as .clang-format says (scripts/check_format.sh; skipped without clang-format).
add_test(NAME clang_format COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/check_format.sh)
set_tests_properties(clang_format PROPERTIES LABELS style SKIP_RETURN_CODE 77 TIMEOUT 300)

# The cohort workflow (workflow/Snakefile, its Slurm profile): tests/workflow/test_workflow.py on small phantoms,
# ~30-60 s on 2 cores. Label `workflow` (`ctest -LE workflow` leaves them out); skipped (exit 77) without
# snakemake. `setup` makes the cohort, `local_run` runs the workflow that `failed` and `rerun` look at.
find_program(OSTEOMAP_PYTHON3 python3)
if(OSTEOMAP_PYTHON3)
  set(_wf ${OSTEOMAP_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/workflow/test_workflow.py --osteomap $<TARGET_FILE:osteomap>
      --snakefile ${PROJECT_SOURCE_DIR}/workflow/Snakefile --work ${CMAKE_CURRENT_BINARY_DIR}/workflow_test)
  foreach(t setup slurm local_run failed rerun)
    add_test(NAME workflow_${t} COMMAND ${_wf} ${t})
    set_tests_properties(workflow_${t} PROPERTIES LABELS workflow SKIP_RETURN_CODE 77 TIMEOUT 300)
  endforeach()
  set_tests_properties(workflow_setup PROPERTIES FIXTURES_SETUP workflow_cohort)
  set_tests_properties(workflow_slurm workflow_local_run PROPERTIES FIXTURES_REQUIRED workflow_cohort)
  set_tests_properties(workflow_local_run PROPERTIES FIXTURES_SETUP workflow_run)
  set_tests_properties(workflow_failed workflow_rerun PROPERTIES FIXTURES_REQUIRED "workflow_cohort;workflow_run")
  # rerun rewrites the run's outputs: after the tests that read them.
  set_tests_properties(workflow_rerun PROPERTIES DEPENDS "workflow_failed;workflow_slurm")
  # slurm and local_run both call osteomap at parse time on the same cohort but in their own folders.
endif()

# The Python module (python/): tests/python with pytest, against the osteomap program's files on the
# phantoms. Skipped (exit 77 from the wrapper) without python3-pytest.
if(TARGET osteomap_python)
  set(_py ${OSTEOMAP_PYTHON_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/python/run_pytest.py)
  add_test(NAME python_module COMMAND ${_py} ${CMAKE_CURRENT_SOURCE_DIR}/python
    --ignore=${CMAKE_CURRENT_SOURCE_DIR}/python/test_realdata.py)
  # The real-data tests (../shared/data) as their own entry: skipped, not passed, when the data are absent.
  add_test(NAME python_realdata COMMAND ${_py} --realdata ${CMAKE_CURRENT_SOURCE_DIR}/python/test_realdata.py)
  set_tests_properties(python_module python_realdata PROPERTIES LABELS python SKIP_RETURN_CODE 77 TIMEOUT 600
    ENVIRONMENT "PYTHONPATH=${OSTEOMAP_PYTHON_MODULE_DIR};OSTEOMAP_EXE=$<TARGET_FILE:osteomap>;PYTHONDONTWRITEBYTECODE=1;OSTEOMAP_SHARED_DATA=${PROJECT_SOURCE_DIR}/../shared/data")
endif()
