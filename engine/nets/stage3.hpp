// Stage 3 on the engine: dense 2D-2D matching of a 64 x 64 patch to its matched template
// (paper 3.3). Level-0 correlation of every patch pixel with every template pixel (16 x 16
// -> 256 channels) and the level-1 one (8 x 8 -> 64 channels, upsampled x2), stacked with
// the patch's own features, through the conv head of nets/arch.hpp: 129 x 32 x 32 =
// a mask logit, 64 u-bin and 64 v-bin logits of the template pixel each patch pixel shows.
#pragma once

#include <memory>
#include <vector>

#include "nets/backbone.hpp"

namespace osop::nets {

class Stage3 {
 public:
  Stage3(vk::Context& ctx, vk::Scheduler& sched, const nn::WeightFile& w);
  // Records the head's output into arena slot "stage3.out" (1 + 2 * 64 channels, 32 x 32).
  const nn::Tensor& record(vk::Recorder& rec, const Levels& patch, const Levels& templ, nn::Arena& arena) const;

 private:
  void correlate(vk::Recorder& rec, const nn::Tensor& a, const nn::Tensor& b, nn::Arena& arena, const std::string& name,
                 const nn::Tensor& out) const;
  vk::Context& ctx_;
  std::unique_ptr<nn::Conv2d> feat_;
  std::vector<std::unique_ptr<nn::Conv2d>> head_;
};

// Decoded stage-3 output: per 32 x 32 output pixel (stride 2 of the patch), the mask
// probability and the argmax template pixel (u, v) in 64 x 64 template coordinates.
struct Matches {
  std::vector<float> mask;  // 32 * 32
  std::vector<int> u, v;    // 32 * 32
};
Matches decode_stage3(const std::vector<float>& out_chw);

}  // namespace osop::nets
