// Stage 2 off the bank's grid: the best template's viewpoint refined by a local search
// over views rendered on demand. The bank samples rotations every ~8 deg (642 views) and
// 10 deg in-plane (36); the rotation between two neighbours is only as good as that grid,
// and a denser bank costs its onboarding time for every template (issue 16). Here only
// the views near the winner are rendered: each round tries the rotation turned by +-step
// about the template camera's x and y axes (the viewpoint) and z axis (in-plane), moves to
// the best-scoring one if it beats the current view, and halves the steps. The score is
// the one the bank was ranked by: the query's cells against the view's pretrained cells
// (through the cell head and weighted by the view's own mask when the bank's are).
#pragma once

#include <vector>

#include "pipeline/object_model.hpp"

namespace osop::pipeline {

struct ViewRefineOptions {
  int rounds = 0;             // 0: off. Each round renders and describes six views
  double first_step = 0.5;    // of the bank's spacing (view_spacing_deg out of plane, 360 / inplane in-plane)
  // The in-plane spacing's divisions already searched by stage 2's turned crops
  // (EstimatorOptions::query_rotations_for): in-plane steps start at 360 / inplane / this.
  int inplane_divisions = 1;
};

struct RefinedView {
  TemplateView view;      // the refined view (view / inplane -1 once it left the grid)
  BankTemplate maps;      // its maps at the bank's size and framing
  double similarity = 0;  // its score against the query (float cells, not the bank's int8 ones)
  double start_similarity = 0;  // the starting view's, scored the same way
  int rendered = 0;       // views rendered and described
};

// `query`: the crop's cells as stage 2 compared them with the bank (Estimator::PatchMatch::query).
RefinedView refine_view(Networks& nets, const ObjectModel& obj, const std::vector<float>& query, const TemplateView& start,
                        const ViewRefineOptions& o);

// Each view's descriptor as the bank's are scored (the object's cell head and mask weighting).
std::vector<std::vector<float>> describe_views(Networks& nets, const ObjectModel& obj, const std::vector<BankTemplate>& maps);

}  // namespace osop::pipeline
