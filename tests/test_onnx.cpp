// Conformance of osop's network operators against an independent suite: the ONNX
// project's node test vectors (Debian's libonnx-testdata). Every vector whose single node
// is an operator osop implements is read (model.onnx attributes, input/output .pb
// tensors), run on the engine and compared within 1e-4 (absolute, plus 1e-4 relative),
// every output (MaxPool's indices too); a vector outside what osop's operators do is
// skipped with the reason. The test prints how many ran, passed and were skipped, and
// fails on any mismatch. 1-D pooling runs as a 1 x w image, 3-D pooling as two separable
// 2-D pools (exact without padding); uint8 tensors as exact f32 integers (Add/Sub/Mul wrap
// modulo 256 in the kernel).
#include <array>
#include <filesystem>
#include <functional>
#include <map>
#include <numeric>

#include "nn/conv2d.hpp"
#include "nn/ops.hpp"
#include "onnx_reader.hpp"
#include "vk/recorder.hpp"
#include "vk_fixture.hpp"

namespace osop::test {
namespace {

namespace fs = std::filesystem;
using onnx::Node;
using OTensor = onnx::Tensor;
const char* kSuite = "/usr/share/libonnx-testdata/data/node";

struct Skip {
  std::string why;
};

class OnnxTest : public VkTest {
 public:
  vk::Context& ctx_public() { return ctx(); }
  vk::Scheduler& sched_public() { return sched(); }
  nn::Tensor upload_public(const std::vector<float>& chw, int c, int h, int w) { return upload(chw, c, h, w); }
  std::vector<float> download_public(const nn::Tensor& t) { return download(t); }
  std::vector<float> run_public(std::function<void(vk::Recorder&)> f, const nn::Tensor& out) { return run(f, out); }

