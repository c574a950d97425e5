// MobileNetV2 (nets/arch.hpp kMobileNetV2Blocks) on the engine: the pretrained feature
// extractor of ../shared/data/pretrained, imported from its TFLite file and run at any
// input size (TF SAME padding follows the size), up to any block, with the outputs of
// chosen blocks (OSOP's levels: kMobileNetV2LevelBlock) returned.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "io/image.hpp"
#include "nn/arena.hpp"
#include "nn/conv2d.hpp"
#include "nn/safetensors.hpp"
#include "nn/tflite.hpp"
#include "vk/fwd.hpp"

namespace osop::nets {

// The MobileNetV2 layers of a TFLite graph as named weights (arch.hpp's names), checked
// operator by operator against the architecture: the stem, then for each block its expand
// (when the block has one), depthwise and project convolutions and its residual ADD.
// Reads the ImageNet classifiers and DeepLabv3's dilated encoder (metadata "mnv2.dilated").
// `blocks`: how many blocks to import (17: all). Throws tflite::Error naming the operator
// where the graph departs from MobileNetV2.
// block_outputs (optional): the TFLite tensor holding each imported block's output.
nn::WeightFile import_mobilenet_v2(const nn::tflite::Model& model, int blocks = 17, std::vector<int>* block_outputs = nullptr);

// Stage 1's extractor: the pretrained network with the tensors that osop-train fine-tuned
// for stage 1 (fit --tune-from-block; weights "<kStage1PretrainedPrefix>mnv2.*", e.g.
// "pretrained.mnv2.block12.dw.weight") in place of its own. Stage 2's cells keep the
// pretrained network. Throws WeightError naming a tuned tensor the pretrained file lacks
// or whose shape differs.
nn::WeightFile stage1_extractor_weights(const nn::WeightFile& pretrained, const nn::WeightFile& weights);
// Whether `weights` holds any such tuned tensor, and the prefix they share ("pretrained.mnv2.").
bool has_tuned_extractor(const nn::WeightFile& weights);
std::string tuned_extractor_prefix();

class MobileNetV2 {
 public:
  // Every block present in `w` (at least one), as its metadata says (dilated or not).
  MobileNetV2(vk::Context& ctx, vk::Scheduler& sched, const nn::WeightFile& w);
  int blocks() const { return int(blocks_.size()); }
  bool dilated() const { return dilated_; }
  // Records the stem and blocks 0..max(taps) on x (3 x H x W, from input_chw); returns the
  // output of each tap block, alive in `arena` (slots named prefix + ...) until the next
  // record with the same prefix. batch > 1: x holds that many images of the same size
  // stacked along the height, and so do the outputs (one dispatch per layer for all).
  std::vector<const nn::Tensor*> record(vk::Recorder& rec, const nn::Tensor& x, nn::Arena& arena, const std::vector<int>& taps,
                                        const std::string& prefix = "mnv2.", int batch = 1) const;
  double flops(int height, int width, int last_block) const;
  // RGB(A) 8-bit -> (rgb - 127.5) / 127.5 as CHW floats.
  static std::vector<float> input_chw(const Image8& rgb);
  // Images [first, first + count) resized to side x side (bilinear, as PIL) and stacked
  // along the height as input_chw floats: the input of record(..., batch = count).
  static std::vector<float> batch_input_chw(const std::vector<Image8>& images, size_t first, int count, int side);

 private:
  struct Block {
    std::unique_ptr<nn::Conv2d> expand;  // null when expand == 1
    std::unique_ptr<nn::DepthwiseConv2d> dw;
    std::unique_ptr<nn::Conv2d> project;
    bool residual = false;
  };
  vk::Context& ctx_;
  std::unique_ptr<nn::Conv2d> stem_;
  std::vector<Block> blocks_;
  bool dilated_ = false;
};

}  // namespace osop::nets
