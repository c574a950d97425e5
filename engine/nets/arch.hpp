// The OSOP network architectures, defined once: the trainer (tools/train, libtorch) and
// the engine (engine/nets, compute shaders) both build their layers from these tables, so
// the two cannot drift apart; a parity test holds their outputs together.
//
// Sizes are chosen for 2 CPU cores (docs/networks.md has the budget):
//   backbone F_FE  3 -> 32 (stride 4, level 0) -> 64 (stride 8, level 1) -> 96 (stride 16,
//                  level 2); ~17 MFLOP per 64x64 template, ~0.33 GFLOP per 320x240 image;
//   stage 1        per level: the correlation with the object descriptor (N = 42 views x 4
//                  in-plane templates), a 1x1 conv N -> 16, the attention of eq. 2-4, the
//                  attended features through a 1x1 conv D -> 16; a decoder from stride 16
//                  to the input size stacking [f^, c] at every level; sigmoid mask;
//   stage 2        a 1x1 conv of level 1 (64 -> 16) on 64x64 crops: 8x8x16 per template;
//   stage 3        level-0 correlation of every patch pixel with the 16x16 template pixels
//                  (256 channels) plus the level-1 one (64, upsampled), the patch's own
//                  features, a small conv head at stride 2 -> a mask logit and 64 u-bins +
//                  64 v-bins of the matching template pixel (64x64 template).
// Weight names are "<table entry name>.weight" (out x in x k x k) and ".bias" (out); batch
// norm is folded into them when the trainer exports.
#pragma once

#include <array>
#include <cstdint>

