// stage2m: stage 2 on the pretrained cells (models.hpp CellHead), trained on box-framed pairs
// (data.hpp PairOptions::Framing::Box) so that a crop as stage 1 frames it ranks the bank's
// templates of its object the way run time does: every template of the object competes,
// the positives are those within kPositiveDeg of the crop's rotation.
#pragma once

#include <memory>
#include <random>
#include <string>
#include <vector>

#include "train/data.hpp"
#include "train/models.hpp"

namespace osop::train {

inline constexpr double kPositiveDeg = 15;  // a template this close counts as the right viewpoint
inline constexpr double kCellsTemperature = 0.05;

// The untrained cells of crops, computed by the engine itself (nets/pretrained_cells on
// lavapipe: the exact run-time values, ~4x libtorch's rate here): u8 or [0, 1] float
// B x 3 x 64 x 64 -> B x C x 8 x 8, each cell unit length.
class EngineCells {
 public:
  explicit EngineCells(const std::string& mobilenet_v2);
  ~EngineCells();
  torch::Tensor operator()(const torch::Tensor& rgb);

 private:
  struct State;
  std::unique_ptr<State> s_;
};

// The templates of a box-framed pair set through the frozen extractor (computed once: the
// templates are never augmented), grouped by object.
struct CellBank {
  torch::Tensor cells, coverage;               // N x C x 8 x 8 normalised, N x 1 x 8 x 8
  std::vector<std::vector<int64_t>> by_object;  // pair indices of each object's templates
};
// Loads `path` when it holds this set's bank, else computes and writes it.
CellBank cell_bank(EngineCells& net, const PairSet& p, int64_t objects, const std::string& path);

// The crops through the frozen extractor, once (~200 crops/s: augmenting anew each step
// would cost most of a run): each crop photometrically
// augmented (data.hpp photometric, with blur) with the background in, and again blacked out
// outside its visible mask dilated or eroded by up to 2 px (stage 1's masks are not exact).
struct QueryCells {
  torch::Tensor background, masked;  // N x C x 8 x 8 normalised
};
QueryCells query_cells(EngineCells& net, const PairSet& p, uint64_t seed, const std::string& path);

// One render block (32 crops of one object, each with the background in or masked at
// random, `masked_share` of them masked) against every template of that object.
torch::Tensor cells_loss(CellHeadImpl& head, const PairSet& p, const QueryCells& q, const CellBank& bank, int64_t block,
                         std::mt19937_64& rng, double masked_share);

// Held-out retrieval: each crop of the set against all templates of its object, the best
// template's rotation error, untrained cells against the head, background in and masked.
std::string evaluate_cells(EngineCells& net, CellHeadImpl& head, const PairSet& p, const CellBank& bank);

}  // namespace osop::train
