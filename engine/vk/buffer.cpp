#include "vk/buffer.hpp"

#include <utility>

#include "vk/context.hpp"
#include "vk/error.hpp"

namespace osop::vk {

Buffer::Buffer(Context& ctx, VkDeviceSize size, MemoryUsage usage, std::string name)
    : ctx_(&ctx), size_(size), name_(std::move(name)) {
  if (size == 0) throw Error("Buffer '" + name_ + "': size must be positive");
  if (size > ctx.caps().max_buffer_size)
    throw Error("Buffer '" + name_ + "' of " + std::to_string(size) +
                " bytes exceeds the device's maxBufferSize");
  VkBufferCreateInfo ci{VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO};
  // lavapipe keys a shader's compiled variant on whether each bound buffer's size is a
  // power of two (its static texture state); a power-of-two size grows by 16 bytes so that
  // every buffer reads the same, and a kernel compiles once and is found in the driver's
  // disk cache by the next process (docs/lavapipe.md).
  ci.size = (size & (size - 1)) == 0 && size + 16 <= ctx.caps().max_buffer_size ? size + 16 : size;
  ci.usage = VK_BUFFER_USAGE_STORAGE_BUFFER_BIT | VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT |
             VK_BUFFER_USAGE_UNIFORM_TEXEL_BUFFER_BIT | VK_BUFFER_USAGE_STORAGE_TEXEL_BUFFER_BIT |
             VK_BUFFER_USAGE_TRANSFER_SRC_BIT | VK_BUFFER_USAGE_TRANSFER_DST_BIT;
  ci.sharingMode = VK_SHARING_MODE_EXCLUSIVE;
  OSOP_VK_CHECK(vkCreateBuffer(ctx.device(), &ci, nullptr, &buffer_));
  VkMemoryRequirements req;
  vkGetBufferMemoryRequirements(ctx.device(), buffer_, &req);
  try {
    alloc_ = ctx.allocator().allocate(req, usage);
    OSOP_VK_CHECK(vkBindBufferMemory(ctx.device(), buffer_, alloc_.memory, alloc_.offset));
  } catch (...) {
    release();
    throw;
  }
}

Buffer::~Buffer() { release(); }

void Buffer::release() {
  if (!ctx_) return;
  if (buffer_) vkDestroyBuffer(ctx_->device(), buffer_, nullptr);
  ctx_->allocator().free(alloc_);
  buffer_ = VK_NULL_HANDLE;
  alloc_ = {};
  ctx_ = nullptr;
}

Buffer::Buffer(Buffer&& o) noexcept { *this = std::move(o); }

Buffer& Buffer::operator=(Buffer&& o) noexcept {
  if (this != &o) {
    release();
    ctx_ = std::exchange(o.ctx_, nullptr);
    buffer_ = std::exchange(o.buffer_, VK_NULL_HANDLE);
    alloc_ = std::exchange(o.alloc_, Allocation{});
    size_ = std::exchange(o.size_, 0);
    name_ = std::move(o.name_);
  }
  return *this;
}

BufferSpan Buffer::span(VkDeviceSize offset, VkDeviceSize size) const {
  if (offset > size_ || size > size_ - offset)
    throw Error("Buffer '" + name_ + "': span [" + std::to_string(offset) + ", +" +
                std::to_string(size) + ") is outside its " + std::to_string(size_) + " bytes");
  return {this, offset, size, VK_FORMAT_UNDEFINED};
}

}  // namespace osop::vk
