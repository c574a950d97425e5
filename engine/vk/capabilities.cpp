#include "vk/capabilities.hpp"

#include <algorithm>
#include <cstdlib>
#include <stdexcept>
#include <vector>
#include <cstring>
#include <sstream>

#include "vk/capabilities_query.hpp"

namespace osop::vk {

const char* device_type_name(VkPhysicalDeviceType t) {
  switch (t) {
    case VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU:
      return "discrete GPU";
    case VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU:
      return "integrated GPU";
    case VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU:
      return "virtual GPU";
    case VK_PHYSICAL_DEVICE_TYPE_CPU:
      return "CPU";
    default:
      return "other";
  }
}

static std::string mib(uint64_t bytes) {
  std::ostringstream os;
  os << bytes / (1024.0 * 1024.0) << " MiB";
  return os.str();
}

std::string Capabilities::summary() const {
  std::ostringstream os;
  os << device_name << " (" << device_type_name(device_type) << ", Vulkan "
     << VK_API_VERSION_MAJOR(api_version) << "." << VK_API_VERSION_MINOR(api_version) << "."
     << VK_API_VERSION_PATCH(api_version) << ", driver " << driver_name << " " << driver_info
     << ")\n";
  os << "  subgroup size " << subgroup_size << (subgroup_arithmetic ? ", arithmetic" : "")
     << (subgroup_shuffle ? ", shuffle" : "") << "\n";
  os << "  workgroup: " << max_workgroup_invocations << " invocations, size ["
     << max_workgroup_size[0] << ", " << max_workgroup_size[1] << ", " << max_workgroup_size[2]
     << "], count [" << max_workgroup_count[0] << ", " << max_workgroup_count[1] << ", "
     << max_workgroup_count[2] << "], shared memory " << max_shared_memory << " B\n";
  os << "  storage buffer range " << mib(max_storage_buffer_range) << ", offset alignment "
     << min_storage_buffer_offset_alignment << " B, max allocation "
     << mib(max_memory_allocation_size) << ", max buffer " << mib(max_buffer_size)
     << ", device-local " << mib(device_local_bytes) << (unified_memory ? " (host-visible)" : "")
     << "\n";
 os << "  texel buffers: " << max_texel_buffer_elements << " texels, offset alignment "
     << min_texel_buffer_offset_alignment << " B\n";
  os << "  push constants " << max_push_constants << " B; 16-bit storage "
     << (storage_buffer_16bit ? "yes" : "no") << ", fp16 " << (shader_float16 ? "yes" : "no")
     << ", int8 " << (shader_int8 ? "yes" : "no") << ", timeline semaphores "
     << (timeline_semaphore ? "yes" : "no") << ", int64 atomics "
     << (buffer_int64_atomics ? "yes" : "no") << ", timestamps "
     << (timestamps ? "yes" : "no") << " (period " << timestamp_period_ns << " ns)";
  return os.str();
}

Capabilities query_capabilities(VkPhysicalDevice pd) {
  Capabilities c;
  VkPhysicalDeviceDriverProperties driver{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_DRIVER_PROPERTIES};
  VkPhysicalDeviceSubgroupProperties subgroup{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_SUBGROUP_PROPERTIES};
  subgroup.pNext = &driver;
  VkPhysicalDeviceProperties2 props{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2};
  props.pNext = &subgroup;
  vkGetPhysicalDeviceProperties2(pd, &props);
  const VkPhysicalDeviceLimits& l = props.properties.limits;

  c.device_name = props.properties.deviceName;
  c.driver_name = driver.driverName;
  c.driver_info = driver.driverInfo;
  c.device_type = props.properties.deviceType;
  c.api_version = props.properties.apiVersion;
  c.vendor_id = props.properties.vendorID;
  c.device_id = props.properties.deviceID;
  c.is_cpu = c.device_type == VK_PHYSICAL_DEVICE_TYPE_CPU;

  c.subgroup_size = subgroup.subgroupSize;
  c.subgroup_arithmetic = (subgroup.supportedStages & VK_SHADER_STAGE_COMPUTE_BIT) &&
                          (subgroup.supportedOperations & VK_SUBGROUP_FEATURE_ARITHMETIC_BIT);
  c.subgroup_shuffle = (subgroup.supportedStages & VK_SHADER_STAGE_COMPUTE_BIT) &&
                       (subgroup.supportedOperations & VK_SUBGROUP_FEATURE_SHUFFLE_BIT);
  c.max_workgroup_invocations = l.maxComputeWorkGroupInvocations;
  for (int i = 0; i < 3; ++i) {
    c.max_workgroup_size[i] = l.maxComputeWorkGroupSize[i];
    c.max_workgroup_count[i] = l.maxComputeWorkGroupCount[i];
  }
  c.max_shared_memory = l.maxComputeSharedMemorySize;
  c.max_push_constants = l.maxPushConstantsSize;
  c.max_storage_buffer_range = l.maxStorageBufferRange;
  c.min_storage_buffer_offset_alignment = l.minStorageBufferOffsetAlignment;
  c.min_texel_buffer_offset_alignment = l.minTexelBufferOffsetAlignment;
  c.max_texel_buffer_elements = l.maxTexelBufferElements;
  c.max_uniform_buffer_range = l.maxUniformBufferRange;

  VkPhysicalDeviceMaintenance3Properties m3{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_MAINTENANCE_3_PROPERTIES};
  VkPhysicalDeviceProperties2 props3{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2};
  props3.pNext = &m3;
  VkPhysicalDeviceVulkan13Properties p13{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_3_PROPERTIES};
  if (c.api_version >= VK_API_VERSION_1_3) m3.pNext = &p13;
  vkGetPhysicalDeviceProperties2(pd, &props3);
  c.max_memory_allocation_size = m3.maxMemoryAllocationSize;
  c.max_buffer_size = c.api_version >= VK_API_VERSION_1_3 ? p13.maxBufferSize
                                                           : m3.maxMemoryAllocationSize;

  VkPhysicalDeviceMemoryProperties mem;
  vkGetPhysicalDeviceMemoryProperties(pd, &mem);
  for (uint32_t i = 0; i < mem.memoryHeapCount; ++i)
    if (mem.memoryHeaps[i].flags & VK_MEMORY_HEAP_DEVICE_LOCAL_BIT)
      c.device_local_bytes = std::max<uint64_t>(c.device_local_bytes, mem.memoryHeaps[i].size);
  // Unified when the largest device-local heap can be mapped.
  for (uint32_t i = 0; i < mem.memoryTypeCount; ++i) {
    const auto f = mem.memoryTypes[i].propertyFlags;
    if ((f & VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT) && (f & VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT) &&
        (f & VK_MEMORY_PROPERTY_HOST_COHERENT_BIT) &&
        mem.memoryHeaps[mem.memoryTypes[i].heapIndex].size >= c.device_local_bytes)
      c.unified_memory = true;
  }

  VkPhysicalDeviceVulkan12Features f12{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES};
  VkPhysicalDeviceVulkan11Features f11{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_1_FEATURES};
  f11.pNext = &f12;
  VkPhysicalDeviceFeatures2 f{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2};
  f.pNext = &f11;
  if (c.api_version >= VK_API_VERSION_1_2) {
    vkGetPhysicalDeviceFeatures2(pd, &f);
    c.storage_buffer_16bit = f11.storageBuffer16BitAccess;
    c.shader_float16 = f12.shaderFloat16;
    c.shader_int8 = f12.shaderInt8;
    c.timeline_semaphore = f12.timelineSemaphore;
    c.buffer_int64_atomics = f12.shaderBufferInt64Atomics && f.features.shaderInt64;
  }

  c.timestamp_period_ns = l.timestampPeriod;
  uint32_t nq = 0;
  vkGetPhysicalDeviceQueueFamilyProperties(pd, &nq, nullptr);
  std::vector<VkQueueFamilyProperties> qf(nq);
  vkGetPhysicalDeviceQueueFamilyProperties(pd, &nq, qf.data());
  for (const auto& q : qf)
    if ((q.queueFlags & VK_QUEUE_COMPUTE_BIT) && q.timestampValidBits > 0)
      c.timestamp_valid_bits = std::max(c.timestamp_valid_bits, q.timestampValidBits);
  c.timestamps = c.timestamp_valid_bits > 0 && l.timestampPeriod > 0;

  apply_environment_overrides(c);
  return c;
}

void apply_environment_overrides(Capabilities& c) {
  if (const char* v = std::getenv("OSOP_FORCE_FP32"); v && std::strcmp(v, "0") != 0) {
    c.storage_buffer_16bit = false;
    c.shader_float16 = false;
  }
  if (const char* v = std::getenv("OSOP_MAX_BUFFER_RANGE"); v && *v) {
    char* end = nullptr;
    const unsigned long long r = std::strtoull(v, &end, 10);
    if (end == v || *end != '\0' || r < 256)
      throw std::invalid_argument(std::string("OSOP_MAX_BUFFER_RANGE='") + v +
                                  "' is not a byte count >= 256");
    if (r < c.max_storage_buffer_range) c.max_storage_buffer_range = r;
  }
}

}  // namespace osop::vk
