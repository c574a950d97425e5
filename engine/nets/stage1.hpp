// Stage 1 on the engine: one-shot segmentation of the object in an image (paper 3.1).
// Per level k, with the collapsed correlation (kernels/stage1_correlation.hpp): ĉ^k =
// f̂^k M^kᵀ and A^k = max(0, f̂^k · s^k); the attention of eq. 2-3 (levels below the last
// conditioned on its upsampled final attention); the attended features A f - (1 - A) f
// through a 1x1 conv; [f^, c] stacked; then the decoder of nets/arch.hpp to a sigmoid mask
// of the input's size.
#pragma once

#include <array>
#include <memory>
#include <vector>

#include "kernels/stage1_correlation.hpp"
#include "nets/backbone.hpp"

namespace osop::nets {

// The object's stage-1 descriptor grid: per level, N x D_k raw template vectors (the mean
// of each template's features over its foreground), row-major.
struct Stage1Descriptor {
  std::array<std::vector<float>, kLevels> vectors;
};

// Descriptor vectors of templates from their backbone levels and masks (mask: H x W, 0/1,
// at the template's resolution): the mean over each level cell's foreground share.
std::array<std::vector<float>, kLevels> template_vectors(vk::Scheduler& sched, const Levels& levels,
                                                           const std::vector<float>& mask, int height, int width);

class Stage1 {
 public:
  // features: which extractor's levels it is fed (Scratch: osop's backbone copy, weights
  // "stage1.*"; Pretrained: MobileNetV2's taps, weights kStage1PretrainedPrefix + "stage1.*").
  Stage1(vk::Context& ctx, vk::Scheduler& sched, const nn::WeightFile& w, Stage1Features features = Stage1Features::Scratch);
  // Whether `w` holds the stage-1 weights for these features.
  static bool available(const nn::WeightFile& w, Stage1Features features);
  Stage1Features features() const { return features_; }

  // The per-object part: M^k = W^k Ô^k and s^k, computed once (at onboarding).
  class Object {
   public:
    Object(vk::Context& ctx, vk::Scheduler& sched, const Stage1& net, const Stage1Descriptor& d);
    std::array<std::unique_ptr<Stage1Correlation>, kLevels> corr;
  };

  // Records the mask probabilities (1 x H x W at the backbone input's size) into `arena`
  // slot "stage1.mask".
  const nn::Tensor& record(vk::Recorder& rec, const Levels& levels, Object& object, nn::Arena& arena) const;

 private:
  friend class Object;
  vk::Context& ctx_;
  Stage1Features features_;
  std::array<std::vector<float>, kLevels> corr_weights_;  // W^k, L x N
  std::array<std::unique_ptr<nn::Conv2d>, kLevels> feat_;
  std::vector<std::unique_ptr<nn::Conv2d>> dec_;
};

}  // namespace osop::nets
