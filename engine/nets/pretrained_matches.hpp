// Stage 3 from the pretrained extractor alone (no training): dense 2D-2D matches of a crop
// to its template by the cosine of their MobileNetV2 features in a local window.
//
// The crop and the template are framed alike (the bank's framing: the object's box / 0.8 of
// the side), so a crop pixel's match lies near the same place in the template; framing
// errors of stage 1 (side within ~20 %, centre within ~0.1 of the side: docs/results.md,
// session 15) and the template's rotation step bound how far. The features are the taps'
// outputs resampled to the 32 x 32 grid of the trained stage 3 (stride 2 of the 64-pixel
// patch), each level L2-normalised, so a score is the levels' mean cosine. First the
// alignment: the scale and shift of the template grid under which the crop's object cells
// meet the most similar template cells (align_grids); then per cell the template cell on
// the object whose features are closest within `local_radius` of its aligned position
// (without the alignment: within `radius` of the same position). Output as nets::Matches,
// so the estimator and eval-stages decode it as they decode the trained head's; the
// alignment itself places the template pose (pipeline::template_pose, RgbPose::Aligned).
#pragma once

#include <vector>

#include "io/image.hpp"
#include "nets/mobilenet_v2.hpp"
#include "nets/stage3.hpp"
#include "nn/arena.hpp"

namespace osop::nets {

struct PretrainedMatchOptions {
  std::vector<int> blocks{2, 5};  // MobileNetV2 blocks whose outputs are compared (2: stride 4, 24 ch; 5: stride 8, 32 ch)
  int input = 128;                // crop and template are resized to input x input before the network
  int radius = 6;                 // search window, in output-grid steps (2 template px): +-12 of 64 px, ~ +-19 % of the crop
  float min_cosine = 0.5f;        // a match below this mean cosine is dropped (mask 0)
  // Align first: the similarity (scale about the centre, then shift) of the template's grid
  // to the crop's under which the crop's object pixels meet the most similar template
  // pixels, summed over all of them; each pixel then searches only `local_radius` around
  // where the alignment puts it. Many pixels vote on four numbers, so a pixel alone can no
  // longer pick a look-alike far away; stage 1's framing error is mostly scale and shift.
  bool align = true;
  double align_scale = 0.3;  // log scale searched within +-this (0.74x to 1.35x)
  int align_scales = 13;     // steps over that range
  int align_shift = 8;       // grid steps of shift searched either way (+-16 of 64 px)
  // Each crop cell's cosines less their mean over the template's object cells, so that
  // landing anywhere on the template scores 0 and only a specific match scores above it: a
  // plain cosine is positive almost everywhere on the object, so the alignment would also
  // fit the mask into the template's silhouette (on real photos, whose features are less
  // like the renders', mostly that), shrinking the crop. The score that ranks hypotheses
  // stays the plain alignment's (GridAlignment::score): centring moves the placement only.
  bool align_centred = false;
  int local_radius = 1;  // chosen on held-out renders over 0 and 2 (docs/results.md, session 17)
};

// The matching on two G x G grids of unit feature vectors, given as the cosine of every
// query cell with every template cell (`cos`, G^2 x G^2, query-major: the device computes
// it with one GEMM; cosine_matrix is its host reference). Candidate template cells are
// those with t_on set.
std::vector<float> cosine_matrix(const std::vector<float>& q, const std::vector<float>& t, int cells, int dim);

// Per query cell: the best candidate within `radius` (Chebyshev) of its window centre and
// its cosine (-2 where none); sub-cell position by a parabola through the neighbours'
// cosines. centre: where each query cell's window is centred in the template grid (2
// floats a cell, x then y; empty: the cell itself).
struct GridMatch {
  std::vector<float> x, y;   // best template cell, sub-cell
  std::vector<float> score;  // its cosine
};
GridMatch match_grids(const std::vector<float>& cos, const std::vector<uint8_t>& t_on, int grid, int radius,
                      const std::vector<float>& centre = {});
// The alignment (see PretrainedMatchOptions::align): template position of query cell
// (x, y) = c + s (x - c, y - c) + (dx, dy), c the grid's centre, chosen to maximise the mean
// over query cells with q_on of the cosine to the template at that position (0 off the
// template's object or the grid): a coarse search at whole cells and the options' scale
// steps, then a finer one at a quarter of each, the cosine interpolated bilinearly.
struct GridAlignment {
  double scale = 1, dx = 0, dy = 0;
  double score = 0;  // the mean plain cosine over the query cells there; where centred scores placed it, the plain alignment's own score
};
// ranking_score false (a caller that only places): with centred scores, the plain search
// that GridAlignment::score needs is skipped and the score left at the centred objective's.
GridAlignment align_grids(const std::vector<float>& cos, const std::vector<uint8_t>& q_on, const std::vector<uint8_t>& t_on, int grid,
                          const PretrainedMatchOptions& o, bool ranking_score = true);

class PretrainedMatcher {
 public:
  PretrainedMatcher(vk::Context& ctx, vk::Scheduler& sched, const MobileNetV2& net, PretrainedMatchOptions o = {});
  const PretrainedMatchOptions& options() const { return o_; }
  // patch, templ: square RGB crops framed alike (any size; 64 in the estimator);
  // template_mask: templ's size squared, nonzero on the object; patch_mask: the patch's
  // size squared, >= 0.5 on the object (empty: all of it). Returns the 32 x 32 matches in
  // 64 x 64 template pixels; mask 1 where the patch is on the object and a match was found
  // above min_cosine. *alignment (optional) receives the alignment found; centred: this
  // call's alignment on centred cosines whatever the options say, for placing only (its
  // score is then not the ranking one: align_grids' ranking_score).
  Matches match(const Image8& patch, const Image8& templ, const std::vector<uint8_t>& template_mask,
                const std::vector<float>& patch_mask = {}, GridAlignment* alignment = nullptr, bool centred = false);
  // Each image's features resampled to the 32 x 32 output grid, per cell the levels
  // concatenated, each level unit / sqrt(levels): one G^2 x dim grid per image.
  std::vector<std::vector<float>> grids(const std::vector<Image8>& images, int* dim);
  // cosine_matrix(q, t) on the device (one GEMM).
  std::vector<float> cosines(const std::vector<float>& q, const std::vector<float>& t, int dim);

 private:
  vk::Context& ctx_;
  vk::Scheduler& sched_;
  const MobileNetV2& net_;
  PretrainedMatchOptions o_;
  nn::Arena arena_;
};

}  // namespace osop::nets
