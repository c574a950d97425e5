// A Vulkan buffer with its sub-allocated memory, and BufferSpan, a byte range of one that a
// kernel binds. A tensor larger than the device's maxStorageBufferRange lives in one Buffer
// and is bound chunk by chunk through spans (see Capabilities::bindable_range).
#pragma once

#include <vulkan/vulkan.h>

#include <cstddef>
#include <cstdint>
#include <memory>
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
  // Bytes every buffer holds past its size, so that a texel view may end later than its
  // tensor (the recorder's texel_view_range; lavapipe's variant key, docs/lavapipe.md).
  static constexpr VkDeviceSize kTexelViewSlack = 256;

  Buffer() = default;
  Buffer(Context& ctx, VkDeviceSize size, MemoryUsage usage = MemoryUsage::Device,
         std::string name = {});
  Buffer(Buffer&& o) noexcept;
  Buffer& operator=(Buffer&& o) noexcept;
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;

  VkBuffer handle() const { return res_ ? res_->buffer : VK_NULL_HANDLE; }
  VkDeviceSize size() const { return size_; }
  // Bytes of the VkBuffer: size() and the slack past it (kTexelViewSlack).
  VkDeviceSize allocated_size() const { return allocated_; }
  const std::string& name() const { return name_; }
  bool valid() const { return handle() != VK_NULL_HANDLE; }
  // Host pointer when the memory is host-visible (always on lavapipe), else nullptr.
  void* mapped() const { return res_ ? res_->alloc.mapped : nullptr; }

  BufferSpan span() const { return {this, 0, size_, VK_FORMAT_UNDEFINED}; }
  BufferSpan span(VkDeviceSize offset, VkDeviceSize size) const;
  operator BufferSpan() const { return span(); }  // NOLINT: a buffer binds as its whole range

  // Shared ownership of the VkBuffer and its memory. A Recorder that binds, copies or fills
  // the buffer holds one until its submission completes (or it is dropped unsubmitted), so
  // destroying or replacing a Buffer — an arena slot that grows mid-recording — never
  // frees or hands out memory that a recorded or pending command still reads or writes.
  std::shared_ptr<const void> lifetime() const { return res_; }

 private:
  struct Resources {  // destroyed with the last owner: the Buffer, or a recording using it
    Context* ctx = nullptr;
    VkBuffer buffer = VK_NULL_HANDLE;
    Allocation alloc;
    Resources() = default;
    Resources(const Resources&) = delete;
    Resources& operator=(const Resources&) = delete;
    ~Resources();
  };
  std::shared_ptr<Resources> res_;
  VkDeviceSize size_ = 0;
  VkDeviceSize allocated_ = 0;
  std::string name_;
};

}  // namespace osop::vk
