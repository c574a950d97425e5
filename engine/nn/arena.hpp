// Activation memory of a network: named slots that keep their buffers across runs. A slot
// is reallocated only when its shape grows, so a network run twice on same-size inputs
// allocates nothing the second time, and layers that are never live together can share a
// slot (the backbone ping-pongs two). Not thread-safe; one arena per network instance.
#pragma once

#include <map>
#include <string>

#include "nn/tensor.hpp"
#include "vk/buffer.hpp"

namespace osop::nn {

class Arena {
 public:
  explicit Arena(vk::Context& ctx) : ctx_(ctx) {}
  // The slot's tensor with this shape (its buffer may be larger than needed).
  const Tensor& tensor(const std::string& slot, int channels, int height, int width);
  // A raw float buffer of at least `floats` elements (correlation rows and the like).
  const vk::Buffer& buffer(const std::string& slot, size_t floats);
  size_t bytes() const;  // device memory held

 private:
  vk::Context& ctx_;
  std::map<std::string, Tensor> tensors_;
  std::map<std::string, vk::Buffer> buffers_;
};

}  // namespace osop::nn
