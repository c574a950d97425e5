#include "nets/stage2.hpp"

#include "kernels/pearson.hpp"
#include "nn/ops.hpp"
#include "shaders/nn/mask_cells_params.h"
#include "vk/buffer.hpp"
#include "vk/context.hpp"
#include "vk/error.hpp"
#include "vk/kernel.hpp"
#include "vk/recorder.hpp"
#include "vk/shader_table.hpp"

namespace osop::nets {

Stage2::Stage2(vk::Context& ctx, vk::Scheduler& sched, const nn::WeightFile& w) : ctx_(ctx) {
  proj_ = load_conv(ctx, sched, kStage2Proj, w);
}

void Stage2::record(vk::Recorder& rec, const Levels& levels, nn::Arena& arena, const vk::Buffer& out, uint64_t offset) const {
  const nn::Tensor& f = *levels[kStage2Level];
  if (f.height != kStage2Cells || f.width != kStage2Cells)
    throw vk::Error("stage 2: level " + std::to_string(kStage2Level) + " is " + f.shape() + ", expected a " +
                    std::to_string(kTemplateSize) + "x" + std::to_string(kTemplateSize) + " crop's");
  const nn::Tensor& p = arena.tensor("stage2.proj", kStage2Dim, f.height, f.width);
  proj_->record(rec, f, p);
  const uint32_t cells = uint32_t(f.height * f.width);
  const vk::Buffer& rows = arena.buffer("stage2.rows", size_t(cells) * kStage2Dim);
  nn::to_rows(ctx_, rec, p, rows, kStage2Dim);
  pearson_normalize(ctx_, rec, matrix(rows, cells, kStage2Dim), matrix(out, cells, kStage2Dim, kStage2Dim, DType::F32, offset));
}

void record_mask_stage2_vector(vk::Context& ctx, vk::Recorder& rec, const vk::Buffer& mask, const vk::Buffer& vec, uint64_t offset) {
  const uint32_t T = kTemplateSize, n = uint32_t(kStage2VectorSize);
  if (mask.size() < uint64_t(T) * T * 4 || vec.size() < (offset + n) * 4)
    throw vk::Error("record_mask_stage2_vector: need a 64x64 float mask ('" + mask.name() + "') and " + std::to_string(n) +
                    " floats at element " + std::to_string(offset) + " of '" + vec.name() + "'");
  const shader::MaskCellsParams p{T, uint32_t(kStage2Cells), uint32_t(kStage2Dim), uint32_t(offset)};
  vk::Kernel& k = ctx.kernels().get(vk::shaders::mask_cells, {{vk::shaders::MaskCells::local_size_x, 64}});
  rec.dispatch(k, {mask.span(), vec.span()}, p, {n, 1, 1}, "stage2.mask_cells");
}

void mask_stage2_vector(std::vector<float>& vec, const std::vector<float>& mask) {
  const int T = kTemplateSize, s = T / kStage2Cells;
  if (vec.size() != size_t(kStage2VectorSize) || mask.size() != size_t(T) * T)
    throw vk::Error("mask_stage2_vector: need a " + std::to_string(kStage2VectorSize) + "-vector and a 64x64 mask");
  for (int cy = 0; cy < kStage2Cells; ++cy)
    for (int cx = 0; cx < kStage2Cells; ++cx) {
      double m = 0;
      for (int dy = 0; dy < s; ++dy)
        for (int dx = 0; dx < s; ++dx) m += mask[size_t(cy * s + dy) * T + cx * s + dx];
      if (m / (s * s) > 0.5) continue;
      for (int c = 0; c < kStage2Dim; ++c) vec[size_t(cy * kStage2Cells + cx) * kStage2Dim + c] = 0.0f;
    }
}

}  // namespace osop::nets
