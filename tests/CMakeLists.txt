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
  CGAL::CGAL CGAL::TBB_support TBB::tbb nlohmann_json::nlohmann_json)
target_include_directories(osteomap_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(osteomap_tests PRIVATE
  OSTEOMAP_SHARED_DATA="${PROJECT_SOURCE_DIR}/../shared/data"
  OSTEOMAP_EXE="$<TARGET_FILE:osteomap>")
add_dependencies(osteomap_tests osteomap)
osteomap_warnings(osteomap_tests)
catch_discover_tests(osteomap_tests)
