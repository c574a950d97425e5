// Device memory sub-allocation. Vulkan drivers limit the number of allocations and make
// each one slow, so buffers are carved out of large blocks (first fit, coalescing free
// list); a request of at least half a block gets a dedicated allocation.
//   Device   - where kernels read and write tensors (device-local; mapped when unified)
//   Upload   - host-visible, coherent staging for host -> device
//   Readback - host-visible, cached staging for device -> host
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <map>
#include <memory>
#include <vector>

namespace osop::vk {

class Context;

enum class MemoryUsage { Device, Upload, Readback };

struct Allocation {
  VkDeviceMemory memory = VK_NULL_HANDLE;
  VkDeviceSize offset = 0;
  VkDeviceSize size = 0;
  void* mapped = nullptr;  // host pointer to `offset` when the memory is host-visible
  int block = -1;          // index into the allocator's blocks; -1 = dedicated
  uint32_t type = 0;
};

class Allocator {
 public:
  explicit Allocator(Context& ctx, VkDeviceSize block_size = 64ull << 20);
  ~Allocator();
  Allocator(const Allocator&) = delete;
  Allocator& operator=(const Allocator&) = delete;

  Allocation allocate(const VkMemoryRequirements& req, MemoryUsage usage);
  void free(const Allocation& a);

  VkDeviceSize bytes_in_use() const { return in_use_; }
  size_t block_count() const { return blocks_.size(); }
  bool is_host_visible(uint32_t type) const;

 private:
  struct Block {
    VkDeviceMemory memory = VK_NULL_HANDLE;
    VkDeviceSize size = 0;
    void* mapped = nullptr;
    uint32_t type = 0;
    std::map<VkDeviceSize, VkDeviceSize> free;  // offset -> size
  };
  uint32_t pick_type(uint32_t type_bits, MemoryUsage usage) const;
  VkDeviceMemory raw_allocate(VkDeviceSize size, uint32_t type, void** mapped);

  Context& ctx_;
  VkDeviceSize block_size_;
  VkPhysicalDeviceMemoryProperties props_{};
  std::vector<Block> blocks_;
  VkDeviceSize in_use_ = 0;
};

}  // namespace osop::vk
