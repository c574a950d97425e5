// The OSOP networks in libtorch, built from engine/nets/arch.hpp (the one definition the
// engine runs too). Conventions the engine must share, and does (tests/test_nets.cpp):
//   - Pearson normalisation of a feature vector: centred, divided by its norm; a constant
//     vector becomes zero (shaders/corr/pearson_norm.comp);
//   - the attention of eq. 2-4 (shaders/corr/attention.comp): A = max(0, sum_j c_j),
//     times the last level's final attention bilinearly upsampled (levels < last), zeroed
//     at or below its spatial mean, divided by its maximum;
//   - upsampling: bilinear, half-pixel centres (align_corners = false), exactly x2.
#pragma once

#include <torch/torch.h>

#include <array>
#include <string>
#include <vector>

#include "nets/arch.hpp"
#include "nn/safetensors.hpp"

namespace osop::train {

// Conv (bias unless batch norm follows) + optional batch norm + optional ReLU.
struct ConvBlockImpl : torch::nn::Module {
  explicit ConvBlockImpl(const nets::ConvSpec& s);
  torch::Tensor forward(const torch::Tensor& x);
  nets::ConvSpec spec;
  torch::nn::Conv2d conv{nullptr};
  torch::nn::BatchNorm2d bn{nullptr};
};
TORCH_MODULE(ConvBlock);

// Pearson normalisation along `dim` (the engine's rule for constant vectors).
torch::Tensor pearson(const torch::Tensor& x, int64_t dim = 1);
torch::Tensor normalize_input(const torch::Tensor& rgb_u8);  // B x 3 x H x W uint8 -> float
torch::Tensor pretrained_input(const torch::Tensor& rgb01);   // [0, 1] floats -> MobileNetV2's (rgb - 127.5) / 127.5
torch::Tensor upsample2(const torch::Tensor& x);              // bilinear, half-pixel, x2
torch::Tensor upsample_to(const torch::Tensor& x, int64_t h, int64_t w);

struct BackboneImpl : torch::nn::Module {
  // prefix: put before the weight names on export ("" shared, "stage1." stage 1's copy).
  explicit BackboneImpl(std::string prefix = "");
  std::vector<torch::Tensor> forward(const torch::Tensor& x);  // the kLevels level maps
  std::vector<ConvBlock> layers;
  std::string prefix;
};
TORCH_MODULE(Backbone);

// Per-template stage-1 descriptor vectors from template features: the mean over each
// template's foreground cells (mask B x 1 x H x W in {0,1} at input resolution).
std::vector<torch::Tensor> template_descriptors(const std::vector<torch::Tensor>& levels, const torch::Tensor& mask);

// Eq. 2-3 for a batch: raw B x 1 x H x W, last (optional) already upsampled.
torch::Tensor pixel_attention(const torch::Tensor& raw, const torch::Tensor& last);

struct MobileNetV2Impl;

struct Stage1Impl : torch::nn::Module {
  // Scratch: with its own copy of osop's backbone; Pretrained: fed the frozen pretrained
  // MobileNetV2's level taps (no backbone of its own).
  explicit Stage1Impl(nets::Stage1Features features = nets::Stage1Features::Scratch);
  // levels: backbone outputs of the image; desc[k]: B x N x D_k raw template vectors.
  // Returns mask logits B x 1 x H x W (input size).
  torch::Tensor forward(const std::vector<torch::Tensor>& levels, const std::vector<torch::Tensor>& desc);
  // The head's blocks in export order: correlation reductions, attended-feature convs, decoder.
  std::vector<ConvBlock> blocks() const;
  std::vector<ConvBlock> corr, feat, dec;
  Backbone backbone{nullptr};  // stage 1's own feature extractor (nets::kStage1BackbonePrefix); Scratch only
  // Pretrained only: stage 1's own copy of the pretrained MobileNetV2, registered as
  // "extractor" by own_extractor (every parameter frozen there); fit --tune-from-block
  // fine-tunes its upper blocks. Untuned, it equals the pretrained network.
  std::shared_ptr<MobileNetV2Impl> extractor;
  void own_extractor(std::shared_ptr<MobileNetV2Impl> copy);
  nets::Stage1Features features;
};
TORCH_MODULE(Stage1);

struct Stage2Impl : torch::nn::Module {
  Stage2Impl();
  // Level-1 features -> Pearson-normalised B x D' x 8 x 8 cell descriptors.
  torch::Tensor forward(const torch::Tensor& level1);
  ConvBlock proj{nullptr};
};
TORCH_MODULE(Stage2);
// sim(f, t) of eq. 5 as the mean correlation over the patch's foreground cells:
// f, t: B x D' x h x w normalised, mask B x 1 x h x w. Returns B values in [-1, 1].
torch::Tensor stage2_similarity(const torch::Tensor& f, const torch::Tensor& t, const torch::Tensor& mask);

// Stage 2 on the pretrained extractor ("stage2m"): the untrained cells of
// nets/pretrained_cells (MobileNetV2 block 5 of the 64^2 crop resized to 128^2, average-pooled
// to 8 x 8 cells, each L2-normalised) and, trained on top, a head that works on each cell
// alone: a residual MLP (C -> hidden -> C, the last layer zero at first, so training starts
// from the untrained cells) whose output is normalised again, and a per-cell weight of the
// query's cells (softmax-free: sigmoid, then divided by its mean over the cells). Both are
// functions of one normalised cell, so the engine applies them to the bank's cached cells
// (nets/cell_head.hpp) and stage 2 stays one GEMM row per template.
struct CellHeadImpl : torch::nn::Module {
  explicit CellHeadImpl(int channels = 32, int hidden = 64, int weight_hidden = 16);
  torch::Tensor project(const torch::Tensor& cells);  // B x C x h x w normalised -> the same, projected
  torch::Tensor weight(const torch::Tensor& cells);   // B x C x h x w -> B x 1 x h x w, mean 1 per sample
  torch::nn::Conv2d fc1{nullptr}, fc2{nullptr}, w1{nullptr}, w2{nullptr};
};
TORCH_MODULE(CellHead);
// Cells of 64^2 crops (u8 B x 3 x 64 x 64, or floats in [0, 1]) as the engine computes them.
torch::Tensor pretrained_cells(MobileNetV2Impl& net, const torch::Tensor& rgb01);
// Per-cell coverage of masks (B x 1 x 64 x 64 in {0, 1}) in the same 8 x 8 split.
torch::Tensor cell_coverage(const torch::Tensor& mask);
// Template-masked similarity of every query with every template (B x N): sum_c w_qc cov_nc
// <q_c, t_c> / sum_c cov_nc, w_q the query weights (ones: the untrained rule).
torch::Tensor cell_similarity(const torch::Tensor& q, const torch::Tensor& wq, const torch::Tensor& t, const torch::Tensor& cov);

struct Stage3Impl : torch::nn::Module {
  Stage3Impl();
  // Patch and template backbone levels -> B x (1 + 2 bins) x 32 x 32 (mask logit, u, v).
  torch::Tensor forward(const std::vector<torch::Tensor>& patch, const std::vector<torch::Tensor>& templ);
  ConvBlock feat{nullptr};
  std::vector<ConvBlock> head;
};
TORCH_MODULE(Stage3);
// Correlation of every pixel of a (B x D x h x w) with every pixel of b: B x (h w) x h x w,
// channel q = template pixel (q / w, q % w).
torch::Tensor all_pairs_correlation(const torch::Tensor& a, const torch::Tensor& b);

// Named, batch-norm-folded conv weights of a module's blocks, for the safetensors export.
struct ExportTensor {
  std::string name;
  std::vector<int64_t> shape;
  std::vector<float> values;
};
void export_blocks(const std::vector<ConvBlock>& blocks, std::vector<ExportTensor>& out, const std::string& prefix = "");

// The pretrained MobileNetV2 (nets/arch.hpp kMobileNetV2Blocks, the table the engine's
// nets/mobilenet_v2 builds from), with the weights of an osop MobileNetV2 file (osop
// import-tflite: batch norm already folded). TF "SAME" padding is computed from the input
// size, the extra row / column at the bottom / right, as the engine does.
struct MobileNetV2Impl : torch::nn::Module {
  explicit MobileNetV2Impl(const nn::WeightFile& w);
  // x: B x 3 x H x W, (rgb - 127.5) / 127.5. Returns the outputs of the `taps` blocks.
  std::vector<torch::Tensor> forward(const torch::Tensor& x, const std::vector<int>& taps);
  // OSOP's three levels (nets::kMobileNetV2LevelBlock).
  std::vector<torch::Tensor> levels(const torch::Tensor& x);
  // The block a parameter name belongs to ("block7_dw.weight" -> 7), -1 for the stem.
  static int block_of(const std::string& parameter);
  // A parameter's name in the engine's weights ("block7_dw.weight" -> "mnv2.block7.dw.weight").
  static std::string engine_name(const std::string& parameter);
  struct Block {
    torch::nn::Conv2d expand{nullptr}, dw{nullptr}, project{nullptr};
    int stride = 1, dilation = 1;
    bool residual = false;
  };
  torch::nn::Conv2d stem{nullptr};
  std::vector<Block> blocks;
};
TORCH_MODULE(MobileNetV2);

}  // namespace osop::train

