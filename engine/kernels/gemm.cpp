#include "kernels/gemm.hpp"

#include <algorithm>

#include "shaders/gemm/gemm_params.h"
#include "vk/context.hpp"
#include "vk/error.hpp"
#include "vk/kernel.hpp"
#include "vk/recorder.hpp"
#include "vk/shader_table.hpp"
#include "vk/tile_store.hpp"

namespace osop {

GemmConfig default_gemm_config(const vk::Context& ctx, bool b_transposed) {
  const auto& caps = ctx.caps();
  if (caps.is_cpu) {
    // lavapipe: one workgroup = one SIMD vector of lanes; large register tiles, because
    // every fetch is a gather while spilled accumulators reload as plain vector loads.
    // Measured on 2 Zen 4 cores, 1024^3 (docs/lavapipe.md): NT 32x8 45 GFLOP/s at 16
    // lanes, NN 8x2 33 GFLOP/s.
    const uint32_t w = caps.subgroup_size;
    if (b_transposed) return w >= 16 ? GemmConfig{w, 32, 8} : GemmConfig{w, 32, 4};
    return GemmConfig{w, 8, 2};
  }
  // GPUs: untuned starting points (no GPU was available to tune on).
  return b_transposed ? GemmConfig{64, 4, 4} : GemmConfig{64, 4, 1};
}

static void require_vec4(const MatrixView& m, const char* what) {
  if (m.ld % 4 || m.offset % 4)
    throw vk::Error(std::string("gemm: ") + what + " " + m.shape() + " at element " +
                    std::to_string(m.offset) +
                    ": row stride and offset must be multiples of 4 elements (use padded_ld)");
  const uint64_t end4 = (m.end_element() + 3) / 4 * 4;
  if (end4 * dtype_size(m.dtype) > m.buffer->size())
    throw vk::Error(std::string("gemm: ") + what + " " + m.shape() +
                    ": the buffer must extend to the last row's 4-element boundary");
}

void gemm(vk::Context& ctx, vk::Recorder& rec, const MatrixView& a, const MatrixView& b,
          const MatrixView& c, bool b_transposed, float alpha, float beta, GemmConfig cfg) {
  a.check("gemm A");
  b.check("gemm B");
  c.check("gemm C");
  const uint32_t M = a.rows, K = a.cols;
  const uint32_t N = b_transposed ? b.rows : b.cols;
  const uint32_t Kb = b_transposed ? b.cols : b.rows;
  const std::string bname = b_transposed ? "B (N x K)" : "B (K x N)";
  if (Kb != K)
    throw vk::Error("gemm: A is " + a.shape() + " but " + bname + " is " + b.shape() +
                    ": inner dimensions " + std::to_string(K) + " and " + std::to_string(Kb) +
                    " differ");
  if (c.rows != M || c.cols != N)
    throw vk::Error("gemm: C is " + c.shape() + " but A " + a.shape() + " times " + bname + " " +
                    b.shape() + " is " + std::to_string(M) + "x" + std::to_string(N));
  if (a.dtype != b.dtype)
    throw vk::Error("gemm: A is " + a.shape() + " and B is " + b.shape() + ": dtypes differ");
  if (c.dtype != DType::F32) throw vk::Error("gemm: C must be f32, got " + c.shape());
  require_vec4(a, "A");
  require_vec4(b, "B");
  // A and B are read as 4-element texels; an RGBA16F view converts fp16 on fetch, so fp16
  // operands need no 16-bit storage feature here.
  const VkFormat texel = a.dtype == DType::F16 ? VK_FORMAT_R16G16B16A16_SFLOAT
                                               : VK_FORMAT_R32G32B32A32_SFLOAT;
  if (M == 0 || N == 0) return;

  // Unset fields: the device's tuned tile (vk/tile_store.hpp), else the built-in default.
  GemmConfig def = default_gemm_config(ctx, b_transposed);
  if (const auto t = vk::tuned_tile(ctx, b_transposed ? "gemm_nt" : "gemm_nn")) def = {(*t)[0], (*t)[1], (*t)[2]};
  if (!cfg.workgroup) cfg.workgroup = def.workgroup;
  // Fewer rows than a tile (stage 2: one crop's cells against the whole bank): rows per
  // invocation cut to the next power of two >= M, or every invocation computes the clamped
  // last row TM times over (M = 1 with the tuned TM = 32: 32x the work). Each output's
  // k-order is the same, so the results are too.
  if (!cfg.tm) {
    cfg.tm = def.tm;
    while (cfg.tm > 1 && cfg.tm / 2 >= M) cfg.tm /= 2;
  }
  if (!cfg.tn) cfg.tn = def.tn;
  using G = vk::shaders::Gemm;
  // PAIRS (NN): adjacent columns stored as one 64-bit value (gemm.comp), when every pair of
  // a dispatch is inside C and 8-byte aligned: even N, ldc and c_offset.
  auto kernel_for = [&](const shader::GemmParams& p) -> vk::Kernel& {
    const bool pairs = !b_transposed && p.N % 2 == 0 && p.ldc % 2 == 0 && p.c_offset % 2 == 0;
    return ctx.kernels().get(b_transposed ? vk::shaders::gemm_nt : vk::shaders::gemm_nn,
                             {{G::local_size_x, cfg.workgroup}, {G::local_size_y, 1}, {G::local_size_z, 1},
                              {G::tm, cfg.tm}, {G::tn, cfg.tn}, {G::pairs, pairs ? 1u : 0u}});
  };

  const auto& caps = ctx.caps();
  const uint64_t range = caps.bindable_range();
  // Texel views: at most maxTexelBufferElements texels, and no more than a storage binding
  // (so OSOP_MAX_BUFFER_RANGE exercises the splitting of every operand).
  const uint64_t texel_range =
      std::min<uint64_t>(range, caps.max_texel_buffer_elements * 4 * dtype_size(a.dtype));
  const uint64_t align = std::max(caps.min_storage_buffer_offset_alignment,
                                  std::max<uint64_t>(caps.min_texel_buffer_offset_alignment, 16));
  // Row blocks of A/C, and blocks of B rows (N for NT, K for NN).
  const uint64_t c_range = std::min<uint64_t>(range, caps.max_texel_buffer_elements * 4);
  const uint32_t mb =
      std::min({rows_per_binding(a, texel_range, align), rows_per_binding(c, c_range, align),
                caps.max_workgroup_count[1] * cfg.tm});
  uint32_t bb = rows_per_binding(b, texel_range, align);
  if (!b_transposed && bb < K) bb = std::max<uint32_t>(4, bb / 4 * 4);  // k-blocks stay vec4-aligned
  const uint32_t brows = b.rows;
  const uint32_t cols_per_thread = b_transposed ? 1 : 4;
  const uint32_t cols_per_group = cfg.workgroup * cfg.tn * cols_per_thread;

  for (uint32_t m0 = 0; m0 < M; m0 += mb) {
    const uint32_t m1 = std::min(M, m0 + mb);
    const RowBinding ab = bind_rows(a, m0, m1, align);
    const RowBinding cb = bind_rows(c, m0, m1, align);
    for (uint32_t r0 = 0; r0 < brows; r0 += bb) {
      const uint32_t r1 = std::min(brows, r0 + bb);
      const RowBinding bbind = bind_rows(b, r0, r1, align);
      shader::GemmParams p{};
      p.M = m1 - m0;
      p.lda = a.ld;
      p.ldb = b.ld;
      p.ldc = c.ld;
      p.a_offset = ab.element_offset;
      p.b_offset = bbind.element_offset;
      p.alpha = alpha;
      uint32_t n_cols;
      if (b_transposed) {  // this block computes columns r0..r1 of C
        p.N = r1 - r0;
        p.K = K;
        p.c_offset = cb.element_offset + r0;
        p.beta = beta;
        n_cols = p.N;
      } else {  // this block adds the k-range r0..r1 (A columns r0..r1)
        p.N = N;
        p.K = r1 - r0;
        p.a_offset += r0;
        p.c_offset = cb.element_offset;
        p.beta = r0 == 0 ? beta : 1.0f;
        n_cols = N;
      }
      const uint32_t groups_x = (n_cols + cols_per_group - 1) / cols_per_group;
      const uint32_t groups_y = (p.M + cfg.tm - 1) / cfg.tm;
      vk::Kernel& kernel = kernel_for(p);
      rec.dispatch(kernel, {ab.span.as_texels(texel), bbind.span.as_texels(texel), cb.span.as_texels(VK_FORMAT_R32_SFLOAT)}, p,
                   {groups_x * cfg.workgroup, groups_y, 1}, kernel.name().c_str());
    }
  }
}

}  // namespace osop
