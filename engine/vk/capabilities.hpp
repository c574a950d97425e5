// What the selected Vulkan device can do, read once at context creation. Kernels consult
// this instead of querying Vulkan, so environment overrides (for debugging and for tests
// that exercise the split paths) act everywhere at once:
//   OSOP_FORCE_FP32=1            pretend 16-bit storage / fp16 arithmetic are absent
//   OSOP_MAX_BUFFER_RANGE=bytes  lower max_storage_buffer_range (forces tensor splitting)
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <string>

namespace osop::vk {

struct Capabilities {
  std::string device_name;
  std::string driver_name;
  std::string driver_info;
  VkPhysicalDeviceType device_type = VK_PHYSICAL_DEVICE_TYPE_OTHER;
  uint32_t api_version = 0;
  uint32_t vendor_id = 0;
  uint32_t device_id = 0;
  bool is_cpu = false;  // lavapipe/llvmpipe or another software rasterizer

  // Compute limits.
  uint32_t subgroup_size = 1;
  bool subgroup_arithmetic = false;
  bool subgroup_shuffle = false;
  uint32_t max_workgroup_invocations = 0;
  uint32_t max_workgroup_size[3] = {0, 0, 0};
  uint32_t max_workgroup_count[3] = {0, 0, 0};
  uint32_t max_shared_memory = 0;
  uint32_t max_push_constants = 0;

  // Memory limits.
  uint64_t max_storage_buffer_range = 0;
  uint64_t min_storage_buffer_offset_alignment = 1;
  uint64_t min_texel_buffer_offset_alignment = 1;
  uint64_t max_texel_buffer_elements = 0;
  uint64_t max_uniform_buffer_range = 0;
  uint64_t max_memory_allocation_size = 0;
  uint64_t max_buffer_size = 0;  // from maintenance4 where present, else the allocation size
  uint64_t device_local_bytes = 0;
  bool unified_memory = false;  // device-local memory is also host-visible (lavapipe, UMA, ReBAR)

  // Optional features (enabled on the device when present).
  bool storage_buffer_16bit = false;
  bool shader_float16 = false;
  bool shader_int8 = false;
  bool timeline_semaphore = false;
  bool buffer_int64_atomics = false;  // 64-bit SSBO atomics (the rasterizer's depth test)

  // Profiling.
  bool timestamps = false;
  double timestamp_period_ns = 1.0;
  uint32_t timestamp_valid_bits = 0;

  // Largest byte range a kernel may bind from one tensor: max_storage_buffer_range rounded
  // down to the offset alignment, so consecutive chunks stay aligned.
  uint64_t bindable_range() const {
    return max_storage_buffer_range / min_storage_buffer_offset_alignment *
           min_storage_buffer_offset_alignment;
  }
  std::string summary() const;  // multi-line human-readable description
};

const char* device_type_name(VkPhysicalDeviceType t);

}  // namespace osop::vk
