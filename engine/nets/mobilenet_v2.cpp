#include "nets/mobilenet_v2.hpp"

#include <algorithm>
#include <map>

#include "nets/arch.hpp"
#include "nn/ops.hpp"
#include "vk/error.hpp"
#include "vk/recorder.hpp"

namespace osop::nets {

namespace tfl = nn::tflite;

namespace {

std::string name_of(int block, const char* layer) {
  std::string n = kMobileNetV2Prefix;
  if (block < 0) return n.append("stem");
  return n.append("block").append(std::to_string(block)).append(".").append(layer);
}

// Walks the TFLite operators in order, checking each against what MobileNetV2 expects next.
class Importer {
 public:
  Importer(const tfl::Model& m, nn::WeightFile& w) : m_(m), w_(w) { cur_ = m.inputs.at(0); }

  // A convolution (kind CONV_2D or DEPTHWISE_CONV_2D) reading the current tensor; stores its
  // weights under `name`; returns its output tensor.
  int conv(const std::string& name, tfl::OpCode kind, int k, int stride, int dilation, tfl::Activation act, int out_c) {
    const tfl::Operator& op = next(kind, name);
    const auto fail = [&](const std::string& why) {
      return tfl::Error(m_.source + ": " + op.describe() + " (" + name + "): " + why + " — not the MobileNetV2 this osop reads");
    };
    if (op.inputs[0] != cur_) throw fail("reads " + m_.describe_tensor(op.inputs[0]) + ", not the previous layer's output");
    if (op.padding != tfl::Padding::Same || op.stride_h != stride || op.stride_w != stride || op.dilation_h != dilation ||
        op.dilation_w != dilation || op.activation != act)
      throw fail("padding, stride " + std::to_string(op.stride_h) + ", dilation " + std::to_string(op.dilation_h) + " or activation " +
                 std::to_string(int(op.activation)) + " differ (expected stride " + std::to_string(stride) + ", dilation " +
                 std::to_string(dilation) + ")");
    const auto& ws = m_.tensors.at(size_t(op.inputs[1])).shape;
    const bool dw = kind == tfl::OpCode::DepthwiseConv2d;
    const int in_c = channels(cur_);
    const std::vector<int> want = dw ? std::vector<int>{1, k, k, in_c} : std::vector<int>{out_c, k, k, in_c};
    if (ws != want) throw fail("weights " + m_.describe_tensor(op.inputs[1]) + " have another shape");
    if (dw && op.depth_multiplier > 1) throw fail("depth multiplier " + std::to_string(op.depth_multiplier));
    const int oc = dw ? in_c : out_c;
    w_.put(name + ".weight", {oc, dw ? 1 : in_c, k, k}, dw ? m_.depthwise_weights(op.inputs[1]) : m_.conv_weights(op.inputs[1]));
    std::vector<float> bias(size_t(oc), 0.0f);
    if (op.inputs.size() > 2 && op.inputs[2] >= 0) bias = m_.dequantized(op.inputs[2]);
    if (bias.size() != size_t(oc)) throw fail("bias " + m_.describe_tensor(op.inputs[2]) + " has another size");
    w_.put(name + ".bias", {oc}, std::move(bias));
    return cur_ = op.outputs[0];
  }
  // The residual ADD of block `b`: the block input plus the project output.
  void add(int block_input, int b) {
    const tfl::Operator& op = next(tfl::OpCode::Add, name_of(b, "add"));
    const bool ok = (op.inputs[0] == block_input && op.inputs[1] == cur_) || (op.inputs[1] == block_input && op.inputs[0] == cur_);
    if (!ok || op.activation != tfl::Activation::None)
      throw tfl::Error(m_.source + ": " + op.describe() + ": block " + std::to_string(b) + "'s residual ADD reads other tensors");
    cur_ = op.outputs[0];
  }
  int current() const { return cur_; }
  // Quantize ops (the int8 file requantizes its input) are views in float.
  void skip_views() {
    while (i_ < m_.ops.size() && (m_.ops[i_].code == tfl::OpCode::Quantize || m_.ops[i_].code == tfl::OpCode::Dequantize) &&
           m_.ops[i_].inputs[0] == cur_)
      cur_ = m_.ops[i_++].outputs[0];
  }
  const tfl::Operator* peek() const { return i_ < m_.ops.size() ? &m_.ops[i_] : nullptr; }

