// The four OSOP networks of one weight file on the engine, with their activation arena.
#pragma once

#include <string>

#include <memory>

#include "nets/backbone.hpp"
#include "nets/cell_head.hpp"
#include "nets/pretrained_cells.hpp"
#include "nets/pretrained_matches.hpp"
#include "nets/stage1.hpp"
#include "nets/stage2.hpp"
#include "nets/stage3.hpp"

namespace osop::pipeline {

struct Networks {
  // Which stage 1 runs: on the pretrained extractor's features (needs `pretrained_path` and
  // the weights' kStage1PretrainedPrefix tensors), on osop's own backbone copy, or (Auto)
  // the pretrained one wherever both are there.
  enum class Stage1Choice { Auto, Scratch, Pretrained };
  // pretrained_path: the pretrained extractor (assets/pretrained, osop import-tflite): the
  // untrained-cells stage 2 and stage 1's features; empty: none.
  // cells: the pretrained cells' settings (stage 2; the object caches are keyed by them).
  Networks(vk::Context& ctx, vk::Scheduler& sched, const std::string& weights_path, const std::string& pretrained_path = "",
           Stage1Choice stage1 = Stage1Choice::Auto, nets::PretrainedCellsOptions cells = {});
  vk::Context& ctx;
  vk::Scheduler& sched;
  std::string weights_path;
  // XXH3 of the backbone and stage-2 tensors: the bank's stage-2 vectors depend on nothing
  // else, so a cache survives retraining stage 1 or stage 3.
  uint64_t features_hash;
  // XXH3 of the stage-1 descriptor's extractor (stage 1's backbone copy, or the pretrained
  // network) and which one it is: the stage-1 descriptor depends on nothing else.
  uint64_t descriptor_hash;
  uint64_t weights_hash;  // XXH3 of every tensor of the weights file and the pretrained one: what results depend on
  nn::WeightFile weights;
  nn::WeightFile pretrained;       // empty without a pretrained_path
  nets::Backbone backbone;         // stages 2 and 3: patches, templates
  nets::Backbone stage1_backbone;  // stage 1 (Scratch): the image and the descriptor templates
  nets::Stage1 stage1;
  nets::Stage2 stage2;
  nets::Stage3 stage3;
  nn::Arena arena;
  // Stage 2 from the pretrained extractor alone (nets/pretrained_cells.hpp), when given;
  // its network also gives stage 1's levels when stage 1 runs on pretrained features.
  std::unique_ptr<nets::PretrainedCells> cells;
  uint64_t cells_hash = 0;  // XXH3 of its weights: the bank's cell descriptors depend on nothing else
  // Stage 1's own extractor when the weights fine-tuned some of its blocks
  // (nets::stage1_extractor_weights); else stage 1 reads the cells' network.
  std::unique_ptr<nets::MobileNetV2> stage1_extractor;
  // Stage 2's trained head on those cells (nets/cell_head.hpp), when the weights file has
  // one (osop-train stage2m) and the cells are there; ObjectOptions::cells_head applies it.
  std::unique_ptr<nets::CellHead> cell_head;
  // Stage 3 from the same extractor, untrained (nets/pretrained_matches.hpp), when given;
  // EstimatorOptions::stage3 picks it. Replace it to compare other settings (eval-stages).
  std::unique_ptr<nets::PretrainedMatcher> matcher;
  // Uploads an RGB image (sides multiples of 16) into arena slot prefix + "input" and
  // records `net` (backbone or stage1_backbone) on it.
  nets::Levels features(vk::Recorder& rec, const Image8& rgb, const std::string& prefix, const nets::Backbone& net);
  // The levels stage 1 reads, of an image or a descriptor template: its backbone copy's,
  // or the pretrained MobileNetV2's taps (kMobileNetV2LevelBlock).
  nets::Levels stage1_levels(vk::Recorder& rec, const Image8& rgb, const std::string& prefix);
};

}  // namespace osop::pipeline
