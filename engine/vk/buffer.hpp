// A Vulkan buffer with its sub-allocated memory, and BufferSpan, a byte range of one that a
// kernel binds. A tensor larger than the device's maxStorageBufferRange lives in one Buffer
// and is bound chunk by chunk through spans (see Capabilities::bindable_range).
#pragma once

#include <vulkan/vulkan.h>

#include <cstddef>
#include <cstdint>
#include <string>

#include "vk/memory.hpp"

namespace osop::vk {

class Context;
class Buffer;

struct BufferSpan {
  const Buffer* buffer = nullptr;
  VkDeviceSize offset = 0;
  VkDeviceSize size = 0;
  // The texel format when the span binds a texel buffer (samplerBuffer / imageBuffer).
  VkFormat format = VK_FORMAT_UNDEFINED;

  BufferSpan as_texels(VkFormat f) const {
    BufferSpan s = *this;
    s.format = f;
    return s;
  }
};

class Buffer {
 public:
  Buffer() = default;
  Buffer(Context& ctx, VkDeviceSize size, MemoryUsage usage = MemoryUsage::Device,
         std::string name = {});
  ~Buffer();
  Buffer(Buffer&& o) noexcept;
  Buffer& operator=(Buffer&& o) noexcept;
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;

  VkBuffer handle() const { return buffer_; }
  VkDeviceSize size() const { return size_; }
  const std::string& name() const { return name_; }
  bool valid() const { return buffer_ != VK_NULL_HANDLE; }
  // Host pointer when the memory is host-visible (always on lavapipe), else nullptr.
  void* mapped() const { return alloc_.mapped; }

  BufferSpan span() const { return {this, 0, size_, VK_FORMAT_UNDEFINED}; }
  BufferSpan span(VkDeviceSize offset, VkDeviceSize size) const;
  operator BufferSpan() const { return span(); }  // NOLINT: a buffer binds as its whole range

 private:
  void release();
  Context* ctx_ = nullptr;
  VkBuffer buffer_ = VK_NULL_HANDLE;
  Allocation alloc_;
  VkDeviceSize size_ = 0;
  std::string name_;
};

}  // namespace osop::vk
