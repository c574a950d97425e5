cmake_minimum_required(VERSION 3.20)
project(osop VERSION 0.1.0 LANGUAGES CXX)

# osop: one-shot object pose estimation on a Vulkan compute engine.
# Layout (fixed by the design card): shaders/ engine/ tools/ tests/ assets/.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# The static library is linked into the Python module too (a shared object).
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(OSOP_BUILD_TESTS "Build the ctest suites" ON)
option(OSOP_BUILD_BENCH "Build osop-bench (shader microbenchmarks)" ON)
# osop-train needs libtorch (Debian: libtorch-dev); the engine itself never links it.
option(OSOP_BUILD_TRAINER "Build osop-train (libtorch)" OFF)
# Real data for tests and evaluation (not part of the repository); tests skip without it.
set(OSOP_SHARED_DATA "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH "osop shared data folder")
# The shipped weights, pretrained extractor and demo object; installed to share/osop/assets.
set(OSOP_ASSETS_DIR "${PROJECT_SOURCE_DIR}/assets")

find_package(Vulkan REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Threads REQUIRED)
find_package(TinyGLTF REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core calib3d)
# OpenImageIO through pkg-config: Debian's CMake config also demands the command-line
# tools (openimageio-tools), which osop does not need.
find_package(PkgConfig REQUIRED)
pkg_check_modules(OIIO REQUIRED IMPORTED_TARGET OpenImageIO)
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)
# FlatBuffers (the TFLite reader): header-only use of the verified table access.
find_path(FLATBUFFERS_INCLUDE_DIR flatbuffers/flatbuffers.h REQUIRED)
find_program(GLSLANG_VALIDATOR glslangValidator REQUIRED)
find_program(SPIRV_VAL spirv-val REQUIRED)
find_program(SPIRV_DIS spirv-dis)

include(cmake/sanitizers.cmake)
include(GNUInstallDirs)

# The Python module: built when pybind11 (Debian: pybind11-dev) is found, with Debian's
# interpreter (/usr/bin/python3, whose numpy and pytest the tests use) unless
# Python_EXECUTABLE names another.
if(NOT DEFINED Python_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3)
endif()
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 CONFIG QUIET)
option(OSOP_BUILD_PYTHON "Build the Python module (needs pybind11)" ${pybind11_FOUND})
if(OSOP_BUILD_PYTHON AND NOT pybind11_FOUND)
  message(FATAL_ERROR "OSOP_BUILD_PYTHON needs pybind11 (Debian: pybind11-dev python3-dev)")
endif()

add_compile_options(-Wall -Wextra -Wno-unused-parameter -Wno-missing-field-initializers)

add_subdirectory(shaders)
add_subdirectory(engine)
add_library(osop::osop ALIAS osop)
set(osop_ASSETS_DIR "${OSOP_ASSETS_DIR}")  # what the installed package's config says (tools/examples)
add_subdirectory(tools)
include(cmake/install.cmake)
if(OSOP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
