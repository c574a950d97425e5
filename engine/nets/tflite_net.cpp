#include "nets/tflite_net.hpp"

#include <algorithm>

#include "vk/error.hpp"
#include "vk/recorder.hpp"

namespace osop::nets {

namespace tfl = nn::tflite;

Chw chw_of(const tfl::Model& m, int t) {
  const auto& s = m.tensors.at(size_t(t)).shape;
  const auto bad = [&](const std::string& why) { return tfl::Error(m.source + ": " + m.describe_tensor(t) + ": " + why); };
  if (s.empty() || s[0] != 1) throw bad("osop runs batch 1 in NHWC (the first dimension must be 1)");
  if (s.size() == 4) return {s[3], s[1], s[2]};
  if (s.size() == 2) return {s[1], 1, 1};
  if (s.size() == 3) return {1, s[1], s[2]};
  throw bad("rank " + std::to_string(s.size()) + " activations are not supported");
}

struct TfliteNet::Node {
  enum class Kind { Conv, Depthwise, Add, Pool, GlobalPool, Resize, Concat, Softmax, ArgMax, Sigmoid, ReLU, View } kind;
  std::vector<int> inputs;  // activation tensors read
  int output = 0;
  std::unique_ptr<nn::Conv2d> conv;
  std::unique_ptr<nn::DepthwiseConv2d> dw;
  nn::PoolShape pool;
  nn::ResizeSpec resize;
};

namespace {

nn::ConvShape::Activation activation_of(const tfl::Model& m, const tfl::Operator& op) {
  switch (op.activation) {
    case tfl::Activation::None: return nn::ConvShape::Activation::None;
    case tfl::Activation::Relu: return nn::ConvShape::Activation::ReLU;
    case tfl::Activation::Relu6: return nn::ConvShape::Activation::ReLU6;
    default: throw tfl::Error(m.source + ": " + op.describe() + ": fused activation " + std::to_string(int(op.activation)) + " is not supported");
  }
}

void require_no_activation(const tfl::Model& m, const tfl::Operator& op) {
  if (op.activation != tfl::Activation::None)
    throw tfl::Error(m.source + ": " + op.describe() + ": a fused activation on this operator is not supported");
}

}  // namespace

TfliteNet::TfliteNet(vk::Context& ctx, vk::Scheduler& sched, const tfl::Model& m, int last_op, std::vector<int> keep)
    : ctx_(ctx), model_(m), keep_(std::move(keep)) {
  const std::string& src = m.source;
  if (m.inputs.size() != 1) throw tfl::Error(src + ": " + std::to_string(m.inputs.size()) + " graph inputs (osop runs one image input)");
  if (m.ops.empty()) throw tfl::Error(src + ": the graph has no operators");
  if (last_op < 0 || last_op >= int(m.ops.size())) last_op = int(m.ops.size()) - 1;
  input_tensor_ = m.inputs[0];
  const Chw in = chw_of(m, input_tensor_);
  in_c_ = in.c, in_h_ = in.h, in_w_ = in.w;
  root_.resize(m.tensors.size());
  for (size_t t = 0; t < root_.size(); ++t) root_[t] = int(t);
  std::vector<char> produced(m.tensors.size(), 0);
  produced[size_t(input_tensor_)] = 1;

  for (int i = 0; i <= last_op; ++i) {
    const tfl::Operator& op = m.ops[size_t(i)];
    const std::string what = src + ": " + op.describe();
    auto node = std::make_unique<Node>();
    node->output = op.outputs[0];
    const Chw out = chw_of(m, node->output);
    const auto activation_input = [&](size_t k) {
      const int t = op.inputs.at(k);
      if (t < 0 || !produced[size_t(t)])
        throw tfl::Error(what + ": input " + m.describe_tensor(t) + " is neither the graph input nor an earlier operator's output");
      node->inputs.push_back(t);
      return chw_of(m, t);
    };
    const auto shape_error = [&](const std::string& expected) {
      return tfl::Error(what + ": output " + m.describe_tensor(node->output) + " does not match the operator (expected " + expected + ")");
    };
    const auto expect = [&](int c, int h, int w) {
      if (out.c != c || out.h != h || out.w != w)
        throw shape_error(std::to_string(c) + "x" + std::to_string(h) + "x" + std::to_string(w) + " as C x H x W");
    };
    const auto bias_of = [&](int out_c) {
      std::vector<float> b;
      if (op.inputs.size() > 2 && op.inputs[2] >= 0) {
        b = m.dequantized(op.inputs[2]);
        if (b.size() != size_t(out_c)) throw tfl::Error(what + ": bias " + m.describe_tensor(op.inputs[2]) + " does not match " + std::to_string(out_c) + " outputs");
      }
      return b;
    };
    const auto weight_shape = [&](size_t rank) {
      const int t = op.inputs.at(1);
      if (t < 0 || !m.is_constant(t)) throw tfl::Error(what + ": weights " + m.describe_tensor(t) + " are not a constant");
      const auto& s = m.tensors[size_t(t)].shape;
      if (s.size() != rank) throw tfl::Error(what + ": weights " + m.describe_tensor(t) + " must have rank " + std::to_string(rank));
      return s;
    };

    switch (op.code) {
      case tfl::OpCode::Conv2d:
      case tfl::OpCode::DepthwiseConv2d: {
        const Chw x = activation_input(0);
        const auto ws = weight_shape(4);
        const bool depthwise = op.code == tfl::OpCode::DepthwiseConv2d;
        nn::ConvShape s;
        s.in_c = x.c, s.out_c = depthwise ? ws[3] : ws[0], s.kh = ws[1], s.kw = ws[2];
        s.stride_y = op.stride_h, s.stride_x = op.stride_w, s.dilation_y = op.dilation_h, s.dilation_x = op.dilation_w;
        s.tf_same = op.padding == tfl::Padding::Same;
        s.activation = activation_of(m, op);
        if (s.stride_y < 1 || s.stride_x < 1) throw tfl::Error(what + ": stride must be at least 1");
        std::vector<float> oihw;
        if (depthwise) {
          const int mult = op.depth_multiplier == 0 ? 1 : op.depth_multiplier;
          if (ws[0] != 1 || mult != 1 || s.out_c != x.c)
            throw tfl::Error(what + ": depth multiplier " + std::to_string(mult) + " (weights " + m.describe_tensor(op.inputs[1]) +
                             ", " + std::to_string(x.c) + " input channels): osop runs depth multiplier 1");
          s.groups = s.in_c;
          oihw = m.depthwise_weights(op.inputs[1]);
        } else {
          if (ws[3] != x.c)
            throw tfl::Error(what + ": weights " + m.describe_tensor(op.inputs[1]) + " expect " + std::to_string(ws[3]) +
                             " input channels, the input has " + std::to_string(x.c));
          oihw = m.conv_weights(op.inputs[1]);
        }
        expect(s.out_c, s.out_h(x.h), s.out_w(x.w));
        const std::string label = std::string(depthwise ? "dw" : "conv") + std::to_string(op.index);
        if (depthwise) {
          node->kind = Node::Kind::Depthwise;
          node->dw = std::make_unique<nn::DepthwiseConv2d>(ctx, sched, s, oihw, bias_of(s.out_c));
          node->dw->set_label(label);
          flops_ += node->dw->flops(out.h, out.w);
        } else {
          node->kind = Node::Kind::Conv;
          node->conv = std::make_unique<nn::Conv2d>(ctx, sched, s, oihw, bias_of(s.out_c));
          node->conv->set_label(label);
          flops_ += node->conv->flops(out.h, out.w);
        }
        break;
      }
      case tfl::OpCode::FullyConnected: {
        const Chw x = activation_input(0);
        const auto ws = weight_shape(2);
        if (x.h != 1 || x.w != 1 || ws[1] != x.c)
          throw tfl::Error(what + ": input " + m.describe_tensor(op.inputs[0]) + " does not match weights " + m.describe_tensor(op.inputs[1]));
        nn::ConvShape s;
        s.in_c = ws[1], s.out_c = ws[0], s.activation = activation_of(m, op);
        expect(s.out_c, 1, 1);
        node->kind = Node::Kind::Conv;
        node->conv = std::make_unique<nn::Conv2d>(ctx, sched, s, m.dequantized(op.inputs[1]), bias_of(s.out_c));
        node->conv->set_label("fc" + std::to_string(op.index));
        flops_ += node->conv->flops(1, 1);
        break;
      }
      case tfl::OpCode::Add: {
        const Chw a = activation_input(0), b = activation_input(1);
        require_no_activation(m, op);
        if (a.c != b.c || a.h != b.h || a.w != b.w) throw tfl::Error(what + ": operands of different shapes (broadcasting ADD is not supported)");
        expect(a.c, a.h, a.w);
        node->kind = Node::Kind::Add;
        break;
      }
      case tfl::OpCode::AveragePool2d:
      case tfl::OpCode::MaxPool2d: {
        const Chw x = activation_input(0);
        require_no_activation(m, op);
        nn::PoolShape& p = node->pool;
        p.max = op.code == tfl::OpCode::MaxPool2d;
        p.kh = op.filter_h, p.kw = op.filter_w, p.stride_y = op.stride_h, p.stride_x = op.stride_w;
        if (p.kh < 1 || p.kw < 1 || p.stride_y < 1 || p.stride_x < 1) throw tfl::Error(what + ": window and stride must be at least 1");
        if (op.padding == tfl::Padding::Same) {
          const nn::AxisPads py = nn::tf_same_padding(x.h, p.kh, p.stride_y, 1), px = nn::tf_same_padding(x.w, p.kw, p.stride_x, 1);
          p.pad_y = py.before, p.pad_y_end = py.after, p.pad_x = px.before, p.pad_x_end = px.after;
        } else {
          p.pad_y = p.pad_y_end = p.pad_x = p.pad_x_end = 0;
        }
        p.count_include_pad = false;  // TF averages over the window's pixels inside the image
        expect(x.c, p.out_h(x.h), p.out_w(x.w));
        node->kind = Node::Kind::Pool;
        break;
      }
      case tfl::OpCode::Mean: {
        const Chw x = activation_input(0);
        std::vector<int64_t> axes = m.integers(op.inputs[1]);
        std::sort(axes.begin(), axes.end());
        if (axes != std::vector<int64_t>{1, 2}) throw tfl::Error(what + ": MEAN over other axes than height and width is not supported");
        expect(x.c, 1, 1);
        node->kind = Node::Kind::GlobalPool;
        break;
      }
      case tfl::OpCode::ResizeBilinear: {
        const Chw x = activation_input(0);
        const std::vector<int64_t> size = m.integers(op.inputs[1]);
        if (size.size() != 2 || size[0] != out.h || size[1] != out.w) throw shape_error("the size input's height and width");
        expect(x.c, out.h, out.w);
        node->resize.linear = true;
        node->resize.coord = op.align_corners        ? nn::ResizeSpec::Coord::AlignCorners
                             : op.half_pixel_centers ? nn::ResizeSpec::Coord::HalfPixel
                                                     : nn::ResizeSpec::Coord::Asymmetric;
        node->kind = Node::Kind::Resize;
        break;
      }
      case tfl::OpCode::Concatenation: {
        require_no_activation(m, op);
        const int rank = int(m.tensors[size_t(node->output)].shape.size());
        if (rank != 4 || (op.axis != 3 && op.axis != -1)) throw tfl::Error(what + ": only concatenation along channels is supported");
        int c = 0;
        Chw first{};
        for (size_t k = 0; k < op.inputs.size(); ++k) {
          const Chw x = activation_input(k);
          if (k == 0) first = x;
          if (x.h != first.h || x.w != first.w) throw tfl::Error(what + ": inputs of different sizes");
          c += x.c;
        }
        expect(c, first.h, first.w);
        node->kind = Node::Kind::Concat;
        break;
      }
      case tfl::OpCode::Softmax: {
        const Chw x = activation_input(0);
        if (op.beta != 1.0f) throw tfl::Error(what + ": softmax with beta " + std::to_string(op.beta) + " is not supported");
        expect(x.c, x.h, x.w);
        node->kind = Node::Kind::Softmax;
        break;
      }
      case tfl::OpCode::ArgMax: {
        const Chw x = activation_input(0);
        const std::vector<int64_t> axis = m.integers(op.inputs[1]);
        if (axis.size() != 1 || (axis[0] != 3 && axis[0] != -1)) throw tfl::Error(what + ": only ARG_MAX along channels is supported");
        expect(1, x.h, x.w);
        node->kind = Node::Kind::ArgMax;
        break;
      }
      case tfl::OpCode::Logistic:
      case tfl::OpCode::Relu: {
        const Chw x = activation_input(0);
        expect(x.c, x.h, x.w);
        node->kind = op.code == tfl::OpCode::Relu ? Node::Kind::ReLU : Node::Kind::Sigmoid;
        break;
      }
      case tfl::OpCode::Reshape:
      case tfl::OpCode::Squeeze:
      case tfl::OpCode::Quantize:
      case tfl::OpCode::Dequantize: {
        // Views: float activations hold real values, so (de)quantization is the identity;
        // a reshape is one when it keeps C x H x W, or moves a vector between [1,C] and [1,1,1,C].
        const Chw x = activation_input(0);
        if (x.c != out.c || x.h != out.h || x.w != out.w)
          throw tfl::Error(what + ": reshaping " + m.describe_tensor(op.inputs[0]) + " into " + m.describe_tensor(node->output) +
                           " changes the C x H x W layout (not supported)");
        node->kind = Node::Kind::View;
        root_[size_t(node->output)] = root_[size_t(op.inputs[0])];
        break;
      }
      case tfl::OpCode::Relu6:
        throw tfl::Error(what + ": a standalone RELU6 is not supported (osop fuses it into convolutions)");
    }
    produced[size_t(node->output)] = 1;
    nodes_.push_back(std::move(node));
  }

  if (keep_.empty()) keep_ = last_op == int(m.ops.size()) - 1 ? m.outputs : std::vector<int>{m.ops[size_t(last_op)].outputs[0]};
  for (int t : keep_)
    if (t < 0 || size_t(t) >= m.tensors.size() || !produced[size_t(t)])
      throw tfl::Error(src + ": " + m.describe_tensor(t) + " is not computed by operators 0.." + std::to_string(last_op));

  // Liveness: the last node reading each root tensor (kept ones live to the end), then
  // greedy slot assignment in execution order.
  std::vector<int> last_use(m.tensors.size(), -1);
  for (size_t i = 0; i < nodes_.size(); ++i)
    for (int t : nodes_[i]->inputs) last_use[size_t(root_[size_t(t)])] = int(i);
  for (int t : keep_) last_use[size_t(root_[size_t(t)])] = int(nodes_.size());
  slot_.assign(m.tensors.size(), -1);
  std::vector<int> free_slots;
  int slots = 0;
  slot_[size_t(input_tensor_)] = -2;  // the caller's tensor
  for (size_t i = 0; i < nodes_.size(); ++i) {
    const Node& n = *nodes_[i];
    const int r = root_[size_t(n.output)];
    if (n.kind != Node::Kind::View) {
      if (free_slots.empty()) free_slots.push_back(slots++), slot_texels_.push_back(0);
      slot_[size_t(r)] = free_slots.back();
      free_slots.pop_back();
      const Chw o = chw_of(m, n.output);
      size_t& cap = slot_texels_[size_t(slot_[size_t(r)])];
      cap = std::max(cap, size_t((o.c + 3) / 4) * o.h * o.w);
    }
    if (n.kind == Node::Kind::Concat) {  // the pairwise partial results
      const Chw o = chw_of(m, n.output);
      concat_texels_ = std::max(concat_texels_, size_t((o.c + 3) / 4) * o.h * o.w);
    }
    // Inputs whose last reader is this node free their slots after it (not before: an
    // output never shares memory with its own input).
    for (int t : n.inputs) {
      const int ri = root_[size_t(t)];
      if (last_use[size_t(ri)] == int(i) && slot_[size_t(ri)] >= 0) {
        free_slots.push_back(slot_[size_t(ri)]);
        last_use[size_t(ri)] = -1;  // freed once even when read twice
      }
    }
  }
}

TfliteNet::~TfliteNet() = default;

std::string TfliteNet::slot_name(int slot) const { return "tfl" + std::to_string(slot); }

std::vector<float> TfliteNet::input_from_rgb(const Image8& rgb) const {
  const tfl::Tensor& t = model_.tensors[size_t(input_tensor_)];
  if (rgb.width != in_w_ || rgb.height != in_h_ || rgb.channels < 3 || in_c_ != 3)
    throw tfl::Error(model_.source + ": the network input is " + std::to_string(in_c_) + "x" + std::to_string(in_h_) + "x" +
                     std::to_string(in_w_) + ", the image " + std::to_string(rgb.channels) + "x" + std::to_string(rgb.height) + "x" +
                     std::to_string(rgb.width));
  if (t.quant.empty() || t.quant.scale.size() != 1)
    throw tfl::Error(model_.source + ": " + model_.describe_tensor(input_tensor_) + " has no per-tensor quantization to map 8-bit pixels");
  const float scale = t.quant.scale[0], zp = t.quant.zero_point.empty() ? 0.0f : float(t.quant.zero_point[0]);
  const size_t n = size_t(in_w_) * in_h_;
  std::vector<float> out(3 * n);
  for (size_t p = 0; p < n; ++p)
    for (int c = 0; c < 3; ++c) out[c * n + p] = scale * (float(rgb.pixels[p * rgb.channels + c]) - zp);
  return out;
}

std::vector<const nn::Tensor*> TfliteNet::record(vk::Recorder& rec, const nn::Tensor& input, nn::Arena& arena) const {
  if (input.channels != in_c_ || input.height != in_h_ || input.width != in_w_)
    throw tfl::Error(model_.source + ": input " + input.shape() + " where the graph takes " + std::to_string(in_c_) + "x" +
                     std::to_string(in_h_) + "x" + std::to_string(in_w_));
  // Every slot at its largest size first: a slot that grew during the recording would free
  // memory an earlier dispatch of it still reads.
  for (size_t k = 0; k < slot_texels_.size(); ++k) arena.tensor(slot_name(int(k)), 4, 1, int(slot_texels_[k]));
  if (concat_texels_)
    for (int k = 0; k < 2; ++k) arena.tensor("tfl_concat" + std::to_string(k), 4, 1, int(concat_texels_));
  std::vector<const nn::Tensor*> value(model_.tensors.size(), nullptr);
  value[size_t(input_tensor_)] = &input;
  const auto in = [&](const Node& n, size_t k) -> const nn::Tensor& { return *value[size_t(n.inputs[k])]; };
  // The concatenation chains its inputs pairwise through two scratch slots.
  for (const auto& np : nodes_) {
    const Node& n = *np;
    const int r = root_[size_t(n.output)];
    if (n.kind == Node::Kind::View) {
      value[size_t(n.output)] = value[size_t(n.inputs[0])];
      continue;
    }
    const Chw o = chw_of(model_, n.output);
    const nn::Tensor& y = arena.tensor(slot_name(slot_[size_t(r)]), o.c, o.h, o.w);
    switch (n.kind) {
      case Node::Kind::Conv: n.conv->record(rec, in(n, 0), y); break;
      case Node::Kind::Depthwise: n.dw->record(rec, in(n, 0), y); break;
      case Node::Kind::Add: nn::eltwise(ctx_, rec, nn::Eltwise::Add, in(n, 0), in(n, 1), y); break;
      case Node::Kind::Pool: nn::pool2d(ctx_, rec, n.pool, in(n, 0), y); break;
      case Node::Kind::GlobalPool: nn::global_avg_pool(ctx_, rec, in(n, 0), y); break;
      case Node::Kind::Resize: nn::resize(ctx_, rec, n.resize, in(n, 0), y); break;
      case Node::Kind::Softmax: nn::softmax_channels(ctx_, rec, in(n, 0), y); break;
      case Node::Kind::ArgMax: nn::argmax_channels(ctx_, rec, in(n, 0), y); break;
      case Node::Kind::Sigmoid: nn::unary(ctx_, rec, nn::Unary::Sigmoid, in(n, 0), y); break;
      case Node::Kind::ReLU: nn::unary(ctx_, rec, nn::Unary::ReLU, in(n, 0), y); break;
      case Node::Kind::Concat: {
        if (n.inputs.size() == 1) {
          rec.copy(in(n, 0).buffer.span(0, in(n, 0).bytes()), y.buffer.span(0, y.bytes()));
          break;
        }
        const nn::Tensor* acc = &in(n, 0);
        int c = acc->channels;
        for (size_t k = 1; k < n.inputs.size(); ++k) {
          c += in(n, k).channels;
          const bool last = k + 1 == n.inputs.size();
          const nn::Tensor& dst = last ? y : arena.tensor("tfl_concat" + std::to_string(k % 2), c, o.h, o.w);
          nn::concat_channels(ctx_, rec, *acc, in(n, k), dst);
          acc = &dst;
        }
        break;
      }
      case Node::Kind::View: break;
    }
    value[size_t(n.output)] = &y;
  }
  std::vector<const nn::Tensor*> out;
  for (int t : keep_) out.push_back(value[size_t(t)]);
  return out;
}

}  // namespace osop::nets
