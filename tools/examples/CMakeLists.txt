# osop's C++ API in a few lines. Built two ways: inside osop's own build (osop::osop is an
# alias there), and on its own against an installed copy:
#   cmake -S tools/examples -B build-example -DCMAKE_PREFIX_PATH=PREFIX && cmake --build build-example
cmake_minimum_required(VERSION 3.20)
project(osop_examples LANGUAGES CXX)
if(NOT TARGET osop::osop)
  find_package(osop CONFIG REQUIRED)
endif()
add_executable(osop-example estimate_example.cpp)
# Where the shipped weights are: the package's assets folder (osop_ASSETS_DIR).
target_compile_definitions(osop-example PRIVATE OSOP_ASSETS="${osop_ASSETS_DIR}")
target_compile_features(osop-example PRIVATE cxx_std_20)
target_link_libraries(osop-example PRIVATE osop::osop)
