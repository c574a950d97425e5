// osop eval-stages: per-stage held-out metrics on a BOP split (see eval_stages.cpp).
#pragma once

#include <string>
#include <vector>

#include "estimate_commands.hpp"
#include "pipeline/estimator.hpp"

namespace osop::cli {

struct EvalStagesArgs {
  std::string dataset, split = "test", targets, weights, cache = "osop-cache";
  std::vector<int> objects;
  int views = ModelArgs{}.views, inplane = ModelArgs{}.inplane;  // the estimator's defaults
  int max_targets = 0;
  std::string framing = "bbox";  // of the templates: bbox (as the estimator crops) or sphere
  // The pretrained extractor for the stage-2 floor rows (untrained MobileNetV2 cells);
  // empty: ../shared/data/pretrained's ImageNet file when it is there.
  std::string pretrained;
  std::string stage1 = "auto";  // auto | pretrained | scratch (the estimator's --stage1)
  float mask_grow = 0.25f;      // the estimator's --mask-grow
  double stage1_scale = 0;      // the estimator's --stage1-scale (0: auto)
  double stage1_second_scale = pipeline::EstimatorOptions{}.stage1_second_scale;  // the estimator's --stage1-second-scale
  double stage1_third_scale = pipeline::EstimatorOptions{}.stage1_third_scale;  // the estimator's --stage1-third-scale
  double stage1_third_grows_from = pipeline::EstimatorOptions{}.stage1_third_grows_from;  // the estimator's --stage1-third-grows-from
  std::string stage1_fuse = "max";  // the estimator's --stage1-fuse
  bool cells_unmasked = false;  // the estimator's --cells-unmasked
  std::string cells_head = "none";     // the estimator's --cells-head
  std::string cells_weight = "auto";  // the estimator's --cells-weight (eval-stages is RGB: auto = template)
  std::vector<int> stage3_blocks = nets::PretrainedMatchOptions{}.blocks;  // the untrained stage 3's taps
  int stage3_radius = nets::PretrainedMatchOptions{}.radius;
  bool stage3_align_centred = false;  // PretrainedMatchOptions::align_centred
  bool stage3_no_align = false;  // the untrained stage 3 without its alignment (PretrainedMatchOptions::align)
  int stage3_local_radius = nets::PretrainedMatchOptions{}.local_radius;
  int cells_input = 64;  // crops resized to this side for the pretrained cells
  // Skip the stage-2 floor rows: each describes every template of every object again,
  // which at 23,112 templates costs more than the rest of the run.
  bool no_floors = false;
  // Stage 2's view refinement (the estimator's --refine-view): rounds, 0 off. On, the
  // estimator's own rows use it and the GT-crop rows are printed refined as well.
  int refine_view = 0;
  int reframe = pipeline::EstimatorOptions{}.reframe_rounds;  // the estimator's reframe rounds (its --reframe)
  // Stage 2's turned crops (the estimator's --query-rotations): the estimator's own rows and
  // the GT-crop rows use them. 0: auto, as the estimator (EstimatorOptions::query_rotations_for).
  int query_rotations = ModelArgs{}.query_rotations;
  // Onboard from the files `osop synth` rendered (models_info.json "source", e.g. textured
  // OBJs) instead of models/*.ply (geometry only for synth's output), in these units.
  bool from_source = false;
  std::string source_units = "mm";
};
int cmd_eval_stages(const EvalStagesArgs& a);

}  // namespace osop::cli
