#include "nets/stage3.hpp"

#include <cmath>

#include "kernels/gemm.hpp"
#include "kernels/pearson.hpp"
#include "nn/ops.hpp"
#include "vk/buffer.hpp"
#include "vk/error.hpp"

namespace osop::nets {

Stage3::Stage3(vk::Context& ctx, vk::Scheduler& sched, const nn::WeightFile& w) : ctx_(ctx) {
  feat_ = load_conv(ctx, sched, kStage3Feat, w);
  for (const auto& s : kStage3Head) head_.push_back(load_conv(ctx, sched, s, w));
}

void Stage3::correlate(vk::Recorder& rec, const nn::Tensor& a, const nn::Tensor& b, nn::Arena& arena, const std::string& name,
                       const nn::Tensor& out) const {
  const uint32_t pa = uint32_t(a.height * a.width), pb = uint32_t(b.height * b.width), d = uint32_t(a.channels);
  const vk::Buffer& ra = arena.buffer(name + ".a", size_t(pa) * d);
  const vk::Buffer& rb = arena.buffer(name + ".b", size_t(pb) * d);
  const vk::Buffer& na = arena.buffer(name + ".na", size_t(pa) * d);
  const vk::Buffer& nb = arena.buffer(name + ".nb", size_t(pb) * d);
  const vk::Buffer& c = arena.buffer(name + ".c", size_t(pa) * pb);
  nn::to_rows(ctx_, rec, a, ra, d);
  nn::to_rows(ctx_, rec, b, rb, d);
  pearson_normalize(ctx_, rec, matrix(ra, pa, d), matrix(na, pa, d));
  pearson_normalize(ctx_, rec, matrix(rb, pb, d), matrix(nb, pb, d));
  gemm(ctx_, rec, matrix(na, pa, d), matrix(nb, pb, d), matrix(c, pa, pb), /*b_transposed=*/true);  // patch px x template px
  nn::from_rows(ctx_, rec, c, pb, out);
}

const nn::Tensor& Stage3::record(vk::Recorder& rec, const Levels& patch, const Levels& templ, nn::Arena& arena) const {
  const nn::Tensor &p0 = *patch[0], &p1 = *patch[1], &t0 = *templ[0], &t1 = *templ[1];
  if (p0.height != kStage3Cells0 || p0.width != kStage3Cells0 || t0.height != kStage3Cells0 || t0.width != kStage3Cells0)
    throw vk::Error("stage 3: patch and template must be 64x64 crops (level 0 is " + p0.shape() + " and " + t0.shape() + ")");
  const nn::Tensor& c0 = arena.tensor("stage3.c0", kStage3Corr0, p0.height, p0.width);
  const nn::Tensor& c1 = arena.tensor("stage3.c1", kStage3Corr1, p1.height, p1.width);
  const nn::Tensor& c1u = arena.tensor("stage3.c1u", kStage3Corr1, p0.height, p0.width);
  const nn::Tensor& fe = arena.tensor("stage3.feat", kStage3Feat.out_c, p0.height, p0.width);
  const nn::Tensor& s01 = arena.tensor("stage3.s01", kStage3Corr0 + kStage3Corr1, p0.height, p0.width);
  const nn::Tensor& x = arena.tensor("stage3.x", kStage3Head[0].in_c, p0.height, p0.width);
  correlate(rec, p0, t0, arena, "stage3.corr0", c0);
  correlate(rec, p1, t1, arena, "stage3.corr1", c1);
  nn::resize(ctx_, rec, nn::ResizeMode::LinearHalfPixel, c1, c1u);
  feat_->record(rec, p0, fe);
  nn::concat_channels(ctx_, rec, c0, c1u, s01);
  nn::concat_channels(ctx_, rec, s01, fe, x);
  const nn::Tensor& h0 = arena.tensor("stage3.h0", kStage3Head[0].out_c, x.height, x.width);
  const nn::Tensor& h1 = arena.tensor("stage3.h1", kStage3Head[1].out_c, x.height, x.width);
  const nn::Tensor& h1u = arena.tensor("stage3.h1u", kStage3Head[1].out_c, x.height * 2, x.width * 2);
  const nn::Tensor& h2 = arena.tensor("stage3.h2", kStage3Head[2].out_c, x.height * 2, x.width * 2);
  const nn::Tensor& out = arena.tensor("stage3.out", kStage3Head[3].out_c, x.height * 2, x.width * 2);
  head_[0]->record(rec, x, h0);
  head_[1]->record(rec, h0, h1);
  nn::resize(ctx_, rec, nn::ResizeMode::LinearHalfPixel, h1, h1u);
  head_[2]->record(rec, h1u, h2);
  head_[3]->record(rec, h2, out);
  return out;
}

Matches decode_stage3(const std::vector<float>& out) {
  const int n = kStage3OutSize * kStage3OutSize, nb = kStage3Bins;
  if (out.size() != size_t(1 + 2 * nb) * n) throw vk::Error("decode_stage3: expected a 129 x 32 x 32 output");
  Matches m;
  m.mask.resize(n), m.u.resize(n), m.v.resize(n);
  for (int p = 0; p < n; ++p) {
    m.mask[p] = 1.0f / (1.0f + std::exp(-out[p]));
    int bu = 0, bv = 0;
    for (int b = 1; b < nb; ++b) {
      if (out[size_t(1 + b) * n + p] > out[size_t(1 + bu) * n + p]) bu = b;
      if (out[size_t(1 + nb + b) * n + p] > out[size_t(1 + nb + bv) * n + p]) bv = b;
    }
    m.u[p] = bu, m.v[p] = bv;
  }
  return m;
}

}  // namespace osop::nets
