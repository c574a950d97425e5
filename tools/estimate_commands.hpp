// The osop commands that run the estimator: estimate (one image), demo (a synthetic scene
// of the bundled demo object, with its pose error), run-bop (a BOP split -> results CSV).
#pragma once

#include <memory>

#include "pipeline/networks.hpp"
#include "vk/fwd.hpp"
#include <string>
#include <vector>

#include "io/bop_split.hpp"
#include "model_options.hpp"

namespace osop::cli {

struct EstimateArgs {
  ModelArgs m;
  std::string model, units = "mm", cache, rgb, depth, camera, K, out, vis;
  double depth_scale = 1.0;  // depth PNG units in mm
};
int cmd_estimate(const EstimateArgs& a);

// onboard: the estimator's cache of one object (what estimate --cache and run-bop read:
// a slim bank of poses and cameras, the stage-1 descriptor, the template cells).
struct OnboardObjectArgs {
  ModelArgs m;  // views, inplane and the networks' settings
  std::string model, units = "mm", cache;
  bool force = false;
};
int cmd_onboard_object(const OnboardObjectArgs& a);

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
  // The 2D detection written beside the CSV: stage 1's component box (Estimate::bbox, the
  // default) or the model projected at the pose (Estimate::pose_bbox; session 28).
  std::string detection_box = "stage1";
};
int cmd_run_bop(const RunBopArgs& a);

}  // namespace osop::cli
