// Stage 2's trained head on the pretrained cells (osop-train stage2m; tools/train/models.hpp
// CellHead is its twin): per cell of nets/pretrained_cells, a residual MLP (C -> H -> C,
// ReLU) whose output is L2-normalised again, and for the query a per-cell weight (a
// sigmoid MLP, divided by its mean over the cells). Each is a function of one normalised
// cell, so the bank's cached cells are projected when an object is loaded and stage 2
// stays one GEMM row per template: the query's weights multiply its cells, the
// templates' coverage weights (nets::weight_cells) theirs. Trained so that a crop framed
// as stage 1 frames it, background in or masked, ranks the templates within 15 degrees of
// its viewpoint first (docs/networks.md).
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <vector>

#include "nn/safetensors.hpp"

namespace osop::nets {

class CellHead {
 public:
  // Whether `w` holds a head (kCellHeadPrefix).
  static bool present(const nn::WeightFile& w);
  // Reads the head for cells of `channels`; throws nn::WeightError naming a missing or
  // misshapen tensor.
  CellHead(const nn::WeightFile& w, int channels);
  int channels() const { return channels_; }
  // `count` descriptors of `cells` x `cells` cells in nets::PretrainedCells' layout (cell
  // major, each cell unit / cells), projected in place; the layout and scale are kept.
  void project(float* descriptors, size_t count, int cells) const;
  // The query: projected, then each cell multiplied by its weight (mean 1 over the cells).
  void project_query(float* descriptor, int cells) const;
  // The query weights of a projected-or-not descriptor's cells (before projection).
  std::vector<float> weights(const float* descriptor, int cells) const;

 private:
  int channels_ = 0;
  Eigen::MatrixXf fc1_, fc2_, w1_, w2_;  // out x in
  Eigen::VectorXf b1_, b2_, bw1_, bw2_;
};

}  // namespace osop::nets
