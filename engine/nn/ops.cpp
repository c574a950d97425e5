#include "nn/ops.hpp"

#include <array>
#include <functional>
#include <numeric>

#include <algorithm>
#include <cmath>
#include <string>

#include "shaders/nn/bcast_params.h"
#include "shaders/nn/channel_ops_params.h"
#include "shaders/nn/eltwise_params.h"
#include "shaders/nn/global_pool_params.h"
#include "shaders/nn/pool_params.h"
#include "shaders/nn/rows_params.h"
#include "shaders/nn/resize_params.h"
#include "shaders/nn/roi_align_params.h"
#include "vk/context.hpp"
#include "vk/error.hpp"
#include "vk/kernel.hpp"
#include "vk/shader_table.hpp"
#include "vk/recorder.hpp"

namespace osop::nn {
namespace {

constexpr VkFormat kF4 = VK_FORMAT_R32G32B32A32_SFLOAT;
constexpr uint32_t kWg = 64;

// One dispatch of a per-texel operator with kWg invocations a workgroup.
template <class Shader, class Params>
void run(vk::Context& ctx, vk::Recorder& rec, const Shader& shader, std::initializer_list<vk::BufferSpan> b, const Params& p,
         vk::Grid g) {
  vk::Kernel& k = ctx.kernels().get(shader, {{Shader::local_size_x, kWg}});
  rec.dispatch(k, b, p, g, shader.name);
}

uint32_t pixels(const Tensor& t) { return uint32_t(t.height * t.width); }

}  // namespace

void eltwise(vk::Context& ctx, vk::Recorder& rec, Eltwise op, const Tensor& a, const Tensor& b, const Tensor& out) {
  if (a.channels != b.channels || a.height != b.height || a.width != b.width || out.channels != a.channels ||
      out.height != a.height || out.width != a.width)
    throw vk::Error("eltwise: operands " + a.shape() + " and " + b.shape() + " and output " + out.shape() + " must match");
  namespace sh = vk::shaders;
  const sh::Eltwise& k = op == Eltwise::Add ? sh::eltwise_add : op == Eltwise::Sub ? sh::eltwise_sub : sh::eltwise_mul;
  run(ctx, rec, k, {a.buffer.span().as_texels(kF4), b.buffer.span().as_texels(kF4), out.buffer.span().as_texels(kF4)},
      shader::EltwiseParams{uint32_t(a.c4()), pixels(a)}, {pixels(a), uint32_t(a.c4()), 1});
}

std::vector<int64_t> broadcast_dims(const std::vector<int64_t>& a, const std::vector<int64_t>& b) {
  const size_t r = std::max(a.size(), b.size());
  std::vector<int64_t> out(r);
  for (size_t i = 0; i < r; ++i) {
    const int64_t da = i < r - a.size() ? 1 : a[i - (r - a.size())], db = i < r - b.size() ? 1 : b[i - (r - b.size())];
    if (da != db && da != 1 && db != 1) throw vk::Error("eltwise: shapes do not broadcast (" + std::to_string(da) + " vs " + std::to_string(db) + ")");
    out[i] = std::max(da, db);
  }
  return out;
}

void eltwise_broadcast(vk::Context& ctx, vk::Recorder& rec, Eltwise op, const Tensor& a, const std::vector<int64_t>& a_dims,
                       const Tensor& b, const std::vector<int64_t>& b_dims, const Tensor& out, float modulo) {
  const std::vector<int64_t> od = broadcast_dims(a_dims, b_dims);
  if (od.size() > 4) throw vk::Error("eltwise: broadcasting handles up to 4 dims, got " + std::to_string(od.size()));
  const auto numel = [](const std::vector<int64_t>& d) { return std::accumulate(d.begin(), d.end(), int64_t(1), std::multiplies<>()); };
  const auto flat = [](const Tensor& t, int64_t n) { return t.channels == 1 && t.height == 1 && t.width == n; };
  if (!flat(a, numel(a_dims)) || !flat(b, numel(b_dims)) || !flat(out, numel(od)))
    throw vk::Error("eltwise: broadcasting wants flat 1 x 1 x n tensors matching their dims, got " + a.shape() + ", " + b.shape() +
                    ", " + out.shape());
  // Right-aligned 4-D strides, 0 where a dim of 1 is broadcast.
  const auto strides = [&](const std::vector<int64_t>& d) {
    std::array<uint32_t, 4> st{0, 0, 0, 0};
    int64_t s = 1;
    for (int i = 3, j = int(d.size()) - 1; i >= 0; --i, --j) {
      const int64_t len = j >= 0 ? d[size_t(j)] : 1;
      const int64_t full = i - (4 - int(od.size())) >= 0 ? od[size_t(i - (4 - int(od.size())))] : 1;
      st[size_t(i)] = len == 1 && full != 1 ? 0u : uint32_t(s);
      s *= len;
    }
    return st;
  };
  const auto sa = strides(a_dims), sb = strides(b_dims);
  std::array<uint32_t, 4> d4{1, 1, 1, 1};
  for (size_t i = 0; i < od.size(); ++i) d4[4 - od.size() + i] = uint32_t(od[i]);
  shader::BcastParams p{};
  p.n = uint32_t(numel(od)), p.d1 = d4[1], p.d2 = d4[2], p.d3 = d4[3];
  p.a0 = sa[0], p.a1 = sa[1], p.a2 = sa[2], p.a3 = sa[3], p.b0 = sb[0], p.b1 = sb[1], p.b2 = sb[2], p.b3 = sb[3];
  p.modulo = modulo;
  namespace sh = vk::shaders;
  const sh::EltwiseBcast& k = op == Eltwise::Add ? sh::eltwise_bcast_add : op == Eltwise::Sub ? sh::eltwise_bcast_sub : sh::eltwise_bcast_mul;
  run(ctx, rec, k, {a.buffer.span().as_texels(kF4), b.buffer.span().as_texels(kF4), out.buffer.span().as_texels(kF4)}, p, {p.n, 1, 1});
}

void unary(vk::Context& ctx, vk::Recorder& rec, Unary op, const Tensor& x, const Tensor& y) {
  if (x.channels != y.channels || x.height != y.height || x.width != y.width)
    throw vk::Error("activation: input " + x.shape() + " and output " + y.shape() + " must match");
  run(ctx, rec, op == Unary::ReLU ? vk::shaders::relu : vk::shaders::sigmoid,
      {x.buffer.span().as_texels(kF4), x.buffer.span().as_texels(kF4), y.buffer.span().as_texels(kF4)},
      shader::EltwiseParams{uint32_t(x.c4()), pixels(x)}, {pixels(x), uint32_t(x.c4()), 1});
}

namespace {
shader::PoolParams pool_params(const PoolShape& s, const Tensor& x, const Tensor& y) {
  const int span_y = (s.kh - 1) * s.dilation_y + 1, span_x = (s.kw - 1) * s.dilation_x + 1;
  if (s.kh <= 0 || s.kw <= 0 || s.stride_y <= 0 || s.stride_x <= 0 || s.dilation_y <= 0 || s.dilation_x <= 0 || s.pad_y < 0 ||
      s.pad_x < 0 || s.bottom() < 0 || s.right() < 0 || s.pad_y >= span_y || s.pad_x >= span_x || s.bottom() >= span_y ||
      s.right() >= span_x)
    throw vk::Error("pool2d: invalid window, stride, dilation or padding");
  if (y.channels != x.channels || y.height != s.out_h(x.height) || y.width != s.out_w(x.width) || y.height <= 0 || y.width <= 0)
    throw vk::Error("pool2d: input " + x.shape() + " gives " + std::to_string(x.channels) + "x" +
                    std::to_string(s.out_h(x.height)) + "x" + std::to_string(s.out_w(x.width)) + ", output is " + y.shape());
  shader::PoolParams p{};
  p.c4 = uint32_t(x.c4()), p.in_h = x.height, p.in_w = x.width, p.out_h = y.height, p.out_w = y.width;
  p.kh = s.kh, p.kw = s.kw, p.stride_y = s.stride_y, p.stride_x = s.stride_x, p.pad_y = s.pad_y, p.pad_x = s.pad_x;
  p.pad_y_end = s.bottom(), p.pad_x_end = s.right(), p.dil_y = s.dilation_y, p.dil_x = s.dilation_x;
  p.flags = s.count_include_pad ? 1u : 0u;
  return p;
}
}  // namespace

void pool2d(vk::Context& ctx, vk::Recorder& rec, const PoolShape& s, const Tensor& x, const Tensor& y) {
  run(ctx, rec, s.max ? vk::shaders::max_pool2d : vk::shaders::avg_pool2d, {x.buffer.span().as_texels(kF4), y.buffer.span().as_texels(kF4)},
      pool_params(s, x, y), {pixels(y), uint32_t(y.c4()), 1});
}

void max_pool2d_indices(vk::Context& ctx, vk::Recorder& rec, const PoolShape& s, const Tensor& x, const Tensor& y,
                        const Tensor& indices, bool column_major) {
  if (!s.max) throw vk::Error("max_pool2d_indices: an average pool has no indices");
  if (indices.channels != y.channels || indices.height != y.height || indices.width != y.width)
    throw vk::Error("max_pool2d_indices: indices " + indices.shape() + " must have the output's shape " + y.shape());
  shader::PoolParams p = pool_params(s, x, y);
  p.flags |= column_major ? 2u : 0u;
  run(ctx, rec, vk::shaders::max_pool2d_indices,
      {x.buffer.span().as_texels(kF4), y.buffer.span().as_texels(kF4), indices.buffer.span().as_texels(kF4)}, p,
      {pixels(y), uint32_t(y.c4()), 1});
}

void global_avg_pool(vk::Context& ctx, vk::Recorder& rec, const Tensor& x, const Tensor& y) {
  if (y.channels != x.channels || y.height != 1 || y.width != 1)
    throw vk::Error("global_avg_pool: input " + x.shape() + " needs a " + std::to_string(x.channels) + "x1x1 output, got " + y.shape());
  run(ctx, rec, vk::shaders::global_avg_pool, {x.buffer.span().as_texels(kF4), y.buffer.span().as_texels(kF4)},
      shader::GlobalPoolParams{uint32_t(x.c4()), pixels(x)}, {uint32_t(x.c4()), 1, 1});
}

void resize(vk::Context& ctx, vk::Recorder& rec, const ResizeSpec& s, const Tensor& x, const Tensor& y) {
  if (y.channels != x.channels) throw vk::Error("resize: input " + x.shape() + " and output " + y.shape() + " differ in channels");
  shader::ResizeParams p{};
  p.c4 = uint32_t(x.c4()), p.in_h = x.height, p.in_w = x.width, p.out_h = y.height, p.out_w = y.width;
  p.coord = uint32_t(s.coord), p.nearest = uint32_t(s.nearest);
  p.scale_y = s.scale_y > 0 ? s.scale_y : float(y.height) / float(x.height);
  p.scale_x = s.scale_x > 0 ? s.scale_x : float(y.width) / float(x.width);
  p.cubic_a = s.cubic_a, p.exclude_outside = s.exclude_outside ? 1u : 0u;
  p.roi_y0 = s.roi_y0, p.roi_x0 = s.roi_x0, p.roi_y1 = s.roi_y1, p.roi_x1 = s.roi_x1, p.extrapolation = s.extrapolation;
  namespace sh = vk::shaders;
  run(ctx, rec, s.cubic ? sh::resize_cubic : s.linear ? sh::resize_linear : sh::resize_nearest,
      {x.buffer.span().as_texels(kF4), y.buffer.span().as_texels(kF4)}, p, {pixels(y), uint32_t(y.c4()), 1});
}

void resize(vk::Context& ctx, vk::Recorder& rec, ResizeMode mode, const Tensor& x, const Tensor& y) {
  ResizeSpec s;
  s.linear = mode != ResizeMode::Nearest;
  s.coord = mode == ResizeMode::LinearAlignCorners ? ResizeSpec::Coord::AlignCorners
            : mode == ResizeMode::LinearAsymmetric || mode == ResizeMode::Nearest ? ResizeSpec::Coord::Asymmetric
                                                                                 : ResizeSpec::Coord::HalfPixel;
  s.nearest = ResizeSpec::Nearest::Floor;
  resize(ctx, rec, s, x, y);
}

void roi_align(vk::Context& ctx, vk::Recorder& rec, const RoiAlignSpec& s, const Roi& roi, const Tensor& x, const Tensor& y) {
  if (y.channels != x.channels) throw vk::Error("roi_align: input " + x.shape() + " and output " + y.shape() + " differ in channels");
  shader::RoiAlignParams p{};
  p.c4 = uint32_t(x.c4()), p.in_h = x.height, p.in_w = x.width, p.out_h = y.height, p.out_w = y.width;
  const float off = s.half_pixel ? 0.5f : 0.0f;
  p.x0 = roi.x0 - off, p.y0 = roi.y0 - off, p.w = roi.x1 - roi.x0, p.h = roi.y1 - roi.y0;
  if (!s.half_pixel) p.w = std::max(p.w, 1.0f), p.h = std::max(p.h, 1.0f);
  p.grid_h = uint32_t(s.sampling > 0 ? s.sampling : std::max(1, int(std::ceil(p.h / float(y.height)))));
  p.grid_w = uint32_t(s.sampling > 0 ? s.sampling : std::max(1, int(std::ceil(p.w / float(y.width)))));
  p.max_mode = s.max ? 1u : 0u;
  run(ctx, rec, vk::shaders::roi_align, {x.buffer.span().as_texels(kF4), y.buffer.span().as_texels(kF4)}, p,
      {pixels(y), uint32_t(y.c4()), 1});
}

void softmax_channels(vk::Context& ctx, vk::Recorder& rec, const Tensor& x, const Tensor& y) {
  if (y.channels != x.channels || y.height != x.height || y.width != x.width)
    throw vk::Error("softmax: input " + x.shape() + " and output " + y.shape() + " must match");
  shader::ChannelOpsParams p{};
  p.c4 = uint32_t(y.c4()), p.pixels = pixels(x), p.channels = uint32_t(x.channels);
  run(ctx, rec, vk::shaders::softmax_channels, {x.buffer.span().as_texels(kF4), y.buffer.span().as_texels(kF4)}, p,
      {pixels(x), 1, 1});
}

void argmax_channels(vk::Context& ctx, vk::Recorder& rec, const Tensor& x, const Tensor& y, bool last_of_ties) {
  if (y.channels != 1 || y.height != x.height || y.width != x.width)
    throw vk::Error("argmax: input " + x.shape() + " needs a 1x" + std::to_string(x.height) + "x" + std::to_string(x.width) +
                    " output, got " + y.shape());
  shader::ChannelOpsParams p{};
  p.c4 = uint32_t(y.c4()), p.pixels = pixels(x), p.channels = uint32_t(x.channels);
  p.flags = last_of_ties ? 1u : 0u;
  run(ctx, rec, vk::shaders::argmax_channels, {x.buffer.span().as_texels(kF4), y.buffer.span().as_texels(kF4)}, p,
      {pixels(x), 1, 1});
}

void concat_channels(vk::Context& ctx, vk::Recorder& rec, const Tensor& a, const Tensor& b, const Tensor& y) {
  if (a.height != b.height || a.width != b.width || y.height != a.height || y.width != a.width ||
      y.channels != a.channels + b.channels)
    throw vk::Error("concat: " + a.shape() + " and " + b.shape() + " do not concatenate into " + y.shape());
  shader::ChannelOpsParams p{};
  p.c4 = uint32_t(y.c4()), p.pixels = pixels(y), p.channels = uint32_t(a.channels), p.channels_b = uint32_t(b.channels);
  run(ctx, rec, vk::shaders::concat_channels,
      {a.buffer.span().as_texels(kF4), b.buffer.span().as_texels(kF4), y.buffer.span().as_texels(kF4)}, p,
      {pixels(y), 1, 1});
}

void to_rows(vk::Context& ctx, vk::Recorder& rec, const Tensor& x, const vk::Buffer& rows, uint32_t ld) {
  const uint64_t bytes = uint64_t(x.height) * x.width * ld * 4;
  if (ld < uint32_t(x.channels))
    throw vk::Error("to_rows: row stride " + std::to_string(ld) + " must be >= " + std::to_string(x.channels) + " channels");
  if (rows.size() < bytes) throw vk::Error("to_rows: the output buffer is smaller than " + x.shape() + " rows of " + std::to_string(ld));
  const shader::RowsParams p{uint32_t(x.c4()), pixels(x), uint32_t(x.channels), ld};
  run(ctx, rec, vk::shaders::to_rows, {x.buffer.span().as_texels(kF4), rows.span(0, bytes)}, p, {pixels(x), (ld + 3) / 4, 1});
}

void from_rows(vk::Context& ctx, vk::Recorder& rec, const vk::Buffer& rows, uint32_t ld, const Tensor& y) {
  const uint64_t bytes = uint64_t(y.height) * y.width * ld * 4;
  if (ld < uint32_t(y.channels))
    throw vk::Error("from_rows: row stride " + std::to_string(ld) + " must be >= " + std::to_string(y.channels) + " channels");
  if (rows.size() < bytes) throw vk::Error("from_rows: the input buffer is smaller than " + y.shape() + " rows of " + std::to_string(ld));
  const shader::RowsParams p{uint32_t(y.c4()), pixels(y), uint32_t(y.channels), ld};
  run(ctx, rec, vk::shaders::from_rows, {rows.span(0, bytes).as_texels(VK_FORMAT_R32_SFLOAT), y.buffer.span().as_texels(kF4)}, p,
      {pixels(y), uint32_t(y.c4()), 1});
}

}  // namespace osop::nn
