// The four OSOP networks of one weight file on the engine, with their activation arena.
#pragma once

#include <string>

#include <memory>

#include "nets/backbone.hpp"
#include "nets/pretrained_cells.hpp"
#include "nets/stage1.hpp"
#include "nets/stage2.hpp"
#include "nets/stage3.hpp"

namespace osop::pipeline {

struct Networks {
  // pretrained_path: the pretrained extractor (assets/pretrained, osop import-tflite) for
  // the untrained-cells stage 2; empty: none.
  Networks(vk::Context& ctx, vk::Scheduler& sched, const std::string& weights_path, const std::string& pretrained_path = "");
  vk::Context& ctx;
  vk::Scheduler& sched;
  std::string weights_path;
  // XXH3 of the backbone and stage-2 tensors: the bank's stage-2 vectors depend on nothing
  // else, so a cache survives retraining stage 1 or stage 3.
  uint64_t features_hash;
  // XXH3 of stage 1's backbone: the stage-1 descriptor depends on nothing else.
  uint64_t descriptor_hash;
  nn::WeightFile weights;
  nets::Backbone backbone;         // stages 2 and 3: patches, templates
  nets::Backbone stage1_backbone;  // stage 1: the image and the descriptor templates
  nets::Stage1 stage1;
  nets::Stage2 stage2;
  nets::Stage3 stage3;
  nn::Arena arena;
  // Stage 2 from the pretrained extractor alone (nets/pretrained_cells.hpp), when given.
  std::unique_ptr<nets::PretrainedCells> cells;
  uint64_t cells_hash = 0;  // XXH3 of its weights: the bank's cell descriptors depend on nothing else
  // Uploads an RGB image (sides multiples of 16) into arena slot prefix + "input" and
  // records `net` (backbone or stage1_backbone) on it.
  nets::Levels features(vk::Recorder& rec, const Image8& rgb, const std::string& prefix, const nets::Backbone& net);
};

}  // namespace osop::pipeline
