#include "vk/buffer.hpp"

#include <utility>

#include "vk/context.hpp"
#include "vk/error.hpp"

namespace osop::vk {

Buffer::Buffer(Context& ctx, VkDeviceSize size, MemoryUsage usage, std::string name)
    : size_(size), name_(std::move(name)) {
  if (size == 0) throw Error("Buffer '" + name_ + "': size must be positive");
  if (size > ctx.caps().max_buffer_size)
    throw Error("Buffer '" + name_ + "' of " + std::to_string(size) +
                " bytes exceeds the device's maxBufferSize");
  VkBufferCreateInfo ci{VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO};
  // lavapipe (Mesa 22.3) keys a shader's compiled variant on the bound buffers' state, and
  // its disk-cache names drift between processes when one kernel meets several keys
  // (docs/lavapipe.md). Two parts of that key come from the buffer: whether its size is a
  // power of two (made never so, by 16 more bytes), and bits of a texel view's range that
  // the recorder sets alike for every view (texel_view_range), which may reach up to
  // kTexelViewSlack bytes past a tensor's end: every buffer has that much room beyond its size.
  VkDeviceSize bytes = size + kTexelViewSlack;
  if ((bytes & (bytes - 1)) == 0) bytes += 16;
  ci.size = bytes <= ctx.caps().max_buffer_size ? bytes : size;
  allocated_ = ci.size;
  ci.usage = VK_BUFFER_USAGE_STORAGE_BUFFER_BIT | VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT |
             VK_BUFFER_USAGE_UNIFORM_TEXEL_BUFFER_BIT | VK_BUFFER_USAGE_STORAGE_TEXEL_BUFFER_BIT |
             VK_BUFFER_USAGE_TRANSFER_SRC_BIT | VK_BUFFER_USAGE_TRANSFER_DST_BIT;
  ci.sharingMode = VK_SHARING_MODE_EXCLUSIVE;
  auto res = std::make_shared<Resources>();
  res->ctx = &ctx;
  OSOP_VK_CHECK(vkCreateBuffer(ctx.device(), &ci, nullptr, &res->buffer));
  VkMemoryRequirements req;
  vkGetBufferMemoryRequirements(ctx.device(), res->buffer, &req);
  res->alloc = ctx.allocator().allocate(req, usage);  // on failure ~Resources destroys the buffer
  OSOP_VK_CHECK(vkBindBufferMemory(ctx.device(), res->buffer, res->alloc.memory, res->alloc.offset));
  res_ = std::move(res);
}

Buffer::Resources::~Resources() {
  if (!ctx) return;
  if (buffer) vkDestroyBuffer(ctx->device(), buffer, nullptr);
  if (alloc.memory) ctx->allocator().free(alloc);
}

Buffer::Buffer(Buffer&& o) noexcept { *this = std::move(o); }

Buffer& Buffer::operator=(Buffer&& o) noexcept {
  if (this != &o) {
    res_ = std::exchange(o.res_, nullptr);  // the old resources live on while a recording holds them
    size_ = std::exchange(o.size_, 0);
    allocated_ = std::exchange(o.allocated_, 0);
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
