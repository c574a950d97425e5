// Per-texel network operators on C4HW4 tensors (nn/tensor.hpp). Every entry checks the
// shapes and throws osop::vk::Error naming them.
#pragma once

#include "nn/tensor.hpp"
#include "vk/fwd.hpp"

namespace osop::nn {

enum class Eltwise { Add, Sub, Mul };
void eltwise(vk::Context& ctx, vk::Recorder& rec, Eltwise op, const Tensor& a, const Tensor& b, const Tensor& out);
// Standalone activations (conv2d fuses them; these serve everything else).
enum class Unary { ReLU, Sigmoid };
void unary(vk::Context& ctx, vk::Recorder& rec, Unary op, const Tensor& x, const Tensor& y);

struct PoolShape {
  int kh = 2, kw = 2, stride_y = 2, stride_x = 2, pad_y = 0, pad_x = 0;
  bool max = true;  // false: average over the in-image part of the window
  int out_h(int h) const { return (h + 2 * pad_y - kh) / stride_y + 1; }
  int out_w(int w) const { return (w + 2 * pad_x - kw) / stride_x + 1; }
};
void pool2d(vk::Context& ctx, vk::Recorder& rec, const PoolShape& s, const Tensor& x, const Tensor& y);
void global_avg_pool(vk::Context& ctx, vk::Recorder& rec, const Tensor& x, const Tensor& y);

// ONNX Resize: linear with half_pixel (align_corners = false), align_corners or asymmetric
// coordinates; nearest with asymmetric coordinates and floor.
enum class ResizeMode { LinearHalfPixel, LinearAlignCorners, LinearAsymmetric, Nearest };
void resize(vk::Context& ctx, vk::Recorder& rec, ResizeMode mode, const Tensor& x, const Tensor& y);
// The general form: every ONNX coordinate mode but tf_crop_and_resize and every nearest
// rounding; scale (output / input) as ONNX takes it when given, else out / in.
struct ResizeSpec {
  bool linear = true;
  enum class Coord { HalfPixel, AlignCorners, Asymmetric, PytorchHalfPixel, TfHalfPixelForNn } coord = Coord::HalfPixel;
  enum class Nearest { RoundPreferFloor, RoundPreferCeil, Floor, Ceil } nearest = Nearest::RoundPreferFloor;
  float scale_y = 0, scale_x = 0;
};
void resize(vk::Context& ctx, vk::Recorder& rec, const ResizeSpec& spec, const Tensor& x, const Tensor& y);

// Crop-and-resize of a region (ROI align, as ONNX RoiAlign with mode avg): y's every bin
// averages sampling x sampling bilinear samples of its share of the region (sampling 0:
// adaptive, ceil(region / output) per axis). half_pixel (ONNX's default) shifts the region
// by half a pixel; the legacy mode (output_half_pixel) does not and clamps it to >= 1 px.
struct Roi {
  float x0 = 0, y0 = 0, x1 = 0, y1 = 0;  // input pixels (already scaled)
};
struct RoiAlignSpec {
  int sampling = 0;
  bool half_pixel = true;
  bool max = false;  // the max of the bin's bilinear samples instead of their mean
};
void roi_align(vk::Context& ctx, vk::Recorder& rec, const RoiAlignSpec& spec, const Roi& roi, const Tensor& x, const Tensor& y);

// Along channels, per pixel: softmax (y has x's shape), argmax (y is 1 x h x w holding the
// index as a float; first on ties), concat (y = [a; b]).
void softmax_channels(vk::Context& ctx, vk::Recorder& rec, const Tensor& x, const Tensor& y);
void argmax_channels(vk::Context& ctx, vk::Recorder& rec, const Tensor& x, const Tensor& y);
void concat_channels(vk::Context& ctx, vk::Recorder& rec, const Tensor& a, const Tensor& b, const Tensor& y);

// The tensor as a row-major (height*width) x ld matrix of pixel feature vectors (ld >=
// channels; padding columns written as 0): the input layout of the correlation kernels
// (which want ld a multiple of 4). `rows` must hold height*width*ld floats.
void to_rows(vk::Context& ctx, vk::Recorder& rec, const Tensor& x, const vk::Buffer& rows, uint32_t ld);
// The inverse: channel c of pixel p of y = rows[p * ld + c] (correlations as activations).
void from_rows(vk::Context& ctx, vk::Recorder& rec, const vk::Buffer& rows, uint32_t ld, const Tensor& y);

}  // namespace osop::nn
