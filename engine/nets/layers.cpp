#include "nets/layers.hpp"

#include "vk/error.hpp"
#include "vk/scheduler.hpp"

namespace osop::nets {

std::unique_ptr<nn::Conv2d> load_conv(vk::Context& ctx, vk::Scheduler& sched, const ConvSpec& spec, const nn::WeightFile& w,
                                      bool sigmoid, const std::string& prefix) {
  nn::ConvShape s;
  s.in_c = spec.in_c, s.out_c = spec.out_c, s.kh = s.kw = spec.k;
  s.stride_y = s.stride_x = spec.stride, s.pad_y = s.pad_x = spec.k / 2;
  s.activation = sigmoid ? nn::ConvShape::Activation::Sigmoid
                 : spec.relu ? nn::ConvShape::Activation::ReLU
                             : nn::ConvShape::Activation::None;
  const std::string name = prefix + spec.name;
  const auto& weight = w.get(name + ".weight", {spec.out_c, spec.in_c, spec.k, spec.k});
  const auto& bias = w.get(name + ".bias", {spec.out_c});
  auto conv = std::make_unique<nn::Conv2d>(ctx, sched, s, weight, bias);
  conv->set_label(name);  // per-layer timing: profiles name the layer
  return conv;
}

std::vector<float> normalized_chw(const Image8& img) {
  if (img.channels < 3) throw std::invalid_argument("network input: need an RGB image, got " + std::to_string(img.channels) + " channels");
  const size_t n = size_t(img.width) * img.height;
  std::vector<float> out(3 * n);
  for (size_t p = 0; p < n; ++p)
    for (int c = 0; c < 3; ++c) out[c * n + p] = (img.pixels[p * img.channels + c] / 255.0f - kInputMean) / kInputStd;
  return out;
}

std::vector<float> normalized_chw(const std::vector<float>& chw255) {
  std::vector<float> out(chw255.size());
  for (size_t i = 0; i < out.size(); ++i) out[i] = (chw255[i] / 255.0f - kInputMean) / kInputStd;
  return out;
}

void upload_chw(vk::Scheduler& sched, const std::vector<float>& chw, const nn::Tensor& t) {
  if (chw.size() != size_t(t.channels) * t.height * t.width)
    throw vk::Error("upload: " + std::to_string(chw.size()) + " values for a " + t.shape() + " tensor");
  const auto packed = nn::pack_c4(chw, t.channels, t.height, t.width);
  sched.upload(t.buffer, packed.data(), packed.size() * 4);
}

std::vector<float> download_chw(vk::Scheduler& sched, const nn::Tensor& t) {
  return nn::unpack_c4(sched.download<float>(t.buffer, t.texels() * 4), t.channels, t.height, t.width);
}

}  // namespace osop::nets
