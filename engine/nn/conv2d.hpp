// conv2d on the engine (batch 1): any kernel size, stride, padding, dilation and groups,
// bias and a fused ReLU or sigmoid; batch norm is folded into the weights by the caller.
// Weights are packed once (upload) into the kernel's layout.
#pragma once

#include <string>

#include <vector>

#include "nn/tensor.hpp"
#include "vk/fwd.hpp"

namespace osop::nn {

struct ConvShape {
  int in_c = 0, out_c = 0, kh = 1, kw = 1;
  int stride_y = 1, stride_x = 1, pad_y = 0, pad_x = 0, dilation_y = 1, dilation_x = 1;
  int groups = 1;  // weights out_c x in_c / groups x kh x kw
  enum class Activation { None, ReLU, Sigmoid } activation = Activation::None;  // fused
  int out_h(int in_h) const { return (in_h + 2 * pad_y - dilation_y * (kh - 1) - 1) / stride_y + 1; }
  int out_w(int in_w) const { return (in_w + 2 * pad_x - dilation_x * (kw - 1) - 1) / stride_x + 1; }
};

// Folds an inference batch norm y = gamma (x - mean) / sqrt(var + eps) + beta into the
// preceding convolution's weights (out_c x ...) and bias (out_c, or empty = zero).
void fold_batch_norm(std::vector<float>& weights, std::vector<float>& bias, const std::vector<float>& gamma,
                     const std::vector<float>& beta, const std::vector<float>& mean, const std::vector<float>& var,
                     float eps = 1e-5f);

class Conv2d {
 public:
  // weights: out_c x in_c / groups x kh x kw (ONNX / PyTorch order); bias: out_c (or empty).
  Conv2d(vk::Context& ctx, vk::Scheduler& sched, const ConvShape& shape, const std::vector<float>& weights,
         const std::vector<float>& bias);
  const ConvShape& shape() const { return s_; }
  // Records y = conv(x); y must be out_c x out_h x out_w.
  void record(vk::Recorder& rec, const Tensor& x, const Tensor& y) const;
  // The label of its dispatches in per-command profiles (default "conv2d"): the layer name.
  void set_label(std::string label) { label_ = std::move(label); }
  double flops(int out_h, int out_w) const { return 2.0 * s_.out_c * s_.in_c / s_.groups * s_.kh * s_.kw * out_h * out_w; }

 private:
  vk::Context& ctx_;
  ConvShape s_;
  vk::Buffer weights_, bias_;
  std::string label_ = "conv2d";
};

}  // namespace osop::nn
