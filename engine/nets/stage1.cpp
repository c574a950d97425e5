#include "nets/stage1.hpp"

#include "kernels/attention.hpp"
#include "nn/ops.hpp"
#include "vk/buffer.hpp"
#include "vk/error.hpp"
#include "vk/scheduler.hpp"

namespace osop::nets {

std::array<std::vector<float>, kLevels> template_vectors(vk::Scheduler& sched, const Levels& levels,
                                                           const std::vector<float>& mask, int height, int width) {
  if (mask.size() != size_t(height) * width) throw vk::Error("template_vectors: the mask is not " + std::to_string(height) + "x" + std::to_string(width));
  std::array<std::vector<float>, kLevels> out;
  for (int k = 0; k < kLevels; ++k) {
    const nn::Tensor& f = *levels[size_t(k)];
    const int s = height / f.height;
    const auto chw = download_chw(sched, f);
    // Cell weights: the foreground share of each s x s cell, normalised to sum 1 (as the
    // trainer's adaptive average pool; an empty template gives the zero vector).
    std::vector<double> wgt(size_t(f.height) * f.width, 0.0);
    double total = 0;
    for (int y = 0; y < f.height; ++y)
      for (int x = 0; x < f.width; ++x) {
        double m = 0;
        for (int dy = 0; dy < s; ++dy)
          for (int dx = 0; dx < s; ++dx) m += mask[size_t(y * s + dy) * width + x * s + dx];
        wgt[size_t(y) * f.width + x] = m / (s * s);
        total += m / (s * s);
      }
    total = std::max(total, 1e-6);
    out[size_t(k)].assign(size_t(f.channels), 0.0f);
    for (int c = 0; c < f.channels; ++c) {
      double acc = 0;
      for (size_t p = 0; p < wgt.size(); ++p) acc += wgt[p] * chw[size_t(c) * wgt.size() + p];
      out[size_t(k)][size_t(c)] = float(acc / total);
    }
  }
  return out;
}

namespace {
std::string weight_prefix(Stage1Features f) { return f == Stage1Features::Pretrained ? kStage1PretrainedPrefix : ""; }
}  // namespace

bool Stage1::available(const nn::WeightFile& w, Stage1Features f) {
  return w.has(weight_prefix(f) + kStage1Decoder.back().name + ".weight");
}

Stage1::Stage1(vk::Context& ctx, vk::Scheduler& sched, const nn::WeightFile& w, Stage1Features f) : ctx_(ctx), features_(f) {
  const std::string prefix = weight_prefix(f);
  for (int k = 0; k < kLevels; ++k) {
    const ConvSpec& c = kStage1Corr[size_t(k)];
    const std::string name = prefix + c.name;
    corr_weights_[size_t(k)] = w.get(name + ".weight", {c.out_c, c.in_c, 1, 1});
    // W^k has no bias by construction (the collapse M = W Ô is exact only without one).
    const auto& b = w.get(name + ".bias", {c.out_c});
    for (float v : b)
      if (v != 0.0f) throw nn::WeightError("tensor '" + name + ".bias' must be zero (stage-1 correlation conv)");
    feat_[size_t(k)] = load_conv(ctx, sched, stage1_feat_spec(f, k), w, false, prefix);
  }
  for (size_t i = 0; i < kStage1Decoder.size(); ++i)
    dec_.push_back(load_conv(ctx, sched, kStage1Decoder[i], w, /*sigmoid=*/i + 1 == kStage1Decoder.size(), prefix));
}

Stage1::Object::Object(vk::Context& ctx, vk::Scheduler& sched, const Stage1& net, const Stage1Descriptor& d) {
  for (int k = 0; k < kLevels; ++k) {
    const uint32_t n = kStage1Templates, dim = uint32_t(stage1_level_dim(net.features(), k)), l = kStage1CorrChannels;
    if (d.vectors[size_t(k)].size() != size_t(n) * dim)
      throw vk::Error("stage 1: level " + std::to_string(k) + " descriptor holds " + std::to_string(d.vectors[size_t(k)].size()) +
                      " values, expected " + std::to_string(n) + " x " + std::to_string(dim));
    vk::Buffer t(ctx, size_t(n) * dim * 4, vk::MemoryUsage::Device, "stage1 templates");
    vk::Buffer wb(ctx, size_t(l) * n * 4, vk::MemoryUsage::Device, "stage1 W");
    sched.upload(t, d.vectors[size_t(k)].data(), size_t(n) * dim * 4);
    sched.upload(wb, net.corr_weights_[size_t(k)].data(), size_t(l) * n * 4);
    corr[size_t(k)] = std::make_unique<Stage1Correlation>(ctx, sched, matrix(t, n, dim), matrix(wb, l, n));
  }
}

const nn::Tensor& Stage1::record(vk::Recorder& rec, const Levels& levels, Object& obj, nn::Arena& arena) const {
  std::array<const nn::Tensor*, kLevels> stacked{};
  const vk::Buffer* last_attention = nullptr;
  const int last = kLevels - 1;
  for (int k = last; k >= 0; --k) {
    const nn::Tensor& f = *levels[size_t(k)];
    const std::string lv = "stage1.l" + std::to_string(k) + ".";
    const uint32_t pixels = uint32_t(f.height * f.width), dim = uint32_t(f.channels), l = kStage1CorrChannels;
    const vk::Buffer& rows = arena.buffer(lv + "rows", size_t(pixels) * dim);
    const vk::Buffer& c = arena.buffer(lv + "c", size_t(pixels) * l);
    const vk::Buffer& raw = arena.buffer(lv + "raw", pixels);
    const vk::Buffer& att = arena.buffer(lv + "att", pixels);
    nn::to_rows(ctx_, rec, f, rows, dim);
    obj.corr[size_t(k)]->collapsed(rec, matrix(rows, pixels, dim), matrix(c, pixels, l), matrix(raw, pixels, 1));
    if (k == last) {
      pixel_attention(ctx_, rec, raw, nullptr, att, pixels);
      last_attention = &att;
    } else {  // condition on the last level's attention, bilinearly upsampled
      const nn::Tensor& lf = *levels[size_t(last)];
      const nn::Tensor& a_last = arena.tensor(lv + "a_last", 1, lf.height, lf.width);
      const nn::Tensor& a_up = arena.tensor(lv + "a_up", 1, f.height, f.width);
      const vk::Buffer& up = arena.buffer(lv + "up", pixels);
      nn::from_rows(ctx_, rec, *last_attention, 1, a_last);
      nn::resize(ctx_, rec, nn::ResizeMode::LinearHalfPixel, a_last, a_up);
      nn::to_rows(ctx_, rec, a_up, up, 1);
      pixel_attention(ctx_, rec, raw, &up, att, pixels);
    }
    attend_features(ctx_, rec, att, matrix(rows, pixels, dim));  // f^ = A f - (1 - A) f, in place
    const nn::Tensor& fh = arena.tensor(lv + "fh", int(dim), f.height, f.width);
    const nn::Tensor& fe = arena.tensor(lv + "fe", kStage1FeatChannels, f.height, f.width);
    const nn::Tensor& ct = arena.tensor(lv + "ct", int(l), f.height, f.width);
    const nn::Tensor& st = arena.tensor(lv + "stack", kStage1LevelChannels, f.height, f.width);
    nn::from_rows(ctx_, rec, rows, dim, fh);
    feat_[size_t(k)]->record(rec, fh, fe);
    nn::from_rows(ctx_, rec, c, l, ct);
    nn::concat_channels(ctx_, rec, fe, ct, st);
    stacked[size_t(k)] = &st;
  }
  // Decoder: dec2 on level 2, then up x2 and [x, stack_k] for levels 1 and 0, then two
  // more up x2 + conv to the input size, then the sigmoid mask.
  auto conv = [&](size_t i, const nn::Tensor& x, const std::string& slot) -> const nn::Tensor& {
    const auto& s = dec_[i]->shape();
    const nn::Tensor& y = arena.tensor(slot, s.out_c, x.height, x.width);
    dec_[i]->record(rec, x, y);
    return y;
  };
  auto up = [&](const nn::Tensor& x, const std::string& slot) -> const nn::Tensor& {
    const nn::Tensor& y = arena.tensor(slot, x.channels, x.height * 2, x.width * 2);
    nn::resize(ctx_, rec, nn::ResizeMode::LinearHalfPixel, x, y);
    return y;
  };
  auto cat = [&](const nn::Tensor& a, const nn::Tensor& b, const std::string& slot) -> const nn::Tensor& {
    const nn::Tensor& y = arena.tensor(slot, a.channels + b.channels, a.height, a.width);
    nn::concat_channels(ctx_, rec, a, b, y);
    return y;
  };
  const nn::Tensor& x2 = conv(0, *stacked[2], "stage1.d2");
  const nn::Tensor& x1 = conv(1, cat(up(x2, "stage1.u2"), *stacked[1], "stage1.c1"), "stage1.d1");
  const nn::Tensor& x0 = conv(2, cat(up(x1, "stage1.u1"), *stacked[0], "stage1.c0"), "stage1.d0");
  const nn::Tensor& xs2 = conv(3, up(x0, "stage1.u0"), "stage1.ds2");
  const nn::Tensor& xs1 = conv(4, up(xs2, "stage1.us2"), "stage1.ds1");
  return conv(5, xs1, "stage1.mask");
}

}  // namespace osop::nets