namespace osop::nets {

struct ConvSpec {
  const char* name;
  int in_c, out_c, k, stride;
  bool relu;  // fused ReLU after the convolution (and batch norm while training)
  bool bn;    // trained with batch norm (folded on export)
  bool bias = true;  // false: no bias at all (the exported bias is zero)
};

// Input normalisation: x = (rgb / 255 - mean) / std, per channel.
inline constexpr float kInputMean = 0.5f, kInputStd = 0.25f;

// ---- backbone F_FE ---------------------------------------------------------------------
inline constexpr std::array<ConvSpec, 7> kBackbone{{
    {"backbone.conv0", 3, 16, 3, 2, true, true},   // stride 2
    {"backbone.conv1", 16, 32, 3, 2, true, true},  // stride 4
    {"backbone.conv2", 32, 32, 3, 1, true, true},  // level 0
    {"backbone.conv3", 32, 64, 3, 2, true, true},  // stride 8
    {"backbone.conv4", 64, 64, 3, 1, true, true},  // level 1
    {"backbone.conv5", 64, 96, 3, 2, true, true},  // stride 16
    {"backbone.conv6", 96, 96, 3, 1, false, false},  // level 2 (linear: nothing follows)
}};
inline constexpr int kLevels = 3;
inline constexpr std::array<int, kLevels> kLevelLayer{2, 4, 6};  // backbone layer giving level k
inline constexpr std::array<int, kLevels> kLevelDim{32, 64, 96};
inline constexpr std::array<int, kLevels> kLevelStride{4, 8, 16};
// Inputs must be a multiple of the coarsest stride.
inline constexpr int kInputMultiple = 16;

// ---- templates -------------------------------------------------------------------------
inline constexpr int kTemplateSize = 64;  // template and stage-2/3 patch side, pixels

// ---- stage 1: one-shot segmentation ----------------------------------------------------
// The descriptor grid: icosphere(1) view directions x in-plane rotations; templates are
// rendered like the bank's (render/view_sampling.hpp) and each gives one vector per level:
// the mean of its features over the template's foreground.
// Stage 1 runs its own copy of the backbone (weights "stage1.backbone.conv<i>.*"): it starts
// as the shared backbone and is fine-tuned on segmentation, while stages 2 and 3 (and the
// template bank's features) keep the shared one. Only the image and the 168 descriptor
// templates pass through it, so the copy costs no run time.
inline constexpr const char* kStage1BackbonePrefix = "stage1.";
inline constexpr int kStage1Views = 42, kStage1Inplane = 4;
inline constexpr int kStage1Templates = kStage1Views * kStage1Inplane;  // N
inline constexpr int kStage1CorrChannels = 16;  // L^k
inline constexpr int kStage1FeatChannels = 16;  // 1x1 conv of the attended features
// Correlation reduction W^k (N -> L, no bias: the collapsed path M = W Ô is exact) and the
// attended-feature 1x1 convs, per level.
inline constexpr std::array<ConvSpec, kLevels> kStage1Corr{{
    {"stage1.corr0", kStage1Templates, kStage1CorrChannels, 1, 1, false, false, false},
    {"stage1.corr1", kStage1Templates, kStage1CorrChannels, 1, 1, false, false, false},
    {"stage1.corr2", kStage1Templates, kStage1CorrChannels, 1, 1, false, false, false},
}};
inline constexpr std::array<ConvSpec, kLevels> kStage1Feat{{
    {"stage1.feat0", 32, kStage1FeatChannels, 1, 1, true, false},
    {"stage1.feat1", 64, kStage1FeatChannels, 1, 1, true, false},
    {"stage1.feat2", 96, kStage1FeatChannels, 1, 1, true, false},
}};
inline constexpr int kStage1LevelChannels = kStage1CorrChannels + kStage1FeatChannels;  // [f^, c]
// Decoder: dec2 at stride 16 on [f^2, c2]; up x2; dec1 on [x, f^1, c1]; up; dec0 on
// [x, f^0, c0]; up; dec_s2; up; dec_s1; then the 1x1 mask head (sigmoid).
inline constexpr std::array<ConvSpec, 6> kStage1Decoder{{
    {"stage1.dec2", kStage1LevelChannels, 64, 3, 1, true, true},
    {"stage1.dec1", 64 + kStage1LevelChannels, 48, 3, 1, true, true},
    {"stage1.dec0", 48 + kStage1LevelChannels, 32, 3, 1, true, true},
    {"stage1.dec_s2", 32, 16, 3, 1, true, true},
    {"stage1.dec_s1", 16, 8, 3, 1, true, true},
    {"stage1.mask", 8, 1, 1, 1, false, false},  // logit; sigmoid at inference
}};

// Stage 1 on the pretrained extractor (the paper's F_FE): the same head, fed MobileNetV2's
// level taps (kMobileNetV2LevelBlock: 24 / 32 / 96 channels at strides 4 / 8 / 16) of the
// image and of the descriptor templates instead of a backbone copy; only the attended-
// feature convs' input widths differ. Weights "<kStage1PretrainedPrefix><entry name>.*".
inline constexpr const char* kStage1PretrainedPrefix = "pretrained.";
// Stage 2's trained head on the pretrained cells (nets/cell_head.hpp, osop-train stage2m):
// "<kCellHeadPrefix>{fc1,fc2,w1,w2}.{weight,bias}", 1x1 convs over one cell's channels.
inline constexpr const char* kCellHeadPrefix = "pretrained.cells.";
enum class Stage1Features { Scratch, Pretrained };
constexpr int stage1_level_dim(Stage1Features f, int k);
constexpr ConvSpec stage1_feat_spec(Stage1Features f, int k) {
  ConvSpec s = kStage1Feat[size_t(k)];
  s.in_c = stage1_level_dim(f, k);
  return s;
}

// ---- stage 2: template matching ----------------------------------------------------------
inline constexpr int kStage2Level = 1;  // stride 8: 8x8 cells on a 64x64 crop
inline constexpr int kStage2Dim = 16;   // D'
inline constexpr ConvSpec kStage2Proj{"stage2.proj", 64, kStage2Dim, 1, 1, false, false};
inline constexpr int kStage2Cells = kTemplateSize / 8;  // 8

// ---- stage 3: dense 2D-2D matching ---------------------------------------------------------
inline constexpr int kStage3Cells0 = kTemplateSize / 4;  // 16: level-0 grid of patch and template
inline constexpr int kStage3Cells1 = kTemplateSize / 8;  // 8
inline constexpr int kStage3Corr0 = kStage3Cells0 * kStage3Cells0;  // 256 channels
inline constexpr int kStage3Corr1 = kStage3Cells1 * kStage3Cells1;  // 64 channels
inline constexpr int kStage3Bins = kTemplateSize;  // u and v bins: one per template pixel
inline constexpr int kStage3OutSize = kTemplateSize / 2;  // predictions at stride 2: 32x32
inline constexpr ConvSpec kStage3Feat{"stage3.feat", 32, 32, 1, 1, true, false};
inline constexpr std::array<ConvSpec, 4> kStage3Head{{
    {"stage3.head0", kStage3Corr0 + kStage3Corr1 + 32, 96, 3, 1, true, true},  // 16x16
    {"stage3.head1", 96, 96, 3, 1, true, true},                                // 16x16, then up x2
    {"stage3.head2", 96, 64, 3, 1, true, true},                                // 32x32
    {"stage3.out", 64, 1 + 2 * kStage3Bins, 1, 1, false, false},  // mask logit, u bins, v bins
}};

// ---- MobileNetV2: the pretrained feature extractor (Sandler et al. 2018) ------------------
// The network of ../shared/data/pretrained (ImageNet classifiers; DeepLabv3's encoder), read
// from TFLite by nets/mobilenet_v2.hpp (weights dequantized, batch norm already folded in
// the file) and stored as "<kMobileNetV2Prefix>stem.weight", "...block<i>.expand.weight",
// ".dw.weight", ".project.weight" (+ ".bias"), in PyTorch layout (out x in x kh x kw).
// A block: 1x1 expand (ReLU6; absent when expand == 1), 3x3 depthwise (ReLU6), 1x1 project
// (linear), plus the input when stride 1 and the channels agree. Padding is TF "SAME"
// (the extra row / column at the bottom / right). Input: x = (rgb - 127.5) / 127.5.
struct InvertedResidualSpec {
  int expand, out_c, stride, dilation;
};
inline constexpr const char* kMobileNetV2Prefix = "mnv2.";
inline constexpr int kMobileNetV2StemChannels = 32;  // 3x3 stride-2 conv, ReLU6
inline constexpr float kMobileNetV2InputMean = 127.5f, kMobileNetV2InputScale = 1.0f / 127.5f;
// The ImageNet network (output stride 32).
inline constexpr std::array<InvertedResidualSpec, 17> kMobileNetV2Blocks{{
    {1, 16, 1, 1},                                              // 0      stride 2
    {6, 24, 2, 1}, {6, 24, 1, 1},                               // 1-2    stride 4
    {6, 32, 2, 1}, {6, 32, 1, 1}, {6, 32, 1, 1},                // 3-5    stride 8
    {6, 64, 2, 1}, {6, 64, 1, 1}, {6, 64, 1, 1}, {6, 64, 1, 1}, // 6-9    stride 16
    {6, 96, 1, 1}, {6, 96, 1, 1}, {6, 96, 1, 1},                // 10-12
    {6, 160, 2, 1}, {6, 160, 1, 1}, {6, 160, 1, 1},             // 13-15  stride 32
    {6, 320, 1, 1},                                             // 16
}};
// DeepLabv3's encoder: output stride 16. As TF-slim builds it, the block that would
// stride to 32 (13) runs at stride 1 and the blocks after it dilate by 2 instead.
inline constexpr std::array<InvertedResidualSpec, 17> kMobileNetV2DilatedBlocks{{
    {1, 16, 1, 1},
    {6, 24, 2, 1}, {6, 24, 1, 1},
    {6, 32, 2, 1}, {6, 32, 1, 1}, {6, 32, 1, 1},
    {6, 64, 2, 1}, {6, 64, 1, 1}, {6, 64, 1, 1}, {6, 64, 1, 1},
    {6, 96, 1, 1}, {6, 96, 1, 1}, {6, 96, 1, 1},
    {6, 160, 1, 1}, {6, 160, 1, 2}, {6, 160, 1, 2},
    {6, 320, 1, 2},
}};
// Which block's output is each of OSOP's levels (strides 4, 8, 16) — data, so a
// measurement can move them: the last block of each stride.
inline constexpr std::array<int, 3> kMobileNetV2LevelBlock{2, 5, 12};
inline constexpr std::array<int, 3> kMobileNetV2LevelDim{24, 32, 96};
inline constexpr std::array<int, 3> kMobileNetV2LevelStride{4, 8, 16};

constexpr int stage1_level_dim(Stage1Features f, int k) {
  return f == Stage1Features::Pretrained ? kMobileNetV2LevelDim[size_t(k)] : kLevelDim[size_t(k)];
}

}  // namespace osop::nets
