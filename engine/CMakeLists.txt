# libosop: the engine. vk/ is the Vulkan runtime, kernels/ the core compute kernels.
add_library(osop
  vk/error.cpp
  vk/capabilities.cpp
  vk/context.cpp
  vk/memory.cpp
  vk/buffer.cpp
  vk/spirv_reflect.cpp
  vk/shader_registry.cpp
  vk/kernel.cpp
  vk/pipeline_cache.cpp
  vk/tile_store.cpp
  vk/recorder.cpp
  vk/scheduler.cpp
  kernels/matrix.cpp
  kernels/pearson.cpp
  kernels/gemm.cpp
  kernels/correlation.cpp
  kernels/stage1_correlation.cpp
  kernels/attention.cpp
  io/image.cpp
  render/mesh.cpp
  render/mesh_ply.cpp
  render/mesh_obj.cpp
  render/mesh_gltf.cpp
  render/rasterizer.cpp
  render/view_sampling.cpp
  render/template_bank.cpp
  render/onboarding.cpp
  render/backgrounds.cpp
  render/procedural_mesh.cpp
  render/synth.cpp
  io/bop.cpp
  io/bop_split.cpp
  io/text_file.cpp
  io/progress.cpp
  eval/pose_error.cpp
  eval/bop_eval.cpp
  eval/detection.cpp
  pose/solvers.cpp
  nn/tensor.cpp
  nn/conv2d.cpp
  nn/ops.cpp
  nn/safetensors.cpp
  nn/tflite.cpp
  nn/arena.cpp
  nets/layers.cpp
  nets/backbone.cpp
  nets/stage1.cpp
  nets/stage2.cpp
  nets/stage3.cpp
  nets/tflite_net.cpp
  nets/mobilenet_v2.cpp
  nets/pretrained_cells.cpp
  nets/pretrained_matches.cpp
  nets/cell_head.cpp
  pipeline/networks.cpp
  pipeline/tile_tuning.cpp
  pipeline/image_ops.cpp
  pipeline/colour.cpp
  pipeline/mask_completion.cpp
  pipeline/edge_fit.cpp
  pipeline/contour_refinement.cpp
  pipeline/object_model.cpp
  pipeline/view_refinement.cpp
  pipeline/estimator.cpp
  pipeline/visualize.cpp
)
# Headers are included as "vk/context.hpp", "pipeline/estimator.hpp": from engine/ here,
# from PREFIX/include/osop when installed (cmake/install.cmake).
target_include_directories(osop PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}> $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
                                       $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/osop>)
target_include_directories(osop PRIVATE ${OpenCV_INCLUDE_DIRS} ${FLATBUFFERS_INCLUDE_DIR})
target_link_libraries(osop PUBLIC Vulkan::Vulkan Eigen3::Eigen
                      osop_shaders  # public: vk/shader_table.hpp is generated beside it
                      PRIVATE Threads::Threads TinyGLTF::TinyGLTF
                              PkgConfig::OIIO PkgConfig::XXHASH
                              nlohmann_json::nlohmann_json opencv_core opencv_calib3d)
