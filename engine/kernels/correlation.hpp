// Pearson correlation of every row of a feature matrix (M x D) with every row of a
// template matrix (N x D): out[m, n] = corr(f_m, t_n) = <norm(f_m), norm(t_n)>, i.e. row
// normalisation followed by an NT GEMM. Stage 1 of OSOP correlates each image pixel's
// feature with all ~90K template descriptors this way (1,200 x 256 against 90,000: a
// 430 MB result, which the GEMM writes in row blocks that each fit one binding).
//
// The templates are normalised once (set_templates) and reused for every image.
#pragma once

#include <cstdint>
#include <memory>

#include "kernels/matrix.hpp"
#include "vk/buffer.hpp"
#include "vk/fwd.hpp"

namespace osop {

class Correlator {
 public:
  // dtype F16 stores the normalised operands in fp16 (half the memory traffic).
  Correlator(vk::Context& ctx, DType storage = DType::F32);

  // Normalises the N x D templates into the correlator's own buffer (recorded into rec).
  void set_templates(vk::Recorder& rec, const MatrixView& templates);
  // Records: normalise features (M x D) into scratch, then out = F̂ T̂ᵀ (M x N, f32).
  void correlate(vk::Recorder& rec, const MatrixView& features, const MatrixView& out);

  uint32_t template_count() const { return n_; }
  uint32_t dim() const { return d_; }
  MatrixView normalized_templates() const;

 private:
  vk::Context& ctx_;
  DType storage_;
  uint32_t n_ = 0, d_ = 0;
  vk::Buffer templates_, features_;
};

}  // namespace osop
