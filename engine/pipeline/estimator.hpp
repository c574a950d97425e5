// The OSOP estimator: every instance of an onboarded object in one image.
//   stage 1  the image at half resolution (sides rounded to multiples of 16) -> mask;
//            instances = connected components above 0.5, largest first
//   stage 2  a square crop per instance (64 x 64, side = bbox / 0.8), its masked cell
//            descriptors against every template's (one GEMM), top-N templates after
//            suppressing those within `suppression_deg` of a better one
//   stage 3  per hypothesis, dense matches patch -> template pixel -> model point
//   stage 4  PnP + RANSAC (RGB) or Kabsch + RANSAC on the depth map (RGB-D)
//   verify   (hypotheses > 1) RGB: the most PnP inliers; RGB-D: the best depth fit of
//            the model rendered at the pose; optional point-to-plane ICP with depth from
//            the best `icp_hypotheses`, verified again after ICP.
//
//   Networks nets(ctx, sched, "assets/weights/osop.safetensors");
//   ObjectModel obj = load_object(nets, "model.ply", {...});
//   Estimator est(nets);
//   for (const Estimate& e : est.estimate(rgb, K, nullptr, obj)) use(e.pose, e.score);
#pragma once

#include <optional>
#include <vector>

#include "nets/stage3.hpp"
#include "pipeline/image_ops.hpp"
#include "pipeline/object_model.hpp"
#include "pose/solvers.hpp"

namespace osop::pipeline {

struct EstimatorOptions {
  double stage1_scale = 0.5;   // stage-1 input size relative to the image
  float mask_threshold = 0.5f;
  int min_instance_pixels = 12;  // at stage-1 resolution
  int max_instances = 3;
  double crop_fill = 0.8;      // instance bbox side / crop side (the bank's templates are framed alike)
  // Stage 2's descriptor: the pretrained extractor's cells, untrained (nets/pretrained_cells.hpp;
  // needs the Networks' pretrained extractor), or the trained projection of osop's own
  // backbone (nets/stage2.hpp). Cells by default: on held-out renders of training objects
  // (textured YCB) the cells' median best-template error was 72.6 deg against the trained
  // stage 2's 108.9 deg, and the end-to-end RGB-D case needs them (docs/results.md).
  enum class Stage2 { PretrainedCells, Trained } stage2 = Stage2::PretrainedCells;
  bool cells_masked = true;    // PretrainedCells: black out the crop outside the stage-1 mask
  int hypotheses = 1;          // templates tried in stages 3-4 (paper: 25 with verification)
  double suppression_deg = 15;
  bool icp = false;            // with depth only
  int icp_hypotheses = 5;      // ICP from the best this many verified hypotheses, then re-verify
  pose::PnpOptions pnp;        // reprojection threshold scaled with the crop (see .cpp)
  bool profile = false;        // per-layer GPU times of stage 1 (timestamp queries)
};

struct StageTimes {
  double stage1 = 0, stage2 = 0, stage3 = 0, stage4 = 0, total = 0;  // wall-clock seconds
  // GPU time of each stage's command buffers, from timestamp queries (ms); stage 4 runs
  // on the CPU (PnP, Kabsch, ICP) apart from the verification renders.
  double gpu_stage1_ms = 0, gpu_stage2_ms = 0, gpu_stage3_ms = 0;
};

struct Estimate {
  Pose pose;
  double score = 0;          // stage-1 instance score x fit (inlier share or depth fit)
  int template_index = -1;   // the matched template (stage 2, or the verified hypothesis)
  double similarity = 0;     // its stage-2 similarity
  int matches = 0, inliers = 0;
  int bbox[4] = {0, 0, 0, 0};  // x, y, w, h in the image (from the stage-1 mask)
  Crop crop;                 // the stage-2/3 crop
  std::vector<Eigen::Vector2d> points2d;  // the stage-3 matches (image pixels) ...
  std::vector<Eigen::Vector3d> points3d;  // ... and their model points (mm)
};

struct EstimateResult {
  std::vector<Estimate> estimates;  // best score first
  std::vector<float> mask;          // stage-1 probabilities at mask_width x mask_height
  int mask_width = 0, mask_height = 0;
  StageTimes times;
  std::vector<std::pair<std::string, double>> stage1_layers_ms;  // with options.profile
};

class Estimator {
 public:
  explicit Estimator(Networks& nets, EstimatorOptions options = {});
  // rgb: any size; K: its intrinsics; depth_mm: width*height (0 = missing) or null.
  EstimateResult estimate(const Image8& rgb, const Intrinsics& K, const std::vector<float>* depth_mm, const ObjectModel& obj);
  const EstimatorOptions& options() const { return o_; }

  // The stages on their own (the estimator chains them; eval-stages feeds them ground truth).
  // Stage 2: the 64 x 64 patch's features (valid until the next call) and its similarity
  // to every template of obj, over the cells that `mask` (64 x 64, [0, 1]) covers.
  struct PatchMatch {
    nets::Levels levels;
    std::vector<float> similarities;  // one per template
  };
  PatchMatch match_templates(const Image8& patch, const std::vector<float>& mask, const ObjectModel& obj, double* gpu_ms = nullptr);
  // Stage 3: dense matches of the patch (levels from match_templates) to template `index`.
  nets::Matches match_pixels(const nets::Levels& patch, const ObjectModel& obj, int index, double* gpu_ms = nullptr);

 private:
  Networks& n_;
  EstimatorOptions o_;
};

// Checks intrinsics against an image of w x h: positive focal lengths and a principal
// point inside the image; throws std::invalid_argument saying what is wrong.
void check_intrinsics(const Intrinsics& K, int w, int h);

}  // namespace osop::pipeline