 protected:
  nn::Tensor upload(const std::vector<float>& chw, int c, int h, int w) {
    nn::Tensor t = nn::make_tensor(ctx(), c, h, w, "onnx in");
    const auto p = nn::pack_c4(chw, c, h, w);
    sched().upload(t.buffer, p.data(), p.size() * 4);
    return t;
  }
  std::vector<float> download(const nn::Tensor& t) {
    return nn::unpack_c4(sched().download<float>(t.buffer, t.texels() * 4), t.channels, t.height, t.width);
  }
  std::vector<float> run(std::function<void(vk::Recorder&)> f, const nn::Tensor& out) {
    vk::Recorder r = sched().record();
    f(r);
    sched().run(r);
    return download(out);
  }
};

std::vector<float> floats(const OTensor& t) { return std::vector<float>(t.values.begin(), t.values.end()); }
void need_float(const OTensor& t) {
  if (t.data_type != 1) throw Skip{"integer or non-f32 tensors"};
}
// f32, or uint8 (exact as f32): returns the wrap-around modulus (0 for f32).
float need_float_or_u8(const OTensor& t) {
  if (t.data_type == 2) return 256.0f;
  need_float(t);
  return 0.0f;
}
void need_4d_batch1(const OTensor& t) {
  if (t.dims.size() != 4) throw Skip{std::to_string(t.dims.size()) + "-D input (osop's operators are 2-D, batch 1)"};
  if (t.dims[0] != 1) throw Skip{"batch > 1"};
}
int64_t prod(const std::vector<int64_t>& d, size_t a, size_t b) {
  int64_t p = 1;
  for (size_t i = a; i < b; ++i) p *= d[i];
  return p;
}
size_t axis_of(int64_t axis, size_t rank) { return size_t(axis < 0 ? axis + int64_t(rank) : axis); }

// x[outer][len][inner] <-> chw[len][outer][inner]: the axis becomes the channel axis.
std::vector<float> to_channels(const std::vector<float>& x, int64_t outer, int64_t len, int64_t inner) {
  std::vector<float> y(x.size());
  for (int64_t o = 0; o < outer; ++o)
    for (int64_t c = 0; c < len; ++c)
      for (int64_t i = 0; i < inner; ++i) y[size_t((c * outer + o) * inner + i)] = x[size_t((o * len + c) * inner + i)];
  return y;
}
std::vector<float> from_channels(const std::vector<float>& y, int64_t outer, int64_t len, int64_t inner) {
  std::vector<float> x(y.size());
  for (int64_t o = 0; o < outer; ++o)
    for (int64_t c = 0; c < len; ++c)
      for (int64_t i = 0; i < inner; ++i) x[size_t((o * len + c) * inner + i)] = y[size_t((c * outer + o) * inner + i)];
  return x;
}

// Conv's pads as top, left, bottom, right (the engine's conv takes asymmetric padding).
std::array<int, 4> conv_pads(const Node& n, int64_t h, int64_t w, int kh, int kw, int sy, int sx, int dy, int dx) {
  const std::string ap = n.s("auto_pad", "NOTSET");
  std::vector<int64_t> pads = n.ints("pads");
  if (ap == "VALID" || pads.empty()) pads = {0, 0, 0, 0};
  if (ap == "SAME_UPPER" || ap == "SAME_LOWER") {
    const int64_t in[2] = {h, w}, k[2] = {(kh - 1) * dy + 1, (kw - 1) * dx + 1}, s[2] = {sy, sx};
    for (int a = 0; a < 2; ++a) {
      const int64_t out = (in[a] + s[a] - 1) / s[a], total = std::max<int64_t>(0, (out - 1) * s[a] + k[a] - in[a]);
      pads[size_t(a)] = ap == "SAME_UPPER" ? total / 2 : total - total / 2;
      pads[size_t(a) + 2] = total - pads[size_t(a)];
    }
  }
  if (pads.size() != 4) throw Skip{"conv pads of rank " + std::to_string(pads.size() / 2)};
  return {int(pads[0]), int(pads[1]), int(pads[2]), int(pads[3])};
}

// Runs the node; returns output 0 (its dims in out_dims) and any further outputs in extra.
std::vector<float> run_node(OnnxTest& t, const Node& n, int64_t opset, const std::vector<OTensor>& in, std::vector<int64_t>& out_dims,
                            std::vector<std::vector<float>>& extra) {
  vk::Context& ctx = t.ctx_public();
  const std::string& op = n.op_type;
  if (op == "Relu" || op == "Sigmoid") {
    need_float(in[0]);
    const int W = int(in[0].numel());
    nn::Tensor x = t.upload_public(floats(in[0]), 1, 1, W), y = nn::make_tensor(ctx, 1, 1, W);
    out_dims = in[0].dims;
    return t.run_public([&](vk::Recorder& r) { nn::unary(ctx, r, op == "Relu" ? nn::Unary::ReLU : nn::Unary::Sigmoid, x, y); }, y);
  }
  if (op == "Add" || op == "Sub" || op == "Mul") {
    const float modulo = need_float_or_u8(in[0]);
    if (need_float_or_u8(in[1]) != modulo) throw Skip{"mixed element types"};
    const nn::Eltwise e = op == "Add" ? nn::Eltwise::Add : op == "Sub" ? nn::Eltwise::Sub : nn::Eltwise::Mul;
    if (in[0].dims != in[1].dims || modulo > 0) {
      out_dims = nn::broadcast_dims(in[0].dims, in[1].dims);
      const int64_t n_out = prod(out_dims, 0, out_dims.size());
      nn::Tensor a = t.upload_public(floats(in[0]), 1, 1, int(in[0].numel())), b = t.upload_public(floats(in[1]), 1, 1, int(in[1].numel()));
      nn::Tensor y = nn::make_tensor(ctx, 1, 1, int(n_out));
      return t.run_public([&](vk::Recorder& r) { nn::eltwise_broadcast(ctx, r, e, a, in[0].dims, b, in[1].dims, y, modulo); }, y);
    }
    const int W = int(in[0].numel());
    nn::Tensor a = t.upload_public(floats(in[0]), 1, 1, W), b = t.upload_public(floats(in[1]), 1, 1, W), y = nn::make_tensor(ctx, 1, 1, W);
    out_dims = in[0].dims;
    return t.run_public([&](vk::Recorder& r) { nn::eltwise(ctx, r, e, a, b, y); }, y);
  }
  if (op == "Conv") {
    need_float(in[0]), need_4d_batch1(in[0]);
    const auto& X = in[0];
    const auto& Wt = in[1];
    nn::ConvShape s;
    s.in_c = int(X.dims[1]), s.out_c = int(Wt.dims[0]), s.kh = int(Wt.dims[2]), s.kw = int(Wt.dims[3]);
    s.groups = int(n.i("group", 1));
    const auto st = n.ints("strides"), dil = n.ints("dilations");
    s.stride_y = st.empty() ? 1 : int(st[0]), s.stride_x = st.empty() ? 1 : int(st[1]);
    s.dilation_y = dil.empty() ? 1 : int(dil[0]), s.dilation_x = dil.empty() ? 1 : int(dil[1]);
    const auto pads = conv_pads(n, X.dims[2], X.dims[3], s.kh, s.kw, s.stride_y, s.stride_x, s.dilation_y, s.dilation_x);
    s.pad_y = pads[0], s.pad_x = pads[1], s.pad_y_end = pads[2], s.pad_x_end = pads[3];
    const std::vector<float> bias = in.size() > 2 ? floats(in[2]) : std::vector<float>{};
    const int oh = s.out_h(int(X.dims[2])), ow = s.out_w(int(X.dims[3]));
    nn::Tensor x = t.upload_public(floats(X), s.in_c, int(X.dims[2]), int(X.dims[3])), y = nn::make_tensor(ctx, s.out_c, oh, ow);
    out_dims = {1, s.out_c, oh, ow};
    if (s.groups > 1 && s.groups == s.in_c && s.groups == s.out_c) {  // depthwise: its own kernel
      nn::DepthwiseConv2d dw(ctx, t.sched_public(), s, floats(Wt), bias);
      return t.run_public([&](vk::Recorder& r) { dw.record(r, x, y); }, y);
    }
    nn::Conv2d conv(ctx, t.sched_public(), s, floats(Wt), bias);
    return t.run_public([&](vk::Recorder& r) { conv.record(r, x, y); }, y);
  }
  if (op == "MaxPool" || op == "AveragePool") {
    need_float_or_u8(in[0]);
    const auto& X = in[0];
    if (X.dims.size() < 3 || X.dims.size() > 5) throw Skip{std::to_string(X.dims.size()) + "-D input"};
    if (X.dims[0] != 1) throw Skip{"batch > 1"};
    const size_t sd = X.dims.size() - 2;  // spatial dims
    const auto k = n.ints("kernel_shape");
    auto st = n.ints("strides"), dil = n.ints("dilations"), pads = n.ints("pads");
    if (st.empty()) st.assign(sd, 1);
    if (dil.empty()) dil.assign(sd, 1);
    const std::string ap = n.s("auto_pad", "NOTSET");
    if (pads.empty() || ap == "VALID") pads.assign(2 * sd, 0);
    if (ap == "SAME_UPPER" || ap == "SAME_LOWER")
      for (size_t a = 0; a < sd; ++a) {
        const int64_t in_n = X.dims[2 + a], out = (in_n + st[a] - 1) / st[a];
        const int64_t total = std::max<int64_t>(0, (out - 1) * st[a] + (k[a] - 1) * dil[a] + 1 - in_n);
        pads[a] = ap == "SAME_UPPER" ? total / 2 : total - total / 2, pads[a + sd] = total - pads[a];
      }
    nn::PoolShape p;
    p.max = op == "MaxPool";
    p.ceil_mode = n.i("ceil_mode", 0) != 0;
    p.count_include_pad = n.i("count_include_pad", 0) != 0;
    const int c = int(X.dims[1]);
    if (sd == 3) {  // two separable 2-D pools: H x W per depth slice, then depth
      for (size_t a = 0; a < 6; ++a)
        if (pads[a] != 0) throw Skip{"3-D pooling with padding (not separable)"};
      if (p.ceil_mode || dil[0] != 1 || dil[1] != 1 || dil[2] != 1 || n.outputs.size() > 1) throw Skip{"3-D pooling with ceil, dilations or indices"};
      const int D = int(X.dims[2]), H = int(X.dims[3]), W = int(X.dims[4]);
      nn::PoolShape hw = p, dd = p;
      hw.kh = int(k[1]), hw.kw = int(k[2]), hw.stride_y = int(st[1]), hw.stride_x = int(st[2]);
      const int oh = hw.out_h(H), ow = hw.out_w(W);
      nn::Tensor x = t.upload_public(floats(X), c * D, H, W), y1 = nn::make_tensor(ctx, c * D, oh, ow);
      const auto slices = t.run_public([&](vk::Recorder& r) { nn::pool2d(ctx, r, hw, x, y1); }, y1);  // [c][d][oh][ow]
      dd.kh = int(k[0]), dd.kw = 1, dd.stride_y = int(st[0]), dd.stride_x = 1;
      const int od = dd.out_h(D);
      nn::Tensor x2 = t.upload_public(slices, c, D, oh * ow), y2 = nn::make_tensor(ctx, c, od, oh * ow);
      out_dims = {1, c, od, oh, ow};
      return t.run_public([&](vk::Recorder& r) { nn::pool2d(ctx, r, dd, x2, y2); }, y2);
    }
    int H = 1, W = int(X.dims[2]);
    if (sd == 1) {  // 1-D: a 1 x w image
      p.kh = 1, p.kw = int(k[0]), p.stride_y = 1, p.stride_x = int(st[0]), p.dilation_x = int(dil[0]);
      p.pad_x = int(pads[0]), p.pad_x_end = int(pads[1]), p.pad_y = p.pad_y_end = 0;
    } else {
      H = int(X.dims[2]), W = int(X.dims[3]);
      p.kh = int(k[0]), p.kw = int(k[1]), p.stride_y = int(st[0]), p.stride_x = int(st[1]);
      p.dilation_y = int(dil[0]), p.dilation_x = int(dil[1]);
      p.pad_y = int(pads[0]), p.pad_x = int(pads[1]), p.pad_y_end = int(pads[2]), p.pad_x_end = int(pads[3]);
    }
    const int oh = p.out_h(H), ow = p.out_w(W);
    nn::Tensor x = t.upload_public(floats(X), c, H, W), y = nn::make_tensor(ctx, c, oh, ow);
    out_dims = X.dims;
    if (sd == 1) out_dims[2] = ow;
    else out_dims[2] = oh, out_dims[3] = ow;
    if (n.outputs.size() > 1 && !n.outputs[1].empty()) {
      if (!p.max) throw Skip{"indices of an average pool"};
      const bool column_major = n.i("storage_order", 0) != 0;
      nn::Tensor idx = nn::make_tensor(ctx, c, oh, ow);
      const auto got = t.run_public([&](vk::Recorder& r) { nn::max_pool2d_indices(ctx, r, p, x, y, idx, column_major); }, y);
      std::vector<float> ind = t.download_public(idx);  // plane index -> flat N x C x H x W index
      for (size_t i = 0; i < ind.size(); ++i) ind[i] += float((i / size_t(oh * ow)) * size_t(H * W));
      extra.push_back(ind);
      return got;
    }
    return t.run_public([&](vk::Recorder& r) { nn::pool2d(ctx, r, p, x, y); }, y);
  }
  if (op == "GlobalAveragePool") {
    need_float(in[0]), need_4d_batch1(in[0]);
    const auto& X = in[0];
    const int c = int(X.dims[1]);
    nn::Tensor x = t.upload_public(floats(X), c, int(X.dims[2]), int(X.dims[3])), y = nn::make_tensor(ctx, c, 1, 1);
    out_dims = {1, c, 1, 1};
    return t.run_public([&](vk::Recorder& r) { nn::global_avg_pool(ctx, r, x, y); }, y);
  }
  if (op == "Softmax" || op == "ArgMax") {
    need_float(in[0]);
    const auto& X = in[0];
    const size_t rank = X.dims.size();
    const size_t ax = axis_of(n.i("axis", op == "ArgMax" ? 0 : opset >= 13 ? -1 : 1), rank);
    int64_t outer = prod(X.dims, 0, ax), len = X.dims[ax], inner = prod(X.dims, ax + 1, rank);
    if (op == "Softmax" && opset < 13) len = prod(X.dims, ax, rank), inner = 1;  // coerced to 2-D
    const auto chw = to_channels(floats(X), outer, len, inner);
    nn::Tensor x = t.upload_public(chw, int(len), int(outer), int(inner));
    if (op == "Softmax") {
      nn::Tensor y = nn::make_tensor(ctx, int(len), int(outer), int(inner));
      out_dims = X.dims;
      return from_channels(t.run_public([&](vk::Recorder& r) { nn::softmax_channels(ctx, r, x, y); }, y), outer, len, inner);
    }
    const bool last = n.i("select_last_index", 0) != 0;
    nn::Tensor y = nn::make_tensor(ctx, 1, int(outer), int(inner));
    out_dims = X.dims;
    if (n.i("keepdims", 1)) out_dims[ax] = 1;
    else out_dims.erase(out_dims.begin() + long(ax));
    return t.run_public([&](vk::Recorder& r) { nn::argmax_channels(ctx, r, x, y, last); }, y);
  }
  if (op == "Concat") {
    const size_t rank = in[0].dims.size(), ax = axis_of(n.i("axis", 0), rank);
    const int64_t outer = prod(in[0].dims, 0, ax), inner = prod(in[0].dims, ax + 1, rank);
    for (const auto& x : in) need_float(x);
    nn::Tensor acc = t.upload_public(to_channels(floats(in[0]), outer, in[0].dims[ax], inner), int(in[0].dims[ax]), int(outer), int(inner));
    int64_t total = in[0].dims[ax];
    for (size_t k = 1; k < in.size(); ++k) {
      const int64_t len = in[k].dims[ax];
      nn::Tensor b = t.upload_public(to_channels(floats(in[k]), outer, len, inner), int(len), int(outer), int(inner));
      nn::Tensor y = nn::make_tensor(ctx, int(total + len), int(outer), int(inner));
      t.run_public([&](vk::Recorder& r) { nn::concat_channels(ctx, r, acc, b, y); }, y);
      acc = std::move(y);
      total += len;
    }
    out_dims = in[0].dims;
    out_dims[ax] = total;
    return from_channels(t.download_public(acc), outer, total, inner);
  }
  if (op == "Resize") {
    need_float(in[0]), need_4d_batch1(in[0]);
    const auto& X = in[0];
    const std::string mode = n.s("mode", "nearest"), coord = n.s("coordinate_transformation_mode", "half_pixel");
    nn::ResizeSpec s;
    s.linear = mode == "linear", s.cubic = mode == "cubic";
    s.cubic_a = float(n.f("cubic_coeff_a", -0.75)), s.exclude_outside = n.i("exclude_outside", 0) != 0;
    s.extrapolation = float(n.f("extrapolation_value", 0.0));
    using C = nn::ResizeSpec::Coord;
    if (coord == "half_pixel") s.coord = C::HalfPixel;
    else if (coord == "align_corners") s.coord = C::AlignCorners;
    else if (coord == "asymmetric") s.coord = C::Asymmetric;
    else if (coord == "pytorch_half_pixel") s.coord = C::PytorchHalfPixel;
    else if (coord == "tf_half_pixel_for_nn") s.coord = C::TfHalfPixelForNn;
    else if (coord == "tf_crop_and_resize") s.coord = C::TfCropAndResize;
    else throw Skip{"coordinate mode " + coord};
    double roi_h = 1, roi_w = 1;  // the region's share of the image (scales apply to it)
    if (s.coord == C::TfCropAndResize) {
      const OTensor& roi = in[1];
      if (roi.numel() != 8) throw Skip{"tf_crop_and_resize without an N C H W region"};
      if (roi.values[0] != 0 || roi.values[1] != 0 || roi.values[4] != 1 || roi.values[5] != 1) throw Skip{"cropping batch or channels"};
      s.roi_y0 = float(roi.values[2]), s.roi_x0 = float(roi.values[3]), s.roi_y1 = float(roi.values[6]), s.roi_x1 = float(roi.values[7]);
      roi_h = roi.values[6] - roi.values[2], roi_w = roi.values[7] - roi.values[3];
    }
    const std::string nm = n.s("nearest_mode", "round_prefer_floor");
    using N = nn::ResizeSpec::Nearest;
    s.nearest = nm == "round_prefer_ceil" ? N::RoundPreferCeil : nm == "floor" ? N::Floor : nm == "ceil" ? N::Ceil : N::RoundPreferFloor;
    int oh = 0, ow = 0;
    // Inputs: X, roi, scales, sizes (named inputs may be empty).
    const OTensor* scales = nullptr;
    const OTensor* sizes = nullptr;
    for (size_t k = 1; k < in.size(); ++k) {
      if (n.inputs[k].empty() || in[k].numel() == 0) continue;
      if (k == 2) scales = &in[k];
      if (k == 3) sizes = &in[k];
    }
    if (sizes) {
      if (sizes->values[0] != 1 || sizes->values[1] != X.dims[1]) throw Skip{"resizing batch or channels"};
      oh = int(sizes->values[2]), ow = int(sizes->values[3]);
    } else if (scales) {
      if (scales->values[0] != 1 || scales->values[1] != 1) throw Skip{"resizing batch or channels"};
      s.scale_y = float(scales->values[2]), s.scale_x = float(scales->values[3]);
      oh = int(std::floor(X.dims[2] * roi_h * double(s.scale_y))), ow = int(std::floor(X.dims[3] * roi_w * double(s.scale_x)));
    } else {
      throw Skip{"no scales or sizes"};
    }
    const int c = int(X.dims[1]);
    nn::Tensor x = t.upload_public(floats(X), c, int(X.dims[2]), int(X.dims[3])), y = nn::make_tensor(ctx, c, oh, ow);
    out_dims = {1, c, oh, ow};
    return t.run_public([&](vk::Recorder& r) { nn::resize(ctx, r, s, x, y); }, y);
  }
  if (op == "RoiAlign") {
    need_float(in[0]), need_4d_batch1(in[0]);
    if (n.s("mode", "avg") != "avg") throw Skip{"RoiAlign max mode (ONNX's differs from a max of samples)"};
    const auto& X = in[0];
    const auto& rois = in[1];
    const int c = int(X.dims[1]), oh = int(n.i("output_height", 1)), ow = int(n.i("output_width", 1));
    const float scale = float(n.f("spatial_scale", 1.0));
    nn::RoiAlignSpec spec;
    spec.sampling = int(n.i("sampling_ratio", 0));
    spec.half_pixel = n.s("coordinate_transformation_mode", "half_pixel") == "half_pixel";
    nn::Tensor x = t.upload_public(floats(X), c, int(X.dims[2]), int(X.dims[3]));
    std::vector<float> all;
    for (int64_t r = 0; r < rois.dims[0]; ++r) {
      nn::Roi roi{float(rois.values[size_t(r * 4)]) * scale, float(rois.values[size_t(r * 4 + 1)]) * scale,
                  float(rois.values[size_t(r * 4 + 2)]) * scale, float(rois.values[size_t(r * 4 + 3)]) * scale};
      nn::Tensor y = nn::make_tensor(ctx, c, oh, ow);
      const auto got = t.run_public([&](vk::Recorder& rr) { nn::roi_align(ctx, rr, spec, roi, x, y); }, y);
      all.insert(all.end(), got.begin(), got.end());
    }
    out_dims = {rois.dims[0], c, oh, ow};
    return all;
  }
  throw Skip{"operator " + op + " not covered"};
}

const std::map<std::string, int> kCovered = {{"Relu", 0}, {"Sigmoid", 0}, {"Add", 0}, {"Sub", 0}, {"Mul", 0}, {"Conv", 0},
                                             {"MaxPool", 0}, {"AveragePool", 0}, {"GlobalAveragePool", 0}, {"Softmax", 0},
                                             {"ArgMax", 0}, {"Concat", 0}, {"Resize", 0}, {"RoiAlign", 0}};

}  // namespace

class OnnxConformance : public OnnxTest {};

TEST_F(OnnxConformance, NodeTestVectors) {
  if (!fs::is_directory(kSuite)) GTEST_SKIP() << kSuite << " is absent: install Debian's libonnx-testdata to run the ONNX conformance vectors";
  int ran = 0, passed = 0, skipped = 0;
  std::map<std::string, int> skip_reasons;
  std::vector<fs::path> dirs;
  for (const auto& e : fs::directory_iterator(kSuite)) dirs.push_back(e.path());
  std::sort(dirs.begin(), dirs.end());
  for (const auto& dir : dirs) {
    if (!fs::exists(dir / "model.onnx")) continue;
    const onnx::Model m = onnx::read_model((dir / "model.onnx").string());
    if (m.nodes.size() != 1 || !kCovered.count(m.nodes[0].op_type)) continue;  // other operators, or expanded graphs
    const Node& node = m.nodes[0];
    for (const auto& set : fs::directory_iterator(dir)) {
      if (!set.is_directory()) continue;
      // The .pb files are the node's non-empty inputs in order; omitted optional inputs
      // (empty names) stay empty tensors so that indices match the operator's signature.
      std::vector<OTensor> inputs;
      size_t file = 0;
      for (const auto& input_name : node.inputs) {
        const fs::path pb = set.path() / ("input_" + std::to_string(file) + ".pb");
        if (input_name.empty() || !fs::exists(pb)) {
          OTensor empty;
          empty.dims = {0};
          inputs.push_back(empty);
          continue;
        }
        inputs.push_back(onnx::read_tensor(pb.string()));
        ++file;
      }
      const OTensor want = onnx::read_tensor((set.path() / "output_0.pb").string());
      const std::string name = dir.filename().string() + "/" + set.path().filename().string();
      std::vector<int64_t> dims;
      std::vector<float> got;
      std::vector<std::vector<float>> extra;
      try {
        got = run_node(*this, node, m.opset, inputs, dims, extra);
      } catch (const Skip& s) {
        ++skipped, ++skip_reasons[node.op_type + ": " + s.why];
        continue;
      }
      ++ran;
      bool ok = dims == want.dims && got.size() == want.values.size();
      double worst = 0;
      for (size_t i = 0; ok && i < got.size(); ++i) {
        const double err = std::abs(got[i] - want.values[i]), tol = 1e-4 * (1 + std::abs(want.values[i]));
        worst = std::max(worst, err);
        ok = err <= tol;
      }
      std::string bad_output;
      for (size_t k = 0; ok && k < extra.size(); ++k) {  // further outputs (MaxPool's indices)
        const OTensor w = onnx::read_tensor((set.path() / ("output_" + std::to_string(k + 1) + ".pb")).string());
        ok = w.values.size() == extra[k].size();
        for (size_t i = 0; ok && i < w.values.size(); ++i) ok = std::abs(extra[k][i] - w.values[i]) <= 1e-4 * (1 + std::abs(w.values[i]));
        if (!ok) bad_output = "output " + std::to_string(k + 1) + " differs";
      }
      if (ok) ++passed;
      EXPECT_TRUE(ok) << name << ": "
                      << (dims != want.dims ? "output shape differs" : !bad_output.empty() ? bad_output : "max abs error " + std::to_string(worst));
    }
  }
  std::printf("ONNX node conformance (%s): %d vectors ran, %d passed, %d skipped\n", kSuite, ran, passed, skipped);
  for (const auto& [why, count] : skip_reasons) std::printf("  skipped %3d  %s\n", count, why.c_str());
  EXPECT_EQ(passed, ran);
  EXPECT_GE(ran, 40) << "fewer vectors ran than the covered operators have: is the reader broken?";
}

}  // namespace osop::test
