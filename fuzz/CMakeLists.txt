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
    add_executable(${name} EXCLUDE_FROM_ALL ${src})
    target_compile_options(${name} PRIVATE -fsanitize=fuzzer)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  else()
    add_executable(${name} EXCLUDE_FROM_ALL ${src} replay_main.cpp)
  endif()
  target_link_libraries(${name} PRIVATE ${ARGN})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  osteomap_warnings(${name})
endfunction()

# The readers alone: core/ and the io/ sources that read and write NIfTI, DICOM, label folders, meshes and VerSe
# files — no methods (algorithms/), no reports. A sanitizer build of these and of their fuzz targets and tests is
# what the CI's time allows (scripts/sanitize.sh --ci; the whole library takes ~14 minutes of CPU under the
# sanitizers); fuzz_map, which maps textures, needs the whole library and runs in the full sanitizer run.
file(GLOB _core_srcs CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/core/src/*.cpp)
set(_reader_srcs ${_core_srcs})
foreach(f nifti dicom label_folder verse mesh_io atomic_file output_folder)
  list(APPEND _reader_srcs ${PROJECT_SOURCE_DIR}/io/src/${f}.cpp)
endforeach()
add_library(osteomap_readers STATIC EXCLUDE_FROM_ALL ${_reader_srcs})
target_compile_features(osteomap_readers PUBLIC cxx_std_17)
target_include_directories(osteomap_readers PUBLIC ${PROJECT_SOURCE_DIR}/core/include ${PROJECT_SOURCE_DIR}/io/include
  PRIVATE ${PROJECT_SOURCE_DIR}/core/src ${PROJECT_SOURCE_DIR}/io/src)
target_compile_definitions(osteomap_readers PUBLIC OSTEOMAP_VERSION="${PROJECT_VERSION}")
target_link_libraries(osteomap_readers PUBLIC Eigen3::Eigen
  PRIVATE CGAL::CGAL TBB::tbb osteomap_niftilib osteomap_gdcm nlohmann_json::nlohmann_json ZLIB::ZLIB)
osteomap_warnings(osteomap_readers)

osteomap_fuzz(fuzz_nifti fuzz_nifti.cpp osteomap_readers)
osteomap_fuzz(fuzz_nifti_gz fuzz_nifti_gz.cpp osteomap_readers ZLIB::ZLIB)
# The mesh readers' target body is compiled once (it parses CGAL's Surface_mesh); each format's target adds a
# one-line entry point that names its extension.
add_library(fuzz_mesh_body OBJECT EXCLUDE_FROM_ALL fuzz_mesh.cpp)
target_link_libraries(fuzz_mesh_body PRIVATE osteomap_readers CGAL::CGAL)
target_include_directories(fuzz_mesh_body PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
osteomap_warnings(fuzz_mesh_body)
foreach(fmt ply vtk obj off stl)
  set(_entry ${CMAKE_CURRENT_BINARY_DIR}/fuzz_${fmt}_entry.cpp)
  file(CONFIGURE OUTPUT ${_entry} CONTENT [=[
#include <cstddef>
#include <cstdint>
int osteomap_fuzz_mesh(const std::uint8_t* data, std::size_t size, const char* ext);
extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return osteomap_fuzz_mesh(data, size, ".@fmt@");
}
]=] @ONLY)
  osteomap_fuzz(fuzz_${fmt} ${_entry} osteomap_readers CGAL::CGAL)
  target_sources(fuzz_${fmt} PRIVATE $<TARGET_OBJECTS:fuzz_mesh_body>)
endforeach()
osteomap_fuzz(fuzz_verse fuzz_verse.cpp osteomap_readers)
osteomap_fuzz(fuzz_map fuzz_map.cpp osteomap::algorithms osteomap::io osteomap::core CGAL::CGAL TBB::tbb)

add_executable(osteomap_fuzz_corpus EXCLUDE_FROM_ALL make_corpus.cpp)
target_link_libraries(osteomap_fuzz_corpus PRIVATE osteomap_readers CGAL::CGAL ZLIB::ZLIB)
osteomap_warnings(osteomap_fuzz_corpus)

# The readers' tests (their Catch2 sources as they are in tests/) on the readers alone: the sanitizer run's
# fast tests.
set(_reader_tests core/test_labels.cpp core/test_volume.cpp io/test_nifti.cpp io/test_dicom.cpp
  io/test_label_folder.cpp io/test_verse.cpp io/test_mesh_io.cpp io/test_output_folder.cpp
  regression/test_issue17_polygons.cpp regression/test_issue17_fuzz_findings.cpp)
list(TRANSFORM _reader_tests PREPEND ${PROJECT_SOURCE_DIR}/tests/)
add_executable(osteomap_reader_tests EXCLUDE_FROM_ALL ${PROJECT_SOURCE_DIR}/tests/main.cpp ${_reader_tests})
find_package(Catch2 2 REQUIRED)
target_link_libraries(osteomap_reader_tests PRIVATE Catch2::Catch2 osteomap_readers CGAL::CGAL TBB::tbb
  nlohmann_json::nlohmann_json osteomap_gdcm ZLIB::ZLIB)
target_include_directories(osteomap_reader_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_compile_definitions(osteomap_reader_tests PRIVATE
  OSTEOMAP_SHARED_DATA="${PROJECT_SOURCE_DIR}/../shared/data" OSTEOMAP_EXE="osteomap-not-built")
osteomap_warnings(osteomap_reader_tests)
