// The estimator's settings as the command line and the Python module name them, and the
// one mapping from them to the engine's Networks, ObjectOptions and EstimatorOptions.
// `osop estimate` and `osop.Estimator` both go through it, so the same settings give the
// same poses.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "pipeline/estimator.hpp"
#include "pipeline/networks.hpp"
#include "vk/fwd.hpp"

namespace osop::cli {

struct ModelArgs {
  std::string weights;            // default: OSOP_WEIGHTS, else the shipped assets/weights
  // Stage-2 templates: the paper's 2,562 views x 36 in-plane angles, stored as 2,562 x 6 and
  // answered with 6 turned crops (query_rotations auto): docs/results.md, sessions 21-22.
  int views = 2562, inplane = 6;
  int hypotheses = 0;  // 0: auto (EstimatorOptions::hypotheses_for: 5 for RGB with the aligned pose, else 1)
  bool icp = false;
  bool profile = false;  // per-layer stage-1 times
  std::string stage2 = "cells";    // cells (the pretrained extractor, untrained) | trained
  bool cells_unmasked = false;     // cells: keep the crop's background (no stage-1 mask)
  // Stage 1's descriptor grid (ObjectOptions::stage1_grid_box): auto (each template framed by
  // its bounding box for RGB, by the sphere with depth) | box | sphere.
  std::string stage1_grid = "auto";
  std::string cells_weight = "auto";  // cells: auto (template for RGB, none with depth) | none | template (ObjectOptions)
  std::string cells_head = "none";    // cells: none (untrained) | trained (the weights' cell head: ObjectOptions::cells_head)
  std::string pretrained;          // default: OSOP_PRETRAINED, else assets/pretrained
  std::string stage1 = "auto";     // auto (pretrained where the weights have it) | pretrained | scratch
  int max_instances = 3;           // stage-1 components tried per object, largest first (EstimatorOptions::max_instances)
  float mask_threshold = 0.5f;     // instance seeds: stage-1 pixels above this (EstimatorOptions::mask_threshold)
  float mask_grow = 0.25f;         // instance extent by hysteresis (EstimatorOptions::mask_grow_threshold)
  double stage1_scale = 0;         // stage-1 input size relative to the image, 0: auto (EstimatorOptions::stage1_scale)
  double stage1_second_scale = pipeline::EstimatorOptions{}.stage1_second_scale;  // a second stage-1 pass fused in, -1: auto, 0: none (EstimatorOptions::stage1_second_scale)
  double stage1_third_scale = pipeline::EstimatorOptions{}.stage1_third_scale;  // a third stage-1 pass, -1: auto, 0: none (EstimatorOptions::stage1_third_scale)
  double stage1_third_grows_from = pipeline::EstimatorOptions{}.stage1_third_grows_from;  // image px; 0: off (EstimatorOptions::stage1_third_grows_from)
  std::string stage1_fuse = "max";  // max | mean | grow (EstimatorOptions::Stage1Fuse)
  std::vector<double> crop_scales{1.0};  // stage-2 crop sizes tried (EstimatorOptions::crop_scales)
  std::string align = "final";  // the untrained matcher's alignment scores: plain cosines | centred (PretrainedMatchOptions::align_centred) | final (EstimatorOptions::rgb_final_centred)
  std::string stage3 = "trained";  // stage 3's matcher: trained (nets/stage3.hpp) | pretrained (nets/pretrained_matches.hpp)
  std::string rgb_pose = "aligned";  // RGB pose from: aligned (stage 2's template placed by the untrained matcher's alignment) | template (at the same pixels) | matches (stage 3 + PnP) | guided
  int cells_input = 128;  // cells: crop side fed to the pretrained network (nets::PretrainedCellsOptions::input)
  int query_rotations = 0;  // stage 2's turned crops per in-plane step of the bank, 0: auto (EstimatorOptions::query_rotations)
  int refine_view = 0;  // RGB template poses: rounds of stage 2's view refinement off the grid (EstimatorOptions::view_refine_rounds)
  int contour_refine = pipeline::EstimatorOptions{}.contour.levels;  // RGB: search radii of the final pose's refinement on the image, 0: off (EstimatorOptions::contour)
  int reframe = -1;     // rounds of cropping each instance again where its pose puts the model; -1 auto (EstimatorOptions::reframe_rounds)
  double colour_weight = 0;  // instance score x colour agreement^this (EstimatorOptions::colour_weight)
  double complete_window = pipeline::EstimatorOptions{}.complete_window;  // stage-1 components completed by colour within this x the box side, -1: auto, 0: off (EstimatorOptions::complete_window)
  double merge_gap = pipeline::EstimatorOptions{}.merge_gap;  // stage-1 fragments within this x the box side also solved as one instance, -1: auto (EstimatorOptions::merge_gap)
  double rgb_rank_exponent = pipeline::EstimatorOptions{}.rgb_rank_exponent;  // RGB: score / (1 + stage-1 rank)^this
  double rgb_distance_scale = pipeline::EstimatorOptions{}.rgb_distance_scale;  // RGB template poses: translation x this (the engine's default)
  std::string rgb_verify = "region";  // RGB hypotheses ranked by: inliers | silhouette (x the silhouette fit) | alignment (x the alignment's mean cosine) | edge (that x the outline's edge fit) | region (alignment, then the finished poses x their region fit)
};

// Throws std::invalid_argument naming the setting when one has a value outside its choices
// or range (the command line checks these too; the Python module relies on this), or when
// settings contradict each other for an input with or without depth (a third stage-1 pass
// where there is no second).
void check_model_args(const ModelArgs& m, bool with_depth = false);

// The shipped assets (weights/, pretrained/, demo/): the source tree's assets/ when it is
// there, else an installed copy's PREFIX/share/osop/assets beside PREFIX/bin/osop.
std::string assets_dir();
// The shipped network weights: OSOP_WEIGHTS, else assets/weights/osop.safetensors.
std::string default_weights();
// The pretrained extractor: OSOP_PRETRAINED, else assets/pretrained/mobilenet_v2_imagenet.safetensors.
std::string default_pretrained();
// --cells-weight: template and none as said; auto weights for RGB only (ObjectOptions::cells_template_masked).
bool cells_template_masked(const std::string& cells_weight, bool with_depth);
// --stage1's value as the Networks' choice (auto | pretrained | scratch).
pipeline::Networks::Stage1Choice stage1_choice(const std::string& s);
// The networks of these options (the pretrained extractor loaded when stage 1 or 2 needs it).
std::unique_ptr<pipeline::Networks> make_networks(vk::Context& ctx, vk::Scheduler& sched, const ModelArgs& m);
// The onboarding options of a model in `units` cached in `cache` ("": none), for RGB or RGB-D.
pipeline::ObjectOptions object_options(const ModelArgs& m, const std::string& units, const std::string& cache, bool with_depth);
pipeline::EstimatorOptions estimator_options(const ModelArgs& m);
// --stage1-fuse's value (max | mean | grow) as the estimator's choice.
pipeline::EstimatorOptions::Stage1Fuse stage1_fuse(const std::string& s);
// The cache folder `osop estimate` uses by default: MODEL's folder / STEM.osop.
std::string default_cache_dir(const std::string& model_path);

}  // namespace osop::cli
