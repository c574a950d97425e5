# Every compute shader and its variants are declared here. Each variant is compiled by
# glslangValidator into SPIR-V, checked by spirv-val, disassembled to .spvasm for reading,
# and embedded into the osop_shaders library. Editing a shader or any .glsl it includes
# rebuilds it (glslang writes a depfile).
#
#   osop_shader(<source.comp> NAME <variant-name> [DEFINES A=1 B=2 ...])

set(OSOP_SPV_DIR ${CMAKE_CURRENT_BINARY_DIR}/spv)
file(MAKE_DIRECTORY ${OSOP_SPV_DIR})
set(OSOP_SHADER_TARGET_ENV vulkan1.2)
set_property(GLOBAL PROPERTY OSOP_SPV_FILES "")
set_property(GLOBAL PROPERTY OSOP_SPV_NAMES "")
set_property(GLOBAL PROPERTY OSOP_SPV_TABLE "")

function(osop_shader source)
  cmake_parse_arguments(ARG "" "NAME" "DEFINES" ${ARGN})
  if(NOT ARG_NAME)
    message(FATAL_ERROR "osop_shader(${source}): NAME is required")
  endif()
  set(src ${CMAKE_CURRENT_SOURCE_DIR}/${source})
  set(spv ${OSOP_SPV_DIR}/${ARG_NAME}.spv)
  set(asm ${OSOP_SPV_DIR}/${ARG_NAME}.spvasm)
  set(dep ${OSOP_SPV_DIR}/${ARG_NAME}.d)
  set(defs "")
  foreach(d IN LISTS ARG_DEFINES)
    list(APPEND defs "-D${d}")
  endforeach()
  set(dis_cmd "")
  if(SPIRV_DIS)
    set(dis_cmd COMMAND ${SPIRV_DIS} ${spv} -o ${asm})
  endif()
  add_custom_command(
    OUTPUT ${spv}
    COMMAND ${GLSLANG_VALIDATOR} --quiet --target-env ${OSOP_SHADER_TARGET_ENV}
            -I${CMAKE_CURRENT_SOURCE_DIR}/common ${defs}
            --depfile ${dep} -o ${spv} ${src}
    COMMAND ${SPIRV_VAL} --target-env ${OSOP_SHADER_TARGET_ENV} ${spv}
    ${dis_cmd}
    DEPENDS ${src}
    DEPFILE ${dep}
    COMMENT "GLSL -> SPIR-V ${ARG_NAME} (${source} ${ARG_DEFINES})"
    VERBATIM)
  set_property(GLOBAL APPEND PROPERTY OSOP_SPV_FILES ${spv})
  set_property(GLOBAL APPEND PROPERTY OSOP_SPV_NAMES ${ARG_NAME})
  set_property(GLOBAL APPEND PROPERTY OSOP_SPV_TABLE "${ARG_NAME}=${source}=${spv}")
endfunction()

# --- benchmarks and runtime probes -------------------------------------------------
osop_shader(bench/empty.comp NAME empty)
osop_shader(bench/fma_peak.comp NAME fma_peak)
osop_shader(bench/copy_vec4.comp NAME copy_vec4)

# --- correlation: Pearson row normalisation ---------------------------------------
osop_shader(corr/pearson_norm.comp NAME pearson_norm_f32)
osop_shader(corr/pearson_norm.comp NAME pearson_norm_f16 DEFINES OUT_F16=1)
osop_shader(corr/attention.comp NAME attention)
osop_shader(corr/attend.comp NAME attend)

# --- GEMM: C = alpha * A * op(B) (+ beta * C) -------------------------------------
# NT: B stored N x K (rows are the vectors correlated against, e.g. templates).
# NN: B stored K x N. fp16 storage needs no variant: A and B are texel buffers, and an
# RGBA16F view converts on fetch.
osop_shader(gemm/gemm.comp NAME gemm_nt DEFINES B_TRANSPOSED=1)
osop_shader(gemm/gemm.comp NAME gemm_nn DEFINES B_TRANSPOSED=0)


# --- raster: the compute rasterizer (depth pass with 64-bit atomics, resolve pass) ---
osop_shader(raster/raster_depth.comp NAME raster_depth)
osop_shader(raster/raster_resolve.comp NAME raster_resolve)

