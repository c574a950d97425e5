// Template-matching descriptors from the pretrained extractor alone (no training): a crop's
// MobileNetV2 features at one block (stride 8: block 5, 32 channels) average-pooled into
// cells x cells cells, every cell L2-normalised and scaled by 1 / cells, so that the dot
// product of two descriptors is the mean cosine of their cells (PRETRAINED.md measured
// this on real LM-O crops: 18.8 deg median best-template error with the background in).
// The baseline every trained stage 2 must beat, and a stage 2 that needs no training.
#pragma once

#include <memory>
#include <vector>

#include "io/image.hpp"
#include "nets/mobilenet_v2.hpp"
#include "nn/arena.hpp"

namespace osop::nets {

struct PretrainedCellsOptions {
  int block = 5;      // MobileNetV2 block whose output is described (arch.hpp kMobileNetV2LevelBlock)
  int input = 128;    // crops are resized to input x input before the network
  int cells = 8;      // per side
  int batch = 32;     // crops per dispatch
};

// Template-masked matching: a template's cells weighted by how much of each its own mask
// covers (w_c, the mean of the mask over the cell's block of the crop), scaled so that the
// dot product with an unweighted query descriptor is the w-weighted mean cosine of the
// cells, sum_c w_c cos(q_c, t_c) / sum_c w_c. The query's background then meets zero
// weight wherever the template has none, instead of the template's black, and the score
// stays one GEMM row. `mask` is size x size bytes, 255 on the object (a template's); a mask
// that covers nothing leaves the descriptor as it is.
std::vector<float> mask_cell_coverage(const uint8_t* mask, int size, int cells);
void weight_cells(float* descriptor, const std::vector<float>& coverage, int channels, int cells);

// The cache's store of descriptors (pipeline::load_object): every component as an int8
// with one scale per cell (max |v| of the cell / 127): 2,048 + 256 bytes a template
// against 4,096 as float16. A component is off by at most half a step, 1/254 of its
// cell's largest component; docs/results.md measured what it does to retrieval.
struct QuantizedCells {
  std::vector<float> q;      // integers in [-127, 127], in the descriptors' layout
  std::vector<float> scale;  // one per cell: value = q * scale
};
QuantizedCells quantize_cells(const std::vector<float>& descriptors, int channels);
std::vector<float> dequantize_cells(const QuantizedCells& q, int channels);

class PretrainedCells {
 public:
  PretrainedCells(vk::Context& ctx, vk::Scheduler& sched, const nn::WeightFile& mobilenet_v2, PretrainedCellsOptions o = {});
  int dim() const { return dim_; }
  int channels() const { return channels_; }
  const PretrainedCellsOptions& options() const { return o_; }
  const MobileNetV2& network() const { return net_; }  // also stage 1's extractor (pipeline::Networks)
  // One descriptor (dim() floats) per crop, in order; crops of any square size.
  std::vector<float> describe(const std::vector<Image8>& crops);

 private:
  vk::Scheduler& sched_;
  PretrainedCellsOptions o_;
  MobileNetV2 net_;
  nn::Arena arena_;
  int dim_ = 0, channels_ = 0;
};

}  // namespace osop::nets
