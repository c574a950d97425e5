// A TFLite graph (nn/tflite.hpp) run on the engine in float: weights dequantized once,
// activations kept in float (the file's activation quantization is not emulated), every
// operator lowered to osop's kernels — CONV_2D and FULLY_CONNECTED to nn::Conv2d,
// DEPTHWISE_CONV_2D to nn::DepthwiseConv2d, ADD, pooling, MEAN, RESIZE_BILINEAR,
// CONCATENATION, SOFTMAX, ARG_MAX to nn/ops; RESHAPE, SQUEEZE, QUANTIZE and DEQUANTIZE are
// views of their input. Shapes are checked against the file's at construction.
//
// Activations share arena slots by liveness (a slot is reused once its tensor's last
// reader has been recorded), so DeepLab at 513x513 holds a few tensors, not ~150.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "io/image.hpp"
#include "nn/arena.hpp"
#include "nn/conv2d.hpp"
#include "nn/ops.hpp"
#include "nn/tflite.hpp"
#include "vk/fwd.hpp"

namespace osop::nets {

class TfliteNet {
 public:
  // Builds operators [0, last_op] (-1: all). `keep`: tensors whose values record() returns
  // (default: the graph outputs, or the last operator's output when cut short).
  TfliteNet(vk::Context& ctx, vk::Scheduler& sched, const nn::tflite::Model& model, int last_op = -1, std::vector<int> keep = {});
  ~TfliteNet();
  TfliteNet(const TfliteNet&) = delete;
  TfliteNet& operator=(const TfliteNet&) = delete;

  // The graph input: channels x height x width (from the file's NHWC shape).
  int input_channels() const { return in_c_; }
  int input_height() const { return in_h_; }
  int input_width() const { return in_w_; }
  // The input as the network sees it: 8-bit RGB (already input_width x input_height)
  // mapped through the input tensor's quantization, real = scale * (q - zero_point).
  std::vector<float> input_from_rgb(const Image8& rgb) const;

  // Records the graph on `input` (input_channels x input_height x input_width, real values);
  // returns the kept tensors, alive in `arena` until the next record with this arena.
  std::vector<const nn::Tensor*> record(vk::Recorder& rec, const nn::Tensor& input, nn::Arena& arena) const;
  const std::vector<int>& kept() const { return keep_; }

  double flops() const { return flops_; }  // multiply-adds x 2 of one forward
  size_t operators() const { return nodes_.size(); }

 private:
  struct Node;
  vk::Context& ctx_;
  const nn::tflite::Model& model_;
  std::vector<std::unique_ptr<Node>> nodes_;
  std::vector<int> keep_;
  std::vector<int> root_;       // tensor -> the tensor whose memory it views (itself if none)
  std::vector<int> slot_;       // root tensor -> arena slot
  std::vector<size_t> slot_texels_;  // slot -> the most texels it holds
  size_t concat_texels_ = 0;
  std::string slot_name(int slot) const;
  int in_c_ = 0, in_h_ = 0, in_w_ = 0, input_tensor_ = 0;
  double flops_ = 0;
};

// The NHWC shape of an activation tensor as osop's C x H x W ([1,H,W,C], [1,C] -> C x 1 x 1,
// [1,H,W] -> 1 x H x W); throws naming the tensor for other ranks or a batch above 1.
struct Chw {
  int c = 0, h = 0, w = 0;
};
Chw chw_of(const nn::tflite::Model& m, int tensor);

}  // namespace osop::nets
