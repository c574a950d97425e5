#include "nn/arena.hpp"

#include "vk/context.hpp"

namespace osop::nn {

const Tensor& Arena::tensor(const std::string& slot, int channels, int height, int width) {
  auto it = tensors_.find(slot);
  const size_t need = size_t((channels + 3) / 4) * height * width * 16;
  if (it == tensors_.end() || it->second.buffer.size() < need) {
    Tensor t = make_tensor(ctx_, channels, height, width, slot.c_str());
    it = tensors_.insert_or_assign(slot, std::move(t)).first;
  }
  Tensor& t = it->second;
  t.channels = channels, t.height = height, t.width = width;
  return t;
}

const vk::Buffer& Arena::buffer(const std::string& slot, size_t floats) {
  auto it = buffers_.find(slot);
  if (it == buffers_.end() || it->second.size() < floats * 4)
    it = buffers_.insert_or_assign(slot, vk::Buffer(ctx_, floats * 4, vk::MemoryUsage::Device, slot.c_str())).first;
  return it->second;
}

size_t Arena::bytes() const {
  size_t n = 0;
  for (const auto& [k, t] : tensors_) n += t.buffer.size();
  for (const auto& [k, b] : buffers_) n += b.size();
  return n;
}

}  // namespace osop::nn
