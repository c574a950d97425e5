// Per-texel network operators on C4HW4 tensors (nn/tensor.hpp). Every entry checks the
// shapes and throws osop::vk::Error naming them.
#pragma once

#include "nn/tensor.hpp"
#include "vk/fwd.hpp"

namespace osop::nn {

enum class Eltwise { Add, Sub, Mul };
void eltwise(vk::Context& ctx, vk::Recorder& rec, Eltwise op, const Tensor& a, const Tensor& b, const Tensor& out);
// With numpy / ONNX broadcasting: a, b and out are flat (1 x 1 x n, one value per texel's
// x) holding tensors of the given dims (up to 4, right-aligned; out's are the broadcast
// of both). modulo > 0 wraps results into [0, modulo): exact unsigned integer arithmetic
// for values below 2^24 (uint8 tensors: 256).
void eltwise_broadcast(vk::Context& ctx, vk::Recorder& rec, Eltwise op, const Tensor& a, const std::vector<int64_t>& a_dims,
                       const Tensor& b, const std::vector<int64_t>& b_dims, const Tensor& out, float modulo = 0);
// The broadcast shape of two shapes; throws vk::Error when they do not broadcast.
std::vector<int64_t> broadcast_dims(const std::vector<int64_t>& a, const std::vector<int64_t>& b);
// Standalone activations (conv2d fuses them; these serve everything else).
enum class Unary { ReLU, Sigmoid };
void unary(vk::Context& ctx, vk::Recorder& rec, Unary op, const Tensor& x, const Tensor& y);

// Pooling as ONNX MaxPool / AveragePool define it (2-D; a 1-D pool is a 1 x w image).
struct PoolShape {
  int kh = 2, kw = 2, stride_y = 2, stride_x = 2;
  int pad_y = 0, pad_x = 0;           // top, left
  int pad_y_end = -1, pad_x_end = -1; // bottom, right; -1: as top, left
  int dilation_y = 1, dilation_x = 1;
  bool max = true;                // false: average
  bool ceil_mode = false;         // output size rounded up (a last window that starts in the padding is dropped)
  bool count_include_pad = false; // average: divide by the window's count inside the padded image
  int bottom() const { return pad_y_end < 0 ? pad_y : pad_y_end; }
  int right() const { return pad_x_end < 0 ? pad_x : pad_x_end; }
  int out_h(int h) const { return out_size(h, kh, stride_y, pad_y, bottom(), dilation_y); }
  int out_w(int w) const { return out_size(w, kw, stride_x, pad_x, right(), dilation_x); }
  int out_size(int n, int k, int s, int p0, int p1, int d) const {
    const int num = n + p0 + p1 - ((k - 1) * d + 1);
    int out = (ceil_mode ? (num + s - 1) / s : num / s) + 1;
    if (ceil_mode && (out - 1) * s >= n + p0) --out;
    return out;
  }
};
void pool2d(vk::Context& ctx, vk::Recorder& rec, const PoolShape& s, const Tensor& x, const Tensor& y);
// Max pooling that also writes each maximum's index within its channel plane (as a float,
// first of ties): row-major iy * w + ix, or column-major ix * h + iy (ONNX storage_order 1).
void max_pool2d_indices(vk::Context& ctx, vk::Recorder& rec, const PoolShape& s, const Tensor& x, const Tensor& y,
                        const Tensor& indices, bool column_major = false);
void global_avg_pool(vk::Context& ctx, vk::Recorder& rec, const Tensor& x, const Tensor& y);

// ONNX Resize: linear with half_pixel (align_corners = false), align_corners or asymmetric
// coordinates; nearest with asymmetric coordinates and floor.
enum class ResizeMode { LinearHalfPixel, LinearAlignCorners, LinearAsymmetric, Nearest };
void resize(vk::Context& ctx, vk::Recorder& rec, ResizeMode mode, const Tensor& x, const Tensor& y);
// The general form, ONNX Resize in 2-D: nearest (every rounding), linear or cubic (A,
// exclude_outside); every coordinate mode, tf_crop_and_resize with its region and
// extrapolation value; scale (output / input) as ONNX takes it when given, else out / in.
struct ResizeSpec {
  bool linear = true;
  bool cubic = false;  // overrides linear
  enum class Coord { HalfPixel, AlignCorners, Asymmetric, PytorchHalfPixel, TfHalfPixelForNn, TfCropAndResize } coord = Coord::HalfPixel;
  enum class Nearest { RoundPreferFloor, RoundPreferCeil, Floor, Ceil } nearest = Nearest::RoundPreferFloor;
  float scale_y = 0, scale_x = 0;
  float cubic_a = -0.75f;
  bool exclude_outside = false;
  float roi_y0 = 0, roi_x0 = 0, roi_y1 = 1, roi_x1 = 1;  // tf_crop_and_resize, normalised
  float extrapolation = 0;                               // tf_crop_and_resize, outside the image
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
void argmax_channels(vk::Context& ctx, vk::Recorder& rec, const Tensor& x, const Tensor& y, bool last_of_ties = false);
void concat_channels(vk::Context& ctx, vk::Recorder& rec, const Tensor& a, const Tensor& b, const Tensor& y);

// The tensor as a row-major (height*width) x ld matrix of pixel feature vectors (ld >=
// channels; padding columns written as 0): the input layout of the correlation kernels
// (which want ld a multiple of 4). `rows` must hold height*width*ld floats.
void to_rows(vk::Context& ctx, vk::Recorder& rec, const Tensor& x, const vk::Buffer& rows, uint32_t ld);
// The inverse: channel c of pixel p of y = rows[p * ld + c] (correlations as activations).
void from_rows(vk::Context& ctx, vk::Recorder& rec, const vk::Buffer& rows, uint32_t ld, const Tensor& y);

}  // namespace osop::nn
