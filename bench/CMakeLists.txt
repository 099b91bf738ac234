find_package(benchmark REQUIRED)
file(GLOB bench_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
foreach(src ${bench_srcs})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE benchmark::benchmark osteomap::algorithms osteomap::io osteomap::core
    CGAL::CGAL CGAL::TBB_support TBB::tbb)
  osteomap_warnings(${name})
endforeach()
# Benches that run the osteomap program itself (as a user would) know where it is.
foreach(name bench_spine bench_followup bench_map_verse_sized bench_whole_case)
  if(TARGET ${name})
    target_compile_definitions(${name} PRIVATE OSTEOMAP_EXE="$<TARGET_FILE:osteomap>")
    add_dependencies(${name} osteomap)
  endif()
endforeach()
foreach(name bench_provenance bench_whole_case)
  target_compile_definitions(${name} PRIVATE OSTEOMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endforeach()
# bench_whole_case's inflate floor: libdeflate beside zlib.
find_library(OSTEOMAP_LIBDEFLATE deflate)
if(OSTEOMAP_LIBDEFLATE)
  target_link_libraries(bench_whole_case PRIVATE ${OSTEOMAP_LIBDEFLATE} ZLIB::ZLIB)
endif()
# Evaluation driver of the independent follow-up simulator (bench/followup_sim/README.md).
add_executable(followup_sim_driver ${CMAKE_CURRENT_SOURCE_DIR}/followup_sim/followup_sim_driver.cpp)
target_link_libraries(followup_sim_driver PRIVATE osteomap::algorithms osteomap::io osteomap::core
  CGAL::CGAL CGAL::TBB_support TBB::tbb)
osteomap_warnings(followup_sim_driver)
