find_package(CLI11 REQUIRED)
add_executable(osop_cli osop.cpp)
set_target_properties(osop_cli PROPERTIES OUTPUT_NAME osop)
target_link_libraries(osop_cli PRIVATE osop CLI11::CLI11)

if(OSOP_BUILD_BENCH)
  add_executable(osop-bench osop_bench.cpp)
  find_package(OpenMP REQUIRED)
  find_package(nlohmann_json 3 REQUIRED)
  # The reference must be Eigen at its best on this host: AVX2/AVX-512 code paths.
  target_compile_options(osop-bench PRIVATE -march=native -Wno-maybe-uninitialized)
  find_package(OpenCV REQUIRED COMPONENTS core dnn imgproc)
  target_include_directories(osop-bench PRIVATE ${OpenCV_INCLUDE_DIRS})
  target_link_libraries(osop-bench PRIVATE osop Eigen3::Eigen OpenMP::OpenMP_CXX opencv_core opencv_dnn opencv_imgproc
                        nlohmann_json::nlohmann_json Threads::Threads)
endif()
