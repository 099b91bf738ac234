find_package(benchmark REQUIRED)
file(GLOB bench_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
foreach(src ${bench_srcs})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE benchmark::benchmark osteomap::algorithms osteomap::io osteomap::core
    CGAL::CGAL CGAL::TBB_support TBB::tbb)
  osteomap_warnings(${name})
endforeach()
