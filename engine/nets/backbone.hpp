// The feature extractor F_FE on the engine: the convolutions of nets/arch.hpp kBackbone,
// giving the three feature levels (strides 4, 8, 16) of a normalised RGB input whose
// sides are multiples of 16.
#pragma once

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "nets/layers.hpp"
#include "nn/arena.hpp"

namespace osop::nets {

using Levels = std::array<const nn::Tensor*, kLevels>;

class Backbone {
 public:
  // prefix: of the weight names ("" the shared backbone, kStage1BackbonePrefix stage 1's).
  Backbone(vk::Context& ctx, vk::Scheduler& sched, const nn::WeightFile& w, const std::string& prefix = "");
  // Records the network on x (3 x H x W); the levels live in `arena` slots named
  // prefix + "level<k>" until the next record with the same prefix.
  Levels record(vk::Recorder& rec, const nn::Tensor& x, nn::Arena& arena, const std::string& prefix = "") const;
  double flops(int height, int width) const;

 private:
  std::vector<std::unique_ptr<nn::Conv2d>> layers_;
};

}  // namespace osop::nets
