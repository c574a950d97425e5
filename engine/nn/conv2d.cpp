#include "nn/conv2d.hpp"

#include <cmath>

#include <algorithm>
#include <string>

#include "shaders/nn/conv_params.h"
#include "vk/context.hpp"
#include "vk/error.hpp"
#include "vk/kernel.hpp"
#include "vk/recorder.hpp"
#include "vk/scheduler.hpp"
#include "vk/shader_table.hpp"
#include "vk/tile_store.hpp"

namespace osop::nn {

using Conv2dK = vk::shaders::Conv2d;        // its specialization-constant ids
using DwK = vk::shaders::DepthwiseConv;
namespace {
constexpr VkFormat kF4 = VK_FORMAT_R32G32B32A32_SFLOAT;
}

void fold_batch_norm(std::vector<float>& w, std::vector<float>& b, const std::vector<float>& gamma, const std::vector<float>& beta,
                     const std::vector<float>& mean, const std::vector<float>& var, float eps) {
  const size_t oc = gamma.size();
  if (oc == 0 || beta.size() != oc || mean.size() != oc || var.size() != oc || w.size() % oc || (!b.empty() && b.size() != oc))
    throw vk::Error("fold_batch_norm: " + std::to_string(oc) + " channels do not match the weights (" + std::to_string(w.size()) +
                    ") or the bias (" + std::to_string(b.size()) + ")");
  if (b.empty()) b.assign(oc, 0.0f);
  const size_t per = w.size() / oc;
  for (size_t c = 0; c < oc; ++c) {
    if (!(var[c] + eps > 0)) throw vk::Error("fold_batch_norm: variance of channel " + std::to_string(c) + " is negative");
    const double scale = gamma[c] / std::sqrt(double(var[c]) + eps);
    for (size_t i = 0; i < per; ++i) w[c * per + i] = float(w[c * per + i] * scale);
    b[c] = float((b[c] - mean[c]) * scale + beta[c]);
  }
}

Conv2d::Conv2d(vk::Context& ctx, vk::Scheduler& sched, const ConvShape& s, const std::vector<float>& w,
               const std::vector<float>& b)
    : ctx_(ctx), s_(s) {
  if (s.in_c <= 0 || s.out_c <= 0 || s.kh <= 0 || s.kw <= 0 || s.stride_y <= 0 || s.stride_x <= 0 || s.pad_y < 0 ||
      s.pad_x < 0 || s.pad_y_end < -1 || s.pad_x_end < -1 || s.dilation_y <= 0 || s.dilation_x <= 0 || s.groups <= 0 || s.in_c % s.groups || s.out_c % s.groups)
    throw vk::Error("conv2d: invalid shape (groups must divide both channel counts)");
  // Grouped weights are out_c x (in_c / groups) x kh x kw; the kernel runs them as one
  // dense convolution whose weights are zero across groups (exact; costs `groups` times
  // the FLOPs, fine for the small group counts of osop's networks).
  const int gin = s.in_c / s.groups, gout = s.out_c / s.groups;
  const size_t n = size_t(s.out_c) * gin * s.kh * s.kw;
  if (w.size() != n)
    throw vk::Error("conv2d: weights hold " + std::to_string(w.size()) + " values, the shape " + std::to_string(s.out_c) +
                    "x" + std::to_string(gin) + "x" + std::to_string(s.kh) + "x" + std::to_string(s.kw) + " needs " +
                    std::to_string(n));
  if (!b.empty() && b.size() != size_t(s.out_c))
    throw vk::Error("conv2d: bias holds " + std::to_string(b.size()) + " values for " + std::to_string(s.out_c) + " outputs");
  // [out_c4*4][kh][kw][in_c4] texels of 4 input channels; padded channels are zero.
  const int ic4 = (s.in_c + 3) / 4, oc4 = (s.out_c + 3) / 4;
  std::vector<float> packed(size_t(oc4) * 4 * s.kh * s.kw * ic4 * 4, 0.0f);
  for (int co = 0; co < s.out_c; ++co)
    for (int cg = 0; cg < gin; ++cg) {
      const int ci = (co / gout) * gin + cg;
      for (int y = 0; y < s.kh; ++y)
        for (int x = 0; x < s.kw; ++x)
          packed[(((size_t(co) * s.kh + y) * s.kw + x) * ic4 + ci / 4) * 4 + ci % 4] =
              w[((size_t(co) * gin + cg) * s.kh + y) * s.kw + x];
    }
  std::vector<float> bias(size_t(oc4) * 4, 0.0f);
  std::copy(b.begin(), b.end(), bias.begin());
  weights_ = vk::Buffer(ctx, packed.size() * 4, vk::MemoryUsage::Device, "conv weights");
  bias_ = vk::Buffer(ctx, bias.size() * 4, vk::MemoryUsage::Device, "conv bias");
  sched.upload(weights_, packed.data(), packed.size() * 4);
  sched.upload(bias_, bias.data(), bias.size() * 4);
}

namespace {
// The per-image input height of a batch stacked along the height.
int image_height(const char* op, const Tensor& x, int batch) {
  if (batch < 1 || x.height % batch)
    throw vk::Error(std::string(op) + ": input " + x.shape() + " does not hold " + std::to_string(batch) + " images stacked along the height");
  return x.height / batch;
}

// The push constants of both convolution kernels (conv2d.comp, depthwise_conv.comp).
shader::ConvParams conv_params(const ConvShape& s, const Tensor& x, const Tensor& y, int batch) {
  const int ih = x.height / batch;
  const ConvShape::Pads pads = s.pads(ih, x.width);
  shader::ConvParams p{};
  p.in_c4 = x.c4(), p.in_h = ih, p.in_w = x.width;
  p.out_c4 = y.c4(), p.out_h = s.out_h(ih), p.out_w = s.out_w(x.width);
  p.kh = s.kh, p.kw = s.kw, p.stride_y = s.stride_y, p.stride_x = s.stride_x;
  p.pad_y = pads.top, p.pad_x = pads.left, p.dilation_y = s.dilation_y, p.dilation_x = s.dilation_x;
  p.batch = uint32_t(batch);
  return p;
}
}  // namespace

ConvTile default_conv_tile(const vk::Context& ctx) {
  const auto& caps = ctx.caps();
  return caps.is_cpu ? ConvTile{caps.subgroup_size, 8, 12} : ConvTile{64, 8, 2};
}

void Conv2d::record(vk::Recorder& rec, const Tensor& x, const Tensor& y, int batch, ConvTile tile) const {
  const int ih = image_height("conv2d", x, batch);
  const int oh = s_.out_h(ih), ow = s_.out_w(x.width);
  if (x.channels != s_.in_c)
    throw vk::Error("conv2d: input has " + std::to_string(x.channels) + " channels, the layer expects " + std::to_string(s_.in_c));
  if (y.channels != s_.out_c || y.height != oh * batch || y.width != ow)
    throw vk::Error("conv2d: output is " + y.shape() + " but the layer produces " + std::to_string(s_.out_c) + "x" +
                    std::to_string(oh * batch) + "x" + std::to_string(ow));
  if (oh <= 0 || ow <= 0) throw vk::Error("conv2d: the input is smaller than the kernel");
  const auto& caps = ctx_.caps();
  // lavapipe, 3x3 64->64 at 128x128 (WG 16, TM x TN): 16x8 8.9, 32x8 6.8 (past LLVM's
  // cliff), 16x4 33.2, 8x8 35.1, 8x12 41.0 GFLOP/s. GPUs: untuned moderate tiles.
  // Small maps (MobileNetV2's 14x14 and 7x7 layers, a 1x1 classifier) leave most of a
  // 16 x 12-pixel workgroup idle: there a taller channel tile over fewer pixels wins
  // (320 -> 1280 at 7x7: 12 -> 27 GFLOP/s with 16 x 4).
  // Large maps take the device's tuned tile (vk/tile_store.hpp) unless `tile` is given.
  const uint32_t pixels = uint32_t(oh) * ow * uint32_t(batch);  // all images
  const bool small = caps.is_cpu && pixels <= 1024;
  if (!tile.workgroup) {
    tile = default_conv_tile(ctx_);
    if (const auto t = vk::tuned_tile(ctx_, "conv2d")) tile = {(*t)[0], (*t)[1], (*t)[2]};
  }
  const uint32_t wg = small ? caps.subgroup_size : tile.workgroup, tm = small ? 16 : tile.tm, tn = small ? 4 : tile.tn;
  // Fewer pixels than lanes (a fully connected layer on a 1x1 map): lanes over channels.
  const uint32_t channel_lanes = pixels < wg ? 1 : 0;
  vk::Kernel& k = ctx_.kernels().get(vk::shaders::conv2d, {{Conv2dK::local_size_x, wg}, {Conv2dK::tm, tm}, {Conv2dK::tn, tn},
                                                           {Conv2dK::activation, uint32_t(s_.activation)}, {Conv2dK::channel_lanes, channel_lanes}});
  const shader::ConvParams p = conv_params(s_, x, y, batch);
  const uint32_t out_ch = uint32_t(y.c4()) * 4;
  const uint32_t gx = channel_lanes ? (pixels + tn - 1) / tn : (pixels + wg * tn - 1) / (wg * tn);
  const uint32_t gy = channel_lanes ? (out_ch + tm * wg - 1) / (tm * wg) : (out_ch + tm - 1) / tm;
  rec.dispatch(k, {x.buffer.span().as_texels(kF4), weights_.span().as_texels(kF4), bias_.span().as_texels(kF4),
                   y.buffer.span().as_texels(kF4)},
               p, {gx * wg, gy, 1}, label_.c_str());
}

DepthwiseConv2d::DepthwiseConv2d(vk::Context& ctx, vk::Scheduler& sched, const ConvShape& s, const std::vector<float>& w,
                                 const std::vector<float>& b)
    : ctx_(ctx), s_(s) {
  if (s.in_c <= 0 || s.out_c != s.in_c || s.groups != s.in_c || s.kh <= 0 || s.kw <= 0 || s.stride_y <= 0 || s.stride_x <= 0 ||
      s.pad_y < 0 || s.pad_x < 0 || s.pad_y_end < -1 || s.pad_x_end < -1 || s.dilation_y <= 0 || s.dilation_x <= 0)
    throw vk::Error("depthwise conv: invalid shape (in_c, out_c and groups must be equal: depth multiplier 1)");
  const size_t taps = size_t(s.kh) * s.kw;
  if (w.size() != size_t(s.out_c) * taps)
    throw vk::Error("depthwise conv: weights hold " + std::to_string(w.size()) + " values, " + std::to_string(s.out_c) + "x1x" +
                    std::to_string(s.kh) + "x" + std::to_string(s.kw) + " needs " + std::to_string(size_t(s.out_c) * taps));
  if (!b.empty() && b.size() != size_t(s.out_c))
    throw vk::Error("depthwise conv: bias holds " + std::to_string(b.size()) + " values for " + std::to_string(s.out_c) + " channels");
  // [c4][kh][kw] texels of 4 channels; padded channels are zero.
  const int c4 = (s.out_c + 3) / 4;
  std::vector<float> packed(size_t(c4) * taps * 4, 0.0f), bias(size_t(c4) * 4, 0.0f);
  for (int c = 0; c < s.out_c; ++c)
    for (size_t t = 0; t < taps; ++t) packed[((size_t(c / 4) * taps) + t) * 4 + c % 4] = w[size_t(c) * taps + t];
  std::copy(b.begin(), b.end(), bias.begin());
  weights_ = vk::Buffer(ctx, packed.size() * 4, vk::MemoryUsage::Device, "depthwise weights");
  bias_ = vk::Buffer(ctx, bias.size() * 4, vk::MemoryUsage::Device, "depthwise bias");
  sched.upload(weights_, packed.data(), packed.size() * 4);
  sched.upload(bias_, bias.data(), bias.size() * 4);
}

double DepthwiseConv2d::bytes(int in_h, int in_w) const {
  return 16.0 * ((s_.in_c + 3) / 4) * (double(in_h) * in_w + double(s_.out_h(in_h)) * s_.out_w(in_w));
}

void DepthwiseConv2d::record(vk::Recorder& rec, const Tensor& x, const Tensor& y, int batch) const {
  const int ih = image_height("depthwise conv", x, batch);
  const int oh = s_.out_h(ih), ow = s_.out_w(x.width);
  if (x.channels != s_.in_c)
    throw vk::Error("depthwise conv: input has " + std::to_string(x.channels) + " channels, the layer expects " +
                    std::to_string(s_.in_c));
  if (oh <= 0 || ow <= 0) throw vk::Error("depthwise conv: the input " + x.shape() + " is smaller than the kernel");
  if (y.channels != s_.out_c || y.height != oh * batch || y.width != ow)
    throw vk::Error("depthwise conv: output is " + y.shape() + " but the layer produces " + std::to_string(s_.out_c) + "x" +
                    std::to_string(oh * batch) + "x" + std::to_string(ow));
  const auto& caps = ctx_.caps();
  // TN adjacent outputs per invocation share their window rows' fetches; on a GPU one
  // output per invocation keeps more threads in flight.
  const uint32_t wg = caps.is_cpu ? caps.subgroup_size : 64, tn = caps.is_cpu ? 8 : 1;
  vk::Kernel& k = ctx_.kernels().get(vk::shaders::depthwise_conv, {{DwK::local_size_x, wg}, {DwK::kh, uint32_t(s_.kh)}, {DwK::kw, uint32_t(s_.kw)},
                                                                   {DwK::activation, uint32_t(s_.activation)}, {DwK::tn, tn},
                                                                   {DwK::stride, uint32_t(s_.stride_x)}, {DwK::dil, uint32_t(s_.dilation_x)}});
  const shader::ConvParams p = conv_params(s_, x, y, batch);
  const uint32_t runs = uint32_t(oh) * uint32_t(batch) * ((uint32_t(ow) + tn - 1) / tn);
  rec.dispatch(k, {x.buffer.span().as_texels(kF4), weights_.span().as_texels(kF4), bias_.span().as_texels(kF4),
                   y.buffer.span().as_texels(kF4)},
               p, {(runs + wg - 1) / wg * wg, uint32_t(y.c4()), 1}, label_.c_str());
}

}  // namespace osop::nn
