# Fuzz targets, one per reader (fuzz/README.md). With clang they are libFuzzer programs; with another compiler
# they are replay programs (replay_main.cpp) that run given inputs once. Configure a separate build, e.g.:
#   CC=clang CXX=clang++ cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo -DOSTEOMAP_BUILD_FUZZ=ON \
#     -DOSTEOMAP_BUILD_TESTS=OFF -DOSTEOMAP_BUILD_BENCH=OFF \
#     "-DCMAKE_CXX_FLAGS=-fsanitize=address,undefined,fuzzer-no-link -fno-sanitize-recover=all"
set(osteomap_libfuzzer OFF)
if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  set(osteomap_libfuzzer ON)
endif()

function(osteomap_fuzz name src)
  if(osteomap_libfuzzer)
    add_executable(${name} ${src})
    target_compile_options(${name} PRIVATE -fsanitize=fuzzer)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  else()
    add_executable(${name} ${src} replay_main.cpp)
  endif()
  target_link_libraries(${name} PRIVATE ${ARGN})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  osteomap_warnings(${name})
endfunction()

osteomap_fuzz(fuzz_nifti fuzz_nifti.cpp osteomap::io osteomap::core)
osteomap_fuzz(fuzz_nifti_gz fuzz_nifti_gz.cpp osteomap::io osteomap::core ZLIB::ZLIB)
foreach(fmt ply vtk obj off stl)
  osteomap_fuzz(fuzz_${fmt} fuzz_mesh.cpp osteomap::io osteomap::core CGAL::CGAL)
  target_compile_definitions(fuzz_${fmt} PRIVATE OSTEOMAP_FUZZ_EXT=".${fmt}")
endforeach()
osteomap_fuzz(fuzz_verse fuzz_verse.cpp osteomap::io osteomap::core)
osteomap_fuzz(fuzz_map fuzz_map.cpp osteomap::algorithms osteomap::io osteomap::core CGAL::CGAL TBB::tbb)

add_executable(osteomap_fuzz_corpus make_corpus.cpp)
target_link_libraries(osteomap_fuzz_corpus PRIVATE osteomap::io osteomap::core CGAL::CGAL ZLIB::ZLIB)
osteomap_warnings(osteomap_fuzz_corpus)
