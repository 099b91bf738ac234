# A user's project: finds the installed osteomap package and links its libraries.
# Built by run_install_test.cmake (ctest install_consumer) against a fresh `cmake --install` prefix.
cmake_minimum_required(VERSION 3.18)
project(osteomap_consumer LANGUAGES CXX)

find_package(osteomap 0.1 REQUIRED)

add_executable(osteomap_consumer main.cpp)
target_link_libraries(osteomap_consumer PRIVATE osteomap::algorithms osteomap::io)
