// conv2d on the engine (batch 1): any kernel size, stride, padding, dilation and groups,
// bias and a fused ReLU or sigmoid; batch norm is folded into the weights by the caller.
// Weights are packed once (upload) into the kernel's layout.
#pragma once

#include <algorithm>
#include <cstdint>
#include <string>
#include <vector>

#include "nn/tensor.hpp"
#include "vk/fwd.hpp"

namespace osop::nn {

// TensorFlow "SAME" padding of one axis: ceil(in / stride) outputs, the padding split
// with the extra row / column at the end (bottom / right). {before, after}.
struct AxisPads {
  int before, after;
};
inline AxisPads tf_same_padding(int in, int k, int stride, int dilation) {
  const int out = (in + stride - 1) / stride;
  const int total = std::max(0, (out - 1) * stride + (k - 1) * dilation + 1 - in);
  return {total / 2, total - total / 2};
}

struct ConvShape {
  int in_c = 0, out_c = 0, kh = 1, kw = 1;
  int stride_y = 1, stride_x = 1, pad_y = 0, pad_x = 0, dilation_y = 1, dilation_x = 1;
  int pad_y_end = -1, pad_x_end = -1;  // bottom / right padding; -1: as top / left
  // TensorFlow "SAME": the output is ceil(in / stride) and the padding is derived from the
  // input size, the extra row / column at the bottom / right (pad_* are then ignored).
  bool tf_same = false;
  int groups = 1;  // weights out_c x in_c / groups x kh x kw
  enum class Activation { None, ReLU, Sigmoid, ReLU6 } activation = Activation::None;  // fused
  struct Pads {
    int top, bottom, left, right;
  };
  Pads pads(int in_h, int in_w) const {
    if (!tf_same) return {pad_y, pad_y_end < 0 ? pad_y : pad_y_end, pad_x, pad_x_end < 0 ? pad_x : pad_x_end};
    const AxisPads y = tf_same_padding(in_h, kh, stride_y, dilation_y), x = tf_same_padding(in_w, kw, stride_x, dilation_x);
    return {y.before, y.after, x.before, x.after};
  }
  int out_h(int in_h) const {
    const Pads p = pads(in_h, 1);
    return (in_h + p.top + p.bottom - dilation_y * (kh - 1) - 1) / stride_y + 1;
  }
  int out_w(int in_w) const {
    const Pads p = pads(1, in_w);
    return (in_w + p.left + p.right - dilation_x * (kw - 1) - 1) / stride_x + 1;
  }
};

// Folds an inference batch norm y = gamma (x - mean) / sqrt(var + eps) + beta into the
// preceding convolution's weights (out_c x ...) and bias (out_c, or empty = zero).
void fold_batch_norm(std::vector<float>& weights, std::vector<float>& bias, const std::vector<float>& gamma,
                     const std::vector<float>& beta, const std::vector<float>& mean, const std::vector<float>& var,
                     float eps = 1e-5f);

// A conv2d register tile: invocations per workgroup x output channels (a multiple of 4) x
// output pixels per invocation. Zero: the device's tuned tile, else the built-in one.
struct ConvTile {
  uint32_t workgroup = 0, tm = 0, tn = 0;
};

// The built-in tile for maps larger than 1,024 output pixels (smaller maps always use a
// tall channel tile, see Conv2d::record).
ConvTile default_conv_tile(const vk::Context& ctx);

class Conv2d {
 public:
  // weights: out_c x in_c / groups x kh x kw (ONNX / PyTorch order); bias: out_c (or empty).
  Conv2d(vk::Context& ctx, vk::Scheduler& sched, const ConvShape& shape, const std::vector<float>& weights,
         const std::vector<float>& bias);
  const ConvShape& shape() const { return s_; }
  // Records y = conv(x); y must be out_c x out_h x out_w. batch > 1: x holds that many
  // images stacked along the height (x.height = batch x in_h), y likewise.
  // `tile` overrides the tile of large maps (the tuner times candidates this way).
  void record(vk::Recorder& rec, const Tensor& x, const Tensor& y, int batch = 1, ConvTile tile = {}) const;
  // The label of its dispatches in per-command profiles (default "conv2d"): the layer name.
  void set_label(std::string label) { label_ = std::move(label); }
  double flops(int out_h, int out_w) const { return 2.0 * s_.out_c * s_.in_c / s_.groups * s_.kh * s_.kw * out_h * out_w; }

 private:
  vk::Context& ctx_;
  ConvShape s_;
  vk::Buffer weights_, bias_;
  std::string label_ = "conv2d";
};

// Depthwise convolution (one kh x kw filter per channel, depth multiplier 1): its own
// memory-bound kernel, not conv2d with groups = channels (which would run the
// block-diagonal product densely). shape.in_c == shape.out_c == shape.groups.
class DepthwiseConv2d {
 public:
  // weights: channels x 1 x kh x kw (PyTorch order); bias: channels (or empty).
  DepthwiseConv2d(vk::Context& ctx, vk::Scheduler& sched, const ConvShape& shape, const std::vector<float>& weights,
                  const std::vector<float>& bias);
  const ConvShape& shape() const { return s_; }
  void record(vk::Recorder& rec, const Tensor& x, const Tensor& y, int batch = 1) const;  // as Conv2d
  void set_label(std::string label) { label_ = std::move(label); }
  double flops(int out_h, int out_w) const { return 2.0 * s_.out_c * s_.kh * s_.kw * out_h * out_w; }
  // Bytes the kernel must move at least: input and output once (for GB/s figures).
  double bytes(int in_h, int in_w) const;

 private:
  vk::Context& ctx_;
  ConvShape s_;
  vk::Buffer weights_, bias_;
  std::string label_ = "depthwise_conv";
};

}  // namespace osop::nn
