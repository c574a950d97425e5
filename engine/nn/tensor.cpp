#include "nn/tensor.hpp"

#include <stdexcept>
#include <string>

namespace osop::nn {

Tensor make_tensor(vk::Context& ctx, int c, int h, int w, const char* name) {
  if (c <= 0 || h <= 0 || w <= 0)
    throw std::invalid_argument(std::string("tensor '") + name + "': shape " + std::to_string(c) + "x" +
                                std::to_string(h) + "x" + std::to_string(w) + " is not positive");
  Tensor t;
  t.channels = c, t.height = h, t.width = w;
  t.buffer = vk::Buffer(ctx, t.bytes(), vk::MemoryUsage::Device, name);
  return t;
}

std::vector<float> pack_c4(const std::vector<float>& chw, int c, int h, int w) {
  if (chw.size() != size_t(c) * h * w) throw std::invalid_argument("pack_c4: size does not match the shape");
  const int c4 = (c + 3) / 4;
  std::vector<float> out(size_t(c4) * h * w * 4, 0.0f);
  for (int ch = 0; ch < c; ++ch)
    for (int i = 0; i < h * w; ++i) out[(size_t(ch / 4) * h * w + i) * 4 + ch % 4] = chw[size_t(ch) * h * w + i];
  return out;
}

std::vector<float> unpack_c4(const std::vector<float>& p, int c, int h, int w) {
  std::vector<float> out(size_t(c) * h * w);
  for (int ch = 0; ch < c; ++ch)
    for (int i = 0; i < h * w; ++i) out[size_t(ch) * h * w + i] = p[(size_t(ch / 4) * h * w + i) * 4 + ch % 4];
  return out;
}

}  // namespace osop::nn
