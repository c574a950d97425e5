// Activation tensors of the network operators: batch 1, C4HW4 layout — texel (c4, y, x)
// holds channels 4*c4 .. 4*c4+3 of pixel (y, x), channels padded with zeros to a multiple
// of 4 — so that one texel fetch reads four channels (docs/lavapipe.md).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "vk/buffer.hpp"

namespace osop::nn {

struct Tensor {
  vk::Buffer buffer;
  int channels = 0, height = 0, width = 0;
  int c4() const { return (channels + 3) / 4; }
  size_t texels() const { return size_t(c4()) * height * width; }
  size_t bytes() const { return texels() * 16; }
  std::string shape() const {  // "CxHxW", for error messages
    return std::to_string(channels) + "x" + std::to_string(height) + "x" + std::to_string(width);
  }
};

// Host CHW floats <-> C4HW4 device tensors.
Tensor make_tensor(vk::Context& ctx, int channels, int height, int width, const char* name = "tensor");
std::vector<float> pack_c4(const std::vector<float>& chw, int channels, int height, int width);
std::vector<float> unpack_c4(const std::vector<float>& c4hw4, int channels, int height, int width);

}  // namespace osop::nn