 private:
  const tfl::Operator& next(tfl::OpCode kind, const std::string& what) {
    skip_views();
    if (i_ >= m_.ops.size()) throw tfl::Error(m_.source + ": the graph ends before " + what + " (not a whole MobileNetV2)");
    const tfl::Operator& op = m_.ops[i_++];
    if (op.code != kind)
      throw tfl::Error(m_.source + ": " + op.describe() + ": MobileNetV2's " + what + " should be " + tfl::op_name(int(kind)));
    return op;
  }
  int channels(int t) const { return m_.tensors.at(size_t(t)).shape.back(); }
  const tfl::Model& m_;
  nn::WeightFile& w_;
  size_t i_ = 0;
  int cur_ = 0;
};

nn::ConvShape conv_shape(int in_c, int out_c, int k, int stride, int dilation, bool relu6, bool depthwise) {
  nn::ConvShape s;
  s.in_c = in_c, s.out_c = out_c, s.kh = s.kw = k, s.stride_y = s.stride_x = stride, s.dilation_y = s.dilation_x = dilation;
  s.tf_same = true, s.groups = depthwise ? in_c : 1;
  s.activation = relu6 ? nn::ConvShape::Activation::ReLU6 : nn::ConvShape::Activation::None;
  return s;
}

}  // namespace

nn::WeightFile import_mobilenet_v2(const tfl::Model& m, int blocks, std::vector<int>* block_outputs) {
  if (blocks < 1 || blocks > int(kMobileNetV2Blocks.size())) throw tfl::Error("import_mobilenet_v2: blocks must be 1..17");
  nn::WeightFile w;
  Importer im(m, w);
  using A = tfl::Activation;
  im.conv(name_of(-1, ""), tfl::OpCode::Conv2d, 3, 2, 1, A::Relu6, kMobileNetV2StemChannels);
  int in_c = kMobileNetV2StemChannels;
  bool dilated = false;
  for (int b = 0; b < blocks; ++b) {
    InvertedResidualSpec s = (dilated ? kMobileNetV2DilatedBlocks : kMobileNetV2Blocks)[size_t(b)];
    const int block_input = im.current();
    if (s.expand != 1) im.conv(name_of(b, "expand"), tfl::OpCode::Conv2d, 1, 1, 1, A::Relu6, in_c * s.expand);
    const int hidden = in_c * s.expand;
    // The first block where the two variants differ (13) tells which this is: the
    // ImageNet network strides its depthwise there, DeepLab's encoder does not.
    im.skip_views();
    if (const tfl::Operator* dw = im.peek(); b == 13 && dw && dw->code == tfl::OpCode::DepthwiseConv2d && dw->stride_h == 1) {
      dilated = true;
      s = kMobileNetV2DilatedBlocks[size_t(b)];
    }
    im.conv(name_of(b, "dw"), tfl::OpCode::DepthwiseConv2d, 3, s.stride, s.dilation, A::Relu6, hidden);
    im.conv(name_of(b, "project"), tfl::OpCode::Conv2d, 1, 1, 1, A::None, s.out_c);
    if (s.stride == 1 && in_c == s.out_c) im.add(block_input, b);
    if (block_outputs) block_outputs->push_back(im.current());
    in_c = s.out_c;
  }
  w.metadata()["mnv2.dilated"] = std::string(1, dilated ? '1' : '0');
  w.metadata()["mnv2.blocks"] = std::to_string(blocks);
  w.metadata()["mnv2.source"] = m.source.substr(m.source.find_last_of('/') + 1);
  return w;
}

std::string tuned_extractor_prefix() { return std::string(kStage1PretrainedPrefix) + kMobileNetV2Prefix; }

bool has_tuned_extractor(const nn::WeightFile& weights) {
  const std::string p = tuned_extractor_prefix();
  const auto it = weights.tensors().lower_bound(p);
  return it != weights.tensors().end() && it->first.rfind(p, 0) == 0;
}

nn::WeightFile stage1_extractor_weights(const nn::WeightFile& pretrained, const nn::WeightFile& weights) {
  nn::WeightFile out = pretrained;
  const std::string p = tuned_extractor_prefix();
  for (auto it = weights.tensors().lower_bound(p); it != weights.tensors().end() && it->first.rfind(p, 0) == 0; ++it) {
    const std::string name = it->first.substr(std::string(kStage1PretrainedPrefix).size());
    const auto base = pretrained.tensors().find(name);
    if (base == pretrained.tensors().end())
      throw nn::WeightError("tuned extractor tensor '" + it->first + "' has no '" + name + "' in the pretrained extractor to replace");
    if (base->second.shape != it->second.shape)
      throw nn::WeightError("tuned extractor tensor '" + it->first + "' has another shape than the pretrained '" + name + "'");
    out.put(name, it->second.shape, it->second.values, nn::Dtype::F32);
  }
  return out;
}

MobileNetV2::MobileNetV2(vk::Context& ctx, vk::Scheduler& sched, const nn::WeightFile& w) : ctx_(ctx) {
  const auto it = w.metadata().find("mnv2.dilated");
  dilated_ = it != w.metadata().end() && it->second == "1";
  const auto load = [&](const std::string& name, const nn::ConvShape& s) {
    const auto& weight = w.get(name + ".weight", {s.out_c, s.in_c / s.groups, s.kh, s.kw});
    const auto& bias = w.get(name + ".bias", {s.out_c});
    return std::make_pair(std::cref(weight), std::cref(bias));
  };
  {
    const nn::ConvShape s = conv_shape(3, kMobileNetV2StemChannels, 3, 2, 1, true, false);
    const auto [wt, b] = load(name_of(-1, ""), s);
    stem_ = std::make_unique<nn::Conv2d>(ctx, sched, s, wt, b);
    stem_->set_label("mnv2.stem");
  }
  int in_c = kMobileNetV2StemChannels;
  for (int b = 0; b < int(kMobileNetV2Blocks.size()) && w.has(name_of(b, "dw") + ".weight"); ++b) {
    const InvertedResidualSpec s = (dilated_ ? kMobileNetV2DilatedBlocks : kMobileNetV2Blocks)[size_t(b)];
    const int hidden = in_c * s.expand;
    Block blk;
    if (s.expand != 1) {
      const nn::ConvShape cs = conv_shape(in_c, hidden, 1, 1, 1, true, false);
      const auto [wt, bias] = load(name_of(b, "expand"), cs);
      blk.expand = std::make_unique<nn::Conv2d>(ctx, sched, cs, wt, bias);
      blk.expand->set_label(name_of(b, "expand"));
    }
    const nn::ConvShape ds = conv_shape(hidden, hidden, 3, s.stride, s.dilation, true, true);
    const auto [dwt, dwb] = load(name_of(b, "dw"), ds);
    blk.dw = std::make_unique<nn::DepthwiseConv2d>(ctx, sched, ds, dwt, dwb);
    blk.dw->set_label(name_of(b, "dw"));
    const nn::ConvShape ps = conv_shape(hidden, s.out_c, 1, 1, 1, false, false);
    const auto [pwt, pwb] = load(name_of(b, "project"), ps);
    blk.project = std::make_unique<nn::Conv2d>(ctx, sched, ps, pwt, pwb);
    blk.project->set_label(name_of(b, "project"));
    blk.residual = s.stride == 1 && in_c == s.out_c;
    blocks_.push_back(std::move(blk));
    in_c = s.out_c;
  }
  if (blocks_.empty()) throw nn::WeightError("weight file '" + w.source() + "' has no MobileNetV2 block (" + name_of(0, "dw") + ".weight)");
}

std::vector<const nn::Tensor*> MobileNetV2::record(vk::Recorder& rec, const nn::Tensor& x, nn::Arena& arena, const std::vector<int>& taps,
                                                   const std::string& prefix, int batch) const {
  if (x.channels != 3 || x.height < 1 || x.width < 1) throw vk::Error("mobilenet_v2: input " + x.shape() + " must be 3 x H x W");
  if (batch < 1 || x.height % batch) throw vk::Error("mobilenet_v2: input " + x.shape() + " does not hold " + std::to_string(batch) + " images");
  if (taps.empty()) throw vk::Error("mobilenet_v2: no output block asked for");
  const int last = *std::max_element(taps.begin(), taps.end());
  if (last >= blocks() || *std::min_element(taps.begin(), taps.end()) < 0)
    throw vk::Error("mobilenet_v2: block " + std::to_string(last) + " asked for, the weights hold " + std::to_string(blocks()));
  // Two passes over the same walk: the first only sizes the slots (a slot that grew in
  // the middle of a recording would free memory an earlier dispatch still reads).
  std::map<std::string, size_t> need;
  std::vector<const nn::Tensor*> out(taps.size(), nullptr);
  for (int pass = 0; pass < 2; ++pass) {
    const bool dry = pass == 0;
    if (!dry)
      for (const auto& [slot, texels] : need) arena.tensor(slot, 4, 1, int(texels));
    struct Shape {
      int c, h, w;
    };
    const auto tensor = [&](const std::string& slot, const Shape& s) -> const nn::Tensor* {
      const std::string name = prefix + slot;
      if (dry) {
        size_t& n = need[name];
        n = std::max(n, size_t((s.c + 3) / 4) * s.h * batch * s.w);
        return nullptr;
      }
      return &arena.tensor(name, s.c, s.h * batch, s.w);
    };
    const auto& ss = stem_->shape();
    Shape cur{ss.out_c, ss.out_h(x.height / batch), ss.out_w(x.width)};  // per image
    const nn::Tensor* cur_t = tensor("a", cur);
    std::string cur_slot = "a";
    if (!dry) stem_->record(rec, x, *cur_t, batch);
    for (int b = 0; b <= last; ++b) {
      const Block& blk = blocks_[size_t(b)];
      const nn::Tensor* in_t = cur_t;
      Shape h = cur;
      const nn::Tensor* e_t = in_t;
      if (blk.expand) {
        h.c = blk.expand->shape().out_c;
        e_t = tensor("expand", h);
        if (!dry) blk.expand->record(rec, *in_t, *e_t, batch);
      }
      const auto& ds = blk.dw->shape();
      Shape d{h.c, ds.out_h(h.h), ds.out_w(h.w)};
      const nn::Tensor* d_t = tensor("dw", d);
      if (!dry) blk.dw->record(rec, *e_t, *d_t, batch);
      Shape o{blk.project->shape().out_c, d.h, d.w};
      const auto tap = std::find(taps.begin(), taps.end(), b);
      const std::string out_slot = tap != taps.end() ? std::string("tap").append(std::to_string(b)) : cur_slot == "a" ? "b" : "a";
      const nn::Tensor* o_t = tensor(out_slot, o);
      if (blk.residual) {
        const nn::Tensor* p_t = tensor("project", o);
        if (!dry) {
          blk.project->record(rec, *d_t, *p_t, batch);
          nn::eltwise(ctx_, rec, nn::Eltwise::Add, *in_t, *p_t, *o_t);
        }
      } else if (!dry) {
        blk.project->record(rec, *d_t, *o_t, batch);
      }
      for (size_t k = 0; k < taps.size(); ++k)
        if (taps[k] == b) out[k] = o_t;
      cur = o, cur_t = o_t, cur_slot = out_slot;
    }
  }
  return out;
}

double MobileNetV2::flops(int h, int w, int last_block) const {
  const auto& ss = stem_->shape();
  double f = stem_->flops(ss.out_h(h), ss.out_w(w));
  h = ss.out_h(h), w = ss.out_w(w);
  for (int b = 0; b <= std::min(last_block, blocks() - 1); ++b) {
    const Block& blk = blocks_[size_t(b)];
    if (blk.expand) f += blk.expand->flops(h, w);
    const auto& ds = blk.dw->shape();
    h = ds.out_h(h), w = ds.out_w(w);
    f += blk.dw->flops(h, w) + blk.project->flops(h, w);
  }
  return f;
}

std::vector<float> MobileNetV2::batch_input_chw(const std::vector<Image8>& images, size_t first, int count, int side) {
  const int S = side, B = count;
  std::vector<float> x(size_t(3) * S * S * B);
  for (int n = 0; n < B; ++n) {
    const Image8& c = images[first + size_t(n)];
    const Image8 r = c.width == S && c.height == S ? c : resize_bilinear_pil(c, S, S);
    const std::vector<float> chw = input_chw(r);
    for (int ch = 0; ch < 3; ++ch)
      std::copy_n(chw.begin() + long(size_t(ch) * S * S), size_t(S) * S, x.begin() + long((size_t(ch) * B + n) * S * S));
  }
  return x;
}

std::vector<float> MobileNetV2::input_chw(const Image8& img) {
  if (img.channels < 3) throw std::invalid_argument("mobilenet_v2 input: need an RGB image, got " + std::to_string(img.channels) + " channels");
  const size_t n = size_t(img.width) * img.height;
  std::vector<float> out(3 * n);
  for (size_t p = 0; p < n; ++p)
    for (int c = 0; c < 3; ++c) out[c * n + p] = (img.pixels[p * img.channels + c] - kMobileNetV2InputMean) * kMobileNetV2InputScale;
  return out;
}

}  // namespace osop::nets
