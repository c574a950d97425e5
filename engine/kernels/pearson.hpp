// Row-wise Pearson normalisation on the engine: every row x becomes
// (x - mean x) / ||x - mean x||, so corr(x, y) = <norm(x), norm(y)>. A constant row becomes
// the zero vector (its correlation with anything is 0). The output may be f16 (for the
// fp16 GEMM) and may have a padded stride; padding columns are written as zeros.
#pragma once

#include "kernels/matrix.hpp"
#include "vk/fwd.hpp"

namespace osop {

void pearson_normalize(vk::Context& ctx, vk::Recorder& rec, const MatrixView& in,
                       const MatrixView& out);

}  // namespace osop
