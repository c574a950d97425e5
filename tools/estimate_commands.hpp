// The osop commands that run the estimator: estimate (one image), demo (a synthetic scene
// of the bundled demo object, with its pose error), run-bop (a BOP split -> results CSV).
#pragma once

#include <memory>

#include "pipeline/networks.hpp"
#include "vk/fwd.hpp"
#include <string>
#include <vector>

#include "io/bop_split.hpp"

namespace osop::cli {

struct ModelArgs {
  std::string weights;            // default: OSOP_WEIGHTS, else the shipped assets/weights
  int views = 642, inplane = 12;  // stage-2 templates (the paper's 90K: 2562 x 36)
  int hypotheses = 1;
  bool icp = false;
  bool profile = false;  // per-layer stage-1 times
  std::string stage2 = "cells";    // cells (the pretrained extractor, untrained) | trained
  bool cells_unmasked = false;     // cells: keep the crop's background (no stage-1 mask)
  std::string cells_weight = "auto";  // cells: auto (template for RGB, none with depth) | none | template (ObjectOptions)
  std::string pretrained;          // default: OSOP_PRETRAINED, else assets/pretrained
  std::string stage1 = "auto";     // auto (pretrained where the weights have it) | pretrained | scratch
  float mask_grow = 0.25f;         // instance extent by hysteresis (EstimatorOptions::mask_grow_threshold)
  double stage1_scale = 0.5;       // stage-1 input size relative to the image (EstimatorOptions::stage1_scale)
  std::vector<double> crop_scales{1.0};  // stage-2 crop sizes tried (EstimatorOptions::crop_scales)
  std::string rgb_pose = "template";  // RGB pose from: matches (stage 3 + PnP) | template (stage 2's template pose in the crop)
  std::string rgb_verify = "inliers";  // RGB hypotheses ranked by: inliers | silhouette (inliers x the silhouette fit)
};

struct EstimateArgs {
  ModelArgs m;
  std::string model, units = "mm", cache, rgb, depth, camera, K, out, vis;
  double depth_scale = 1.0;  // depth PNG units in mm
};
int cmd_estimate(const EstimateArgs& a);

struct DemoArgs {
  ModelArgs m;
  std::string out = "osop-demo";
  unsigned seed = 7;
};
int cmd_demo(const DemoArgs& a);

struct RunBopArgs {
  ModelArgs m;
  bop::SplitRunOptions split;  // dataset, targets, output, objects, depth, image limit
  std::string cache;           // onboarding cache (default: the output's folder / osop-cache)
  // Onboard the files `osop synth` rendered (models_info.json "source", textures kept)
  // instead of models/*.ply, in these units.
  bool from_source = false;
  std::string source_units = "mm";
};
int cmd_run_bop(const RunBopArgs& a);

std::string default_weights();
// --cells-weight: template and none as said; auto weights for RGB only (ObjectOptions::cells_template_masked).
bool cells_template_masked(const std::string& cells_weight, bool with_depth);
// The pretrained extractor: OSOP_PRETRAINED, else assets/pretrained/mobilenet_v2_imagenet.safetensors.
std::string default_pretrained();
// The networks of these options (the pretrained extractor loaded when stage 2 needs it).
// --stage1's value as the Networks' choice (auto | pretrained | scratch).
pipeline::Networks::Stage1Choice stage1_choice(const std::string& s);
std::unique_ptr<pipeline::Networks> make_networks(vk::Context& ctx, vk::Scheduler& sched, const ModelArgs& m);

}  // namespace osop::cli
