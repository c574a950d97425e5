#include "kernels/stage1_correlation.hpp"

#include <vector>

#include "kernels/gemm.hpp"
#include "kernels/pearson.hpp"
#include "vk/context.hpp"
#include "vk/error.hpp"
#include "vk/recorder.hpp"
#include "vk/scheduler.hpp"

namespace osop {

Stage1Correlation::Stage1Correlation(vk::Context& ctx, vk::Scheduler& sched, const MatrixView& t, const MatrixView& w)
    : ctx_(ctx), corr_(ctx), n_(t.rows), d_(t.cols), l_(w.rows) {
  if (w.cols != t.rows)
    throw vk::Error("stage 1: the 1x1 convolution is " + w.shape() + " but there are " + std::to_string(t.rows) +
                    " templates (" + t.shape() + ")");
  const uint32_t ldd = padded_ld(d_), ldn = padded_ld(n_);
  // A copy of W with a vec4-aligned stride (the GEMM reads it as texels).
  weight_ = vk::Buffer(ctx, uint64_t(l_) * ldn * 4, vk::MemoryUsage::Device, "stage1 W");
  m_ = vk::Buffer(ctx, uint64_t(l_) * ldd * 4, vk::MemoryUsage::Device, "stage1 M");
  s_ = vk::Buffer(ctx, uint64_t(ldd) * 4, vk::MemoryUsage::Device, "stage1 s");
  ones_ = vk::Buffer(ctx, uint64_t(ldn) * 4, vk::MemoryUsage::Device, "stage1 ones");
  std::vector<float> ones(ldn, 0.0f);
  std::fill(ones.begin(), ones.begin() + n_, 1.0f);
  sched.upload(ones_, ones.data(), ones.size() * 4);
  if (w.dtype != DType::F32) throw vk::Error("stage 1: the 1x1 convolution must be f32, got " + w.shape());
  w.check("stage 1 convolution");
  std::vector<float> wh(w.end_element() - w.offset);
  sched.download(*w.buffer, wh.data(), wh.size() * 4, w.offset * 4);
  std::vector<float> wp(size_t(l_) * ldn, 0.0f);
  for (uint32_t r = 0; r < l_; ++r)
    for (uint32_t c = 0; c < n_; ++c) wp[size_t(r) * ldn + c] = wh[size_t(r) * w.ld + c];
  sched.upload(weight_, wp.data(), wp.size() * 4);

  vk::Recorder rec = sched.record();
  corr_.set_templates(rec, t);  // Ô, N x D (stride ldd)
  const MatrixView on = corr_.normalized_templates();
  gemm(ctx, rec, matrix(weight_, l_, n_, ldn), on, matrix(m_, l_, d_, ldd), /*b_transposed=*/false);   // M = W Ô
  gemm(ctx, rec, matrix(ones_, 1, n_, ldn), on, matrix(s_, 1, d_, ldd), /*b_transposed=*/false);      // s = 1ᵀ Ô
  sched.run(rec);
}

void Stage1Correlation::collapsed(vk::Recorder& rec, const MatrixView& f, const MatrixView& out_c, const MatrixView& out_a) {
  if (f.cols != d_) throw vk::Error("stage 1: features are " + f.shape() + " but descriptors have " + std::to_string(d_) + " channels");
  const uint32_t ldd = padded_ld(d_);
  const uint64_t bytes = uint64_t(f.rows) * ldd * 4;
  if (!features_.valid() || features_.size() < bytes) features_ = vk::Buffer(ctx_, bytes, vk::MemoryUsage::Device, "stage1 f");
  const MatrixView fn = matrix(features_, f.rows, d_, ldd);
  pearson_normalize(ctx_, rec, f, fn);
  gemm(ctx_, rec, fn, matrix(m_, l_, d_, ldd), out_c, /*b_transposed=*/true);
  gemm(ctx_, rec, fn, matrix(s_, 1, d_, ldd), out_a, /*b_transposed=*/true);
}

void Stage1Correlation::explicit_path(vk::Recorder& rec, const MatrixView& f, const MatrixView& out_c, const MatrixView& out_a) {
  const uint32_t ldn = padded_ld(n_);
  const uint64_t bytes = uint64_t(f.rows) * ldn * 4;
  if (!full_.valid() || full_.size() < bytes) full_ = vk::Buffer(ctx_, bytes, vk::MemoryUsage::Device, "stage1 correlation");
  const MatrixView c = matrix(full_, f.rows, n_, ldn);
  corr_.correlate(rec, f, c);                                               // pixels x N
  gemm(ctx_, rec, c, matrix(weight_, l_, n_, ldn), out_c, /*b_transposed=*/true);  // 1x1 conv: C Wᵀ
  gemm(ctx_, rec, c, matrix(ones_, 1, n_, ldn), out_a, /*b_transposed=*/true);     // Σ_j c_j
}

}  // namespace osop
