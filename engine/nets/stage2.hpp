// Stage 2 on the engine: template-matching descriptors (paper 3.2). A 64 x 64 crop's
// level-1 features go through the 1x1 projection (64 -> D' = 16); every one of the 8 x 8
// cells is Pearson-normalised, so sim(f, t) = sum_hw corr(f_hw, t_hw) is the dot product
// of the two flattened 1024-vectors (the patch's background cells zeroed): one NT GEMM of
// the patch vectors against every template's.
#pragma once

#include <memory>

#include "nets/backbone.hpp"

namespace osop::nets {

inline constexpr int kStage2VectorSize = kStage2Cells * kStage2Cells * kStage2Dim;  // 1024

class Stage2 {
 public:
  Stage2(vk::Context& ctx, vk::Scheduler& sched, const nn::WeightFile& w);
  // Records the normalised cell descriptors of one crop into `out` (64 cells x 16, cell
  // y * 8 + x, row-major: kStage2VectorSize floats at element `offset`).
  void record(vk::Recorder& rec, const Levels& levels, nn::Arena& arena, const vk::Buffer& out, uint64_t offset = 0) const;

 private:
  vk::Context& ctx_;
  std::unique_ptr<nn::Conv2d> proj_;
};

// Zeroes the descriptor cells whose foreground share (mask: 64 x 64 in [0, 1]) is at most
// one half, as the trainer does with the patch's segmentation: on the host (the
// reference) ...
void mask_stage2_vector(std::vector<float>& vec, const std::vector<float>& mask64);
// ... and on the device, recorded after Stage2::record (mask: 64 x 64 floats; the vector
// kStage2VectorSize floats at element `offset` of `vec`, masked in place).
void record_mask_stage2_vector(vk::Context& ctx, vk::Recorder& rec, const vk::Buffer& mask64, const vk::Buffer& vec, uint64_t offset = 0);

}  // namespace osop::nets
