// Stage 1 of OSOP (paper 3.1, eq. 1-2): every pixel feature f (1 x D) is correlated with
// all N template descriptors o_j, c = corr(f, o_j), then reduced by a 1x1 convolution
// W (L x N) to L channels, and summed for the raw attention A = max(0, sum_j c_j).
// Both are linear in c, so with normalised templates Ô (N x D):
//   explicit:  ĉ = (f̂ Ôᵀ) Wᵀ            (a pixels x N correlation tensor, then the conv)
//   collapsed: ĉ = f̂ (W Ô)ᵀ = f̂ Mᵀ      with M = W Ô  (L x D), computed once per object
//   attention: sum_j c_j = f̂ · s        with s = Σ_j ô_j (1 x D), likewise once
// The collapsed path costs O(pixels · D · L) instead of O(pixels · N · (D + L)); the
// explicit one is kept as the reference that tests hold the collapsed one against.
#pragma once

#include <cstdint>

#include "kernels/correlation.hpp"
#include "kernels/matrix.hpp"
#include "vk/buffer.hpp"

namespace osop {

class Stage1Correlation {
 public:
  // templates: N x D raw descriptors; conv_weight: L x N (the 1x1 convolution).
  Stage1Correlation(vk::Context& ctx, vk::Scheduler& sched, const MatrixView& templates, const MatrixView& conv_weight);

  uint32_t channels() const { return l_; }
  uint32_t dim() const { return d_; }
  // Records the collapsed path: out_c (pixels x L) = f̂ Mᵀ, out_a (pixels x 1) = f̂ · s
  // (before the max(0, ·) of eq. 2).
  void collapsed(vk::Recorder& rec, const MatrixView& features, const MatrixView& out_c, const MatrixView& out_a);
  // Records the explicit path through the full pixels x N correlation tensor (scratch is
  // allocated here): the reference for the collapsed path.
  void explicit_path(vk::Recorder& rec, const MatrixView& features, const MatrixView& out_c, const MatrixView& out_a);

 private:
  vk::Context& ctx_;
  Correlator corr_;
  uint32_t n_, d_, l_;
  vk::Buffer m_, s_, ones_, weight_, features_, full_;
};

}  // namespace osop