# --- nn: network operators --------------------------------------------------------
osop_shader(nn/conv2d.comp NAME conv2d)
osop_shader(nn/depthwise_conv.comp NAME depthwise_conv)
osop_shader(nn/eltwise.comp NAME eltwise_add DEFINES OP=0)
osop_shader(nn/eltwise.comp NAME eltwise_sub DEFINES OP=1)
osop_shader(nn/eltwise.comp NAME eltwise_mul DEFINES OP=2)
osop_shader(nn/eltwise_bcast.comp NAME eltwise_bcast_add DEFINES OP=0)
osop_shader(nn/eltwise_bcast.comp NAME eltwise_bcast_sub DEFINES OP=1)
osop_shader(nn/eltwise_bcast.comp NAME eltwise_bcast_mul DEFINES OP=2)
osop_shader(nn/eltwise.comp NAME relu DEFINES OP=3)
osop_shader(nn/eltwise.comp NAME sigmoid DEFINES OP=4)
osop_shader(nn/pool2d.comp NAME max_pool2d DEFINES MAX=1 INDICES=0)
osop_shader(nn/pool2d.comp NAME max_pool2d_indices DEFINES MAX=1 INDICES=1)
osop_shader(nn/pool2d.comp NAME avg_pool2d DEFINES MAX=0 INDICES=0)
osop_shader(nn/global_avg_pool.comp NAME global_avg_pool)
osop_shader(nn/resize.comp NAME resize_linear DEFINES LINEAR=1 CUBIC=0)
osop_shader(nn/resize.comp NAME resize_cubic DEFINES LINEAR=0 CUBIC=1)
osop_shader(nn/resize.comp NAME resize_nearest DEFINES LINEAR=0 CUBIC=0)
osop_shader(nn/channel_ops.comp NAME softmax_channels DEFINES OP=0)
osop_shader(nn/channel_ops.comp NAME argmax_channels DEFINES OP=1)
osop_shader(nn/channel_ops.comp NAME concat_channels DEFINES OP=2)
osop_shader(nn/mask_cells.comp NAME mask_cells)
osop_shader(nn/to_rows.comp NAME to_rows)
osop_shader(nn/from_rows.comp NAME from_rows)
osop_shader(nn/roi_align.comp NAME roi_align)

# --- embed every variant into one library -----------------------------------------
get_property(spv_files GLOBAL PROPERTY OSOP_SPV_FILES)
get_property(spv_names GLOBAL PROPERTY OSOP_SPV_NAMES)
set(blob_cpp ${CMAKE_CURRENT_BINARY_DIR}/shader_blobs.cpp)
add_custom_command(
  OUTPUT ${blob_cpp}
  COMMAND ${CMAKE_COMMAND} "-DNAMES=${spv_names}" -DSPV_DIR=${OSOP_SPV_DIR}
          -DOUT=${blob_cpp} -P ${PROJECT_SOURCE_DIR}/cmake/EmbedSpirv.cmake
  DEPENDS ${spv_files} ${PROJECT_SOURCE_DIR}/cmake/EmbedSpirv.cmake
  COMMENT "Embedding ${CMAKE_CURRENT_BINARY_DIR}/spv/*.spv"
  VERBATIM)

# --- the typed table C++ looks kernels up by (vk/shader_table.hpp) ------------------
# Generated from the SPIR-V by a host tool that reads it with osop's own reflection.
add_executable(osop_shader_table gen_shader_table.cpp ${PROJECT_SOURCE_DIR}/engine/vk/spirv_reflect.cpp
               ${PROJECT_SOURCE_DIR}/engine/vk/error.cpp)
target_include_directories(osop_shader_table PRIVATE ${PROJECT_SOURCE_DIR}/engine)
target_link_libraries(osop_shader_table PRIVATE Vulkan::Headers)
get_property(spv_table GLOBAL PROPERTY OSOP_SPV_TABLE)
set(OSOP_GENERATED_INCLUDE ${CMAKE_CURRENT_BINARY_DIR}/generated)
set(table_hpp ${OSOP_GENERATED_INCLUDE}/vk/shader_table.hpp)
file(MAKE_DIRECTORY ${OSOP_GENERATED_INCLUDE}/vk)
add_custom_command(
  OUTPUT ${table_hpp}
  COMMAND osop_shader_table ${table_hpp} ${spv_table}
  DEPENDS osop_shader_table ${spv_files}
  COMMENT "Shader table ${table_hpp}"
  VERBATIM)

add_library(osop_shaders STATIC ${blob_cpp} ${table_hpp})
target_include_directories(osop_shaders PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/engine> $<BUILD_INTERFACE:${OSOP_GENERATED_INCLUDE}>)
install(FILES ${table_hpp} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/osop/vk)
set_target_properties(osop_shaders PROPERTIES POSITION_INDEPENDENT_CODE ON)
