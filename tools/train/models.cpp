#include "train/models.hpp"

#include "nn/conv2d.hpp"

#include <algorithm>

namespace osop::train {

namespace F = torch::nn::functional;

ConvBlockImpl::ConvBlockImpl(const nets::ConvSpec& s) : spec(s) {
  conv = register_module("conv", torch::nn::Conv2d(torch::nn::Conv2dOptions(s.in_c, s.out_c, s.k)
                                                       .stride(s.stride)
                                                       .padding(s.k / 2)
                                                       .bias(s.bias && !s.bn)));
  if (s.bn) bn = register_module("bn", torch::nn::BatchNorm2d(s.out_c));
}

torch::Tensor ConvBlockImpl::forward(const torch::Tensor& x) {
  torch::Tensor y = conv(x);
  if (spec.bn) y = bn(y);
  return spec.relu ? torch::relu(y) : y;
}

torch::Tensor pearson(const torch::Tensor& x, int64_t dim) {
  const torch::Tensor c = x - x.mean(dim, true);
  const torch::Tensor ss = (c * c).sum(dim, true), raw = (x * x).sum(dim, true);
  const torch::Tensor constant = (ss == 0) | (ss <= 1e-12 * raw);
  return torch::where(constant, torch::zeros_like(c), c * torch::rsqrt(ss.clamp_min(1e-30)));
}

torch::Tensor normalize_input(const torch::Tensor& rgb_u8) {
  return (rgb_u8.to(torch::kFloat32) / 255.0 - nets::kInputMean) / nets::kInputStd;
}

torch::Tensor pretrained_input(const torch::Tensor& rgb01) { return rgb01 * (255.0 / 127.5) - 1.0; }

torch::Tensor upsample_to(const torch::Tensor& x, int64_t h, int64_t w) {
  return F::interpolate(x, F::InterpolateFuncOptions().size(std::vector<int64_t>{h, w}).mode(torch::kBilinear).align_corners(false));
}

torch::Tensor upsample2(const torch::Tensor& x) { return upsample_to(x, x.size(2) * 2, x.size(3) * 2); }

BackboneImpl::BackboneImpl(std::string p) : prefix(std::move(p)) {
  for (const auto& s : nets::kBackbone) layers.push_back(register_module(std::string(s.name).substr(9), ConvBlock(s)));  // "conv0"
}

std::vector<torch::Tensor> BackboneImpl::forward(const torch::Tensor& x) {
  std::vector<torch::Tensor> levels;
  torch::Tensor y = x;
  for (size_t i = 0; i < layers.size(); ++i) {
    y = layers[i]->forward(y);
    for (int k = 0; k < nets::kLevels; ++k)
      if (nets::kLevelLayer[k] == int(i)) levels.push_back(y);
  }
  return levels;
}

std::vector<torch::Tensor> template_descriptors(const std::vector<torch::Tensor>& levels, const torch::Tensor& mask) {
  std::vector<torch::Tensor> out;
  for (int k = 0; k < nets::kLevels; ++k) {
    const auto& f = levels[k];
    const torch::Tensor m = F::adaptive_avg_pool2d(mask.to(torch::kFloat32), F::AdaptiveAvgPool2dFuncOptions({f.size(2), f.size(3)}));
    const torch::Tensor w = m / m.sum({2, 3}, true).clamp_min(1e-6);
    out.push_back((f * w).sum({2, 3}));  // B x D
  }
  return out;
}

torch::Tensor pixel_attention(const torch::Tensor& raw, const torch::Tensor& last) {
  torch::Tensor a = torch::relu(raw);
  if (last.defined()) a = a * last;
  const torch::Tensor mean = a.mean({2, 3}, true);
  a = torch::where(a > mean, a, torch::zeros_like(a));
  const torch::Tensor mx = a.amax({2, 3}, true);
  return torch::where(mx > 0, a / mx.clamp_min(1e-30), torch::zeros_like(a));
}

Stage1Impl::Stage1Impl(nets::Stage1Features f) : features(f) {
  for (int k = 0; k < nets::kLevels; ++k) {
    corr.push_back(register_module("corr" + std::to_string(k), ConvBlock(nets::kStage1Corr[k])));
    feat.push_back(register_module("feat" + std::to_string(k), ConvBlock(nets::stage1_feat_spec(f, k))));
  }
  for (const auto& s : nets::kStage1Decoder) dec.push_back(register_module(std::string(s.name).substr(7), ConvBlock(s)));
  if (f == nets::Stage1Features::Scratch) backbone = register_module("backbone", Backbone(nets::kStage1BackbonePrefix));
}

void Stage1Impl::own_extractor(std::shared_ptr<MobileNetV2Impl> copy) {
  extractor = register_module("extractor", std::move(copy));
  for (auto& p : extractor->parameters()) p.set_requires_grad(false);
}

std::vector<ConvBlock> Stage1Impl::blocks() const {
  std::vector<ConvBlock> b = corr;
  b.insert(b.end(), feat.begin(), feat.end());
  b.insert(b.end(), dec.begin(), dec.end());
  return b;
}

torch::Tensor Stage1Impl::forward(const std::vector<torch::Tensor>& levels, const std::vector<torch::Tensor>& desc) {
  std::array<torch::Tensor, nets::kLevels> stacked, attention;
  for (int k = nets::kLevels - 1; k >= 0; --k) {
    const torch::Tensor& f = levels[k];
    const torch::Tensor fn = pearson(f, 1), on = pearson(desc[k], 2);  // B x D x H x W, B x N x D
    const torch::Tensor c = torch::einsum("bnd,bdhw->bnhw", {on, fn});
    const torch::Tensor raw = c.sum(1, true);
    torch::Tensor last;
    if (k < nets::kLevels - 1) last = upsample_to(attention[nets::kLevels - 1], f.size(2), f.size(3));
    attention[k] = pixel_attention(raw, last).detach();  // no parameters upstream of it
    const torch::Tensor fh = (2 * attention[k] - 1) * f;
    stacked[k] = torch::cat({feat[k]->forward(fh), corr[k]->forward(c)}, 1);
  }
  torch::Tensor x = dec[0]->forward(stacked[2]);
  x = dec[1]->forward(torch::cat({upsample2(x), stacked[1]}, 1));
  x = dec[2]->forward(torch::cat({upsample2(x), stacked[0]}, 1));
  x = dec[3]->forward(upsample2(x));
  x = dec[4]->forward(upsample2(x));
  return dec[5]->forward(x);
}

Stage2Impl::Stage2Impl() { proj = register_module("proj", ConvBlock(nets::kStage2Proj)); }

torch::Tensor Stage2Impl::forward(const torch::Tensor& level1) { return pearson(proj->forward(level1), 1); }

torch::Tensor stage2_similarity(const torch::Tensor& f, const torch::Tensor& t, const torch::Tensor& mask) {
  const torch::Tensor corr = (f * t).sum(1, true);  // B x 1 x h x w
  return (corr * mask).sum({1, 2, 3}) / mask.sum({1, 2, 3}).clamp_min(1e-6);
}

torch::Tensor all_pairs_correlation(const torch::Tensor& a, const torch::Tensor& b) {
  const auto B = a.size(0), D = a.size(1), h = a.size(2), w = a.size(3);
  const torch::Tensor an = pearson(a, 1).reshape({B, D, h * w}), bn = pearson(b, 1).reshape({B, D, -1});
  return torch::bmm(bn.transpose(1, 2), an).reshape({B, -1, h, w});
}

Stage3Impl::Stage3Impl() {
  feat = register_module("feat", ConvBlock(nets::kStage3Feat));
  for (const auto& s : nets::kStage3Head) head.push_back(register_module(std::string(s.name).substr(7), ConvBlock(s)));
}

torch::Tensor Stage3Impl::forward(const std::vector<torch::Tensor>& patch, const std::vector<torch::Tensor>& templ) {
  const torch::Tensor c0 = all_pairs_correlation(patch[0], templ[0]);
  const torch::Tensor c1 = upsample2(all_pairs_correlation(patch[1], templ[1]));
  torch::Tensor x = torch::cat({c0, c1, feat->forward(patch[0])}, 1);
  x = head[0]->forward(x);
  x = head[1]->forward(x);
  x = head[2]->forward(upsample2(x));
  return head[3]->forward(x);
}

void export_blocks(const std::vector<ConvBlock>& blocks, std::vector<ExportTensor>& out, const std::string& prefix) {
  torch::NoGradGuard ng;
  for (const auto& b : blocks) {
    torch::Tensor w = b->conv->weight.detach().clone();
    torch::Tensor bias = b->spec.bn || !b->spec.bias ? torch::zeros({b->spec.out_c}) : b->conv->bias.detach().clone();
    if (b->spec.bn) {  // y = g (conv - mu) / sqrt(var + eps) + beta
      const torch::Tensor scale = b->bn->weight / torch::sqrt(b->bn->running_var + b->bn->options.eps());
      w = w * scale.reshape({-1, 1, 1, 1});
      bias = b->bn->bias - b->bn->running_mean * scale;
    }
    w = w.contiguous(), bias = bias.contiguous();
    out.push_back({prefix + b->spec.name + ".weight", w.sizes().vec(),
                   std::vector<float>(w.data_ptr<float>(), w.data_ptr<float>() + w.numel())});
    out.push_back({prefix + b->spec.name + ".bias", {b->spec.out_c},
                   std::vector<float>(bias.data_ptr<float>(), bias.data_ptr<float>() + bias.numel())});
  }
}

CellHeadImpl::CellHeadImpl(int channels, int hidden, int weight_hidden) {
  const auto conv = [&](const char* name, int in, int out) {
    return register_module(name, torch::nn::Conv2d(torch::nn::Conv2dOptions(in, out, 1).bias(true)));
  };
  fc1 = conv("fc1", channels, hidden), fc2 = conv("fc2", hidden, channels);
  w1 = conv("w1", channels, weight_hidden), w2 = conv("w2", weight_hidden, 1);
  torch::NoGradGuard ng;
  fc2->weight.zero_(), fc2->bias.zero_();  // identity at first: the untrained cells
  w2->weight.zero_(), w2->bias.zero_();    // uniform weights at first
}

torch::Tensor CellHeadImpl::project(const torch::Tensor& cells) {
  return F::normalize(cells + fc2(torch::relu(fc1(cells))), F::NormalizeFuncOptions().dim(1).eps(1e-12));
}

torch::Tensor CellHeadImpl::weight(const torch::Tensor& cells) {
  const torch::Tensor w = torch::sigmoid(w2(torch::relu(w1(cells))));
  return w / w.mean({2, 3}, true).clamp_min(1e-6);
}

torch::Tensor pretrained_cells(MobileNetV2Impl& net, const torch::Tensor& rgb) {
  const int S = 128, C = nets::kStage2Cells;
  torch::Tensor x = rgb.dtype() == torch::kUInt8 ? rgb.to(torch::kFloat32) / 255.0 : rgb;
  x = F::interpolate(x, F::InterpolateFuncOptions().size(std::vector<int64_t>{S, S}).mode(torch::kBilinear).align_corners(false));
  const torch::Tensor f = net.forward(pretrained_input(x), {5})[0];  // B x 32 x 16 x 16
  const torch::Tensor cells = F::adaptive_avg_pool2d(f, F::AdaptiveAvgPool2dFuncOptions(C));
  return F::normalize(cells, F::NormalizeFuncOptions().dim(1).eps(1e-12));
}

torch::Tensor cell_coverage(const torch::Tensor& mask) {
  return F::adaptive_avg_pool2d(mask.to(torch::kFloat32), F::AdaptiveAvgPool2dFuncOptions(nets::kStage2Cells));
}

torch::Tensor cell_similarity(const torch::Tensor& q, const torch::Tensor& wq, const torch::Tensor& t, const torch::Tensor& cov) {
  const torch::Tensor num = torch::einsum("bchw,nchw->bn", {q * wq, t * cov});
  return num / cov.sum({1, 2, 3}).clamp_min(1e-6).unsqueeze(0);
}

namespace {

// TF SAME padding as the engine computes it (nn::tf_same_padding).
torch::Tensor tf_same_pad(const torch::Tensor& x, int k, int stride, int dilation) {
  const nn::AxisPads py = nn::tf_same_padding(int(x.size(2)), k, stride, dilation);
  const nn::AxisPads px = nn::tf_same_padding(int(x.size(3)), k, stride, dilation);
  if (py.before + py.after + px.before + px.after == 0) return x;
  return F::pad(x, F::PadFuncOptions({px.before, px.after, py.before, py.after}));
}

torch::nn::Conv2d loaded_conv(torch::nn::Module& m, const nn::WeightFile& w, const std::string& name, int in_c, int out_c, int k,
                              int stride, int dilation, int groups) {
  std::string module = name;  // libtorch names may not contain dots: "block3_dw"
  std::replace(module.begin(), module.end(), '.', '_');
  auto conv = m.register_module(module, torch::nn::Conv2d(torch::nn::Conv2dOptions(in_c, out_c, k).stride(stride).dilation(dilation)
                                                            .groups(groups).padding(0).bias(true)));
  const std::string full = std::string(nets::kMobileNetV2Prefix) + name;
  const auto& wt = w.get(full + ".weight", {out_c, in_c / groups, k, k});
  const auto& b = w.get(full + ".bias", {out_c});
  torch::NoGradGuard ng;
  conv->weight.copy_(torch::from_blob(const_cast<float*>(wt.data()), {out_c, in_c / groups, k, k}).clone());
  conv->bias.copy_(torch::from_blob(const_cast<float*>(b.data()), {out_c}).clone());
  return conv;
}

}  // namespace

MobileNetV2Impl::MobileNetV2Impl(const nn::WeightFile& w) {
  const auto it = w.metadata().find("mnv2.dilated");
  const bool dilated = it != w.metadata().end() && it->second == "1";
  stem = loaded_conv(*this, w, "stem", 3, nets::kMobileNetV2StemChannels, 3, 2, 1, 1);
  int in_c = nets::kMobileNetV2StemChannels;
  for (int b = 0; b < int(nets::kMobileNetV2Blocks.size()); ++b) {
    const std::string n = "block" + std::to_string(b);
    if (!w.has(std::string(nets::kMobileNetV2Prefix) + n + ".dw.weight")) break;
    const nets::InvertedResidualSpec s = (dilated ? nets::kMobileNetV2DilatedBlocks : nets::kMobileNetV2Blocks)[size_t(b)];
    const int hidden = in_c * s.expand;
    Block blk;
    if (s.expand != 1) blk.expand = loaded_conv(*this, w, n + ".expand", in_c, hidden, 1, 1, 1, 1);
    blk.dw = loaded_conv(*this, w, n + ".dw", hidden, hidden, 3, s.stride, s.dilation, hidden);
    blk.project = loaded_conv(*this, w, n + ".project", hidden, s.out_c, 1, 1, 1, 1);
    blk.stride = s.stride, blk.dilation = s.dilation, blk.residual = s.stride == 1 && in_c == s.out_c;
    blocks.push_back(blk);
    in_c = s.out_c;
  }
}

std::vector<torch::Tensor> MobileNetV2Impl::forward(const torch::Tensor& x, const std::vector<int>& taps) {
  const auto relu6 = [](const torch::Tensor& t) { return t.clamp(0.0, 6.0); };
  torch::Tensor cur = relu6(stem(tf_same_pad(x, 3, 2, 1)));
  const int last = *std::max_element(taps.begin(), taps.end());
  std::vector<torch::Tensor> out(taps.size());
  for (int b = 0; b <= last && b < int(blocks.size()); ++b) {
    Block& blk = blocks[size_t(b)];
    torch::Tensor h = blk.expand ? relu6(blk.expand(cur)) : cur;
    h = relu6(blk.dw(tf_same_pad(h, 3, blk.stride, blk.dilation)));
    h = blk.project(h);
    cur = blk.residual ? cur + h : h;
    for (size_t k = 0; k < taps.size(); ++k)
      if (taps[k] == b) out[k] = cur;
  }
  return out;
}

int MobileNetV2Impl::block_of(const std::string& parameter) {
  if (parameter.rfind("block", 0) != 0) return -1;
  return std::stoi(parameter.substr(5, parameter.find('_') - 5));
}

std::string MobileNetV2Impl::engine_name(const std::string& parameter) {
  std::string name = parameter;  // loaded_conv turned the first '.' into '_'
  const auto u = name.find('_');
  if (u != std::string::npos) name[u] = '.';
  return std::string(nets::kMobileNetV2Prefix) + name;
}

std::vector<torch::Tensor> MobileNetV2Impl::levels(const torch::Tensor& x) {
  return forward(x, std::vector<int>(nets::kMobileNetV2LevelBlock.begin(), nets::kMobileNetV2LevelBlock.end()));
}

}  // namespace osop::train
