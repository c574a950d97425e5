#include "vk/memory.hpp"

#include <string>

#include "vk/context.hpp"
#include "vk/error.hpp"

namespace osop::vk {

Allocator::Allocator(Context& ctx, VkDeviceSize block_size) : ctx_(ctx), block_size_(block_size) {
  vkGetPhysicalDeviceMemoryProperties(ctx.physical_device(), &props_);
}

Allocator::~Allocator() {
  for (auto& b : blocks_)
    if (b.memory) vkFreeMemory(ctx_.device(), b.memory, nullptr);
}

bool Allocator::is_host_visible(uint32_t type) const {
  return props_.memoryTypes[type].propertyFlags & VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT;
}

uint32_t Allocator::pick_type(uint32_t type_bits, MemoryUsage usage) const {
  // Preferred flag sets in order; the first type that has all of one set wins.
  const VkMemoryPropertyFlags D = VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT;
  const VkMemoryPropertyFlags V = VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT;
  const VkMemoryPropertyFlags C = VK_MEMORY_PROPERTY_HOST_COHERENT_BIT;
  const VkMemoryPropertyFlags H = VK_MEMORY_PROPERTY_HOST_CACHED_BIT;
  std::vector<VkMemoryPropertyFlags> prefs;
  switch (usage) {
    case MemoryUsage::Device:
      // Mappable device memory only when it is the main heap (unified memory); otherwise
      // plain device-local memory, never the small ReBAR window.
      if (ctx_.caps().unified_memory) prefs.push_back(D | V | C);
      prefs.push_back(D);
      prefs.push_back(0);
      break;
    case MemoryUsage::Upload:
      prefs = {V | C};
      break;
    case MemoryUsage::Readback:
      prefs = {V | C | H, V | C};  // coherent only: no flush/invalidate needed
      break;
  }
  for (auto want : prefs)
    for (uint32_t i = 0; i < props_.memoryTypeCount; ++i)
      if ((type_bits & (1u << i)) && (props_.memoryTypes[i].propertyFlags & want) == want)
        return i;
  throw Error("no Vulkan memory type fits the request (type bits " + std::to_string(type_bits) +
              ")");
}

VkDeviceMemory Allocator::raw_allocate(VkDeviceSize size, uint32_t type, void** mapped) {
  VkMemoryAllocateInfo ai{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO};
  ai.allocationSize = size;
  ai.memoryTypeIndex = type;
  VkDeviceMemory mem = VK_NULL_HANDLE;
  VkResult r = vkAllocateMemory(ctx_.device(), &ai, nullptr, &mem);
  if (r == VK_ERROR_OUT_OF_DEVICE_MEMORY || r == VK_ERROR_OUT_OF_HOST_MEMORY)
    throw Error("out of memory allocating " + std::to_string(size >> 20) + " MiB on '" +
                ctx_.caps().device_name + "' (" + std::to_string(in_use_ >> 20) +
                " MiB in use)");
  OSOP_VK_CHECK(r);
  *mapped = nullptr;
  if (is_host_visible(type)) OSOP_VK_CHECK(vkMapMemory(ctx_.device(), mem, 0, VK_WHOLE_SIZE, 0, mapped));
  return mem;
}

static VkDeviceSize align_up(VkDeviceSize v, VkDeviceSize a) { return (v + a - 1) / a * a; }

Allocation Allocator::allocate(const VkMemoryRequirements& req, MemoryUsage usage) {
  if (req.size > ctx_.caps().max_memory_allocation_size)
    throw Error("buffer of " + std::to_string(req.size >> 20) +
                " MiB exceeds the device's maxMemoryAllocationSize (" +
                std::to_string(ctx_.caps().max_memory_allocation_size >> 20) + " MiB)");
  const uint32_t type = pick_type(req.memoryTypeBits, usage);
  Allocation a;
  a.type = type;
  a.size = req.size;
  if (req.size >= block_size_ / 2) {
    a.memory = raw_allocate(req.size, type, &a.mapped);
    in_use_ += a.size;
    return a;
  }
  for (size_t bi = 0;; ++bi) {
    if (bi == blocks_.size()) {
      Block b;
      b.type = type;
      b.size = block_size_;
      b.memory = raw_allocate(block_size_, type, &b.mapped);
      b.free[0] = block_size_;
      blocks_.push_back(std::move(b));
    }
    Block& b = blocks_[bi];
    if (b.type != type) continue;
    for (auto it = b.free.begin(); it != b.free.end(); ++it) {
      const VkDeviceSize start = align_up(it->first, req.alignment);
      const VkDeviceSize end = it->first + it->second;
      if (start + req.size > end) continue;
      const VkDeviceSize free_off = it->first;
      b.free.erase(it);
      if (start > free_off) b.free[free_off] = start - free_off;
      if (end > start + req.size) b.free[start + req.size] = end - (start + req.size);
      a.memory = b.memory;
      a.offset = start;
      a.block = static_cast<int>(bi);
      a.mapped = b.mapped ? static_cast<char*>(b.mapped) + start : nullptr;
      in_use_ += a.size;
      return a;
    }
  }
}

void Allocator::free(const Allocation& a) {
  if (!a.memory) return;
  in_use_ -= a.size;
  if (a.block < 0) {
    vkFreeMemory(ctx_.device(), a.memory, nullptr);
    return;
  }
  auto& fl = blocks_[a.block].free;
  auto it = fl.emplace(a.offset, a.size).first;
  // Coalesce with the next and the previous free range.
  auto next = std::next(it);
  if (next != fl.end() && it->first + it->second == next->first) {
    it->second += next->second;
    fl.erase(next);
  }
  if (it != fl.begin()) {
    auto prev = std::prev(it);
    if (prev->first + prev->second == it->first) {
      prev->second += it->second;
      fl.erase(it);
    }
  }
}

}  // namespace osop::vk
