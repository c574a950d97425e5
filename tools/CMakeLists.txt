find_package(CLI11 REQUIRED)
# The settings the command line and the Python module share (model_options.hpp) and the
# evaluation's JSON (eval_command.hpp): one mapping, so both give the same results.
add_library(osop_tool_options STATIC model_options.cpp eval_command.cpp)
target_compile_definitions(osop_tool_options PRIVATE OSOP_ASSETS="${OSOP_ASSETS_DIR}")
target_include_directories(osop_tool_options PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(osop_tool_options PUBLIC osop nlohmann_json::nlohmann_json)

add_executable(osop_cli osop.cpp estimate_commands.cpp eval_stages.cpp tflite_commands.cpp)
set_target_properties(osop_cli PROPERTIES OUTPUT_NAME osop)
target_compile_definitions(osop_cli PRIVATE OSOP_SHARED_DATA="${OSOP_SHARED_DATA}")
target_link_libraries(osop_cli PRIVATE osop_tool_options CLI11::CLI11 nlohmann_json::nlohmann_json)
install(TARGETS osop_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# The C++ API in a few lines (docs: engine/pipeline/estimator.hpp); the same folder builds
# on its own against an installed osop (tests: install).
add_subdirectory(examples)

# The Python module (docs/python.md), when pybind11 is there (Debian: pybind11-dev).
if(OSOP_BUILD_PYTHON)
  add_subdirectory(python)
endif()

if(OSOP_BUILD_BENCH)
  add_executable(osop-bench osop_bench.cpp)
  find_package(OpenMP REQUIRED)
  find_package(nlohmann_json 3 REQUIRED)
  # The reference must be Eigen at its best on this host: AVX2/AVX-512 code paths.
  target_compile_options(osop-bench PRIVATE -march=native -Wno-maybe-uninitialized)
  target_compile_definitions(osop-bench PRIVATE OSOP_SHARED_DATA="${OSOP_SHARED_DATA}")
  find_package(OpenCV REQUIRED COMPONENTS core dnn imgproc)
  target_include_directories(osop-bench PRIVATE ${OpenCV_INCLUDE_DIRS})
  target_link_libraries(osop-bench PRIVATE osop Eigen3::Eigen OpenMP::OpenMP_CXX opencv_core opencv_dnn opencv_imgproc
                        nlohmann_json::nlohmann_json Threads::Threads)
  install(TARGETS osop-bench RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()

if(OSOP_BUILD_TRAINER)
  find_package(Torch REQUIRED)
  add_executable(osop-train train/osop_train.cpp train/models.cpp train/data.cpp train/stages.cpp train/cells_stage.cpp)
  target_include_directories(osop-train PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(osop-train PRIVATE OSOP_SHARED_DATA="${OSOP_SHARED_DATA}")
  target_compile_options(osop-train PRIVATE -Wno-unused-variable -Wno-sign-compare)
  target_link_libraries(osop-train PRIVATE osop CLI11::CLI11 ${TORCH_LIBRARIES})
endif()

# The classical peers (docs/results.md): built when Debian's OpenCV contrib is present.
find_package(OpenCV QUIET COMPONENTS core rgbd surface_matching)
if(OpenCV_FOUND)
  add_library(osop_peers STATIC peers/linemod_peer.cpp peers/ppf_peer.cpp)
  target_include_directories(osop_peers PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${OpenCV_INCLUDE_DIRS})
  target_link_libraries(osop_peers PUBLIC osop opencv_core opencv_rgbd opencv_surface_matching)
  add_executable(osop-peers peers/osop_peers.cpp)
  target_link_libraries(osop-peers PRIVATE osop_peers CLI11::CLI11)
else()
  message(STATUS "osop-peers: OpenCV rgbd/surface_matching (libopencv-contrib-dev) not found; not built")
endif()
