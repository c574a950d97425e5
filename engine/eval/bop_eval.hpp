// BOP19 evaluation of pose estimates, reproducing the BOP toolkit (eval_bop19_pose.py with
// eval_calc_errors.py and eval_calc_scores.py): per target the inst_count best-scored
// estimates; errors against every GT instance of the object; valid GT by visib_gt_min
// (default -1: the inst_count most visible instances of each target); greedy matching in
// order of decreasing score with strict thresholds; recall pooled over the dataset;
// AR_metric = mean recall over its thresholds. MSSD thresholds 0.05..0.5 x diameter, MSPD
// 5..50 px x (image width / 640). ADD(-S)@0.1d uses ADD-S for symmetric objects.
// VSD needs the test depth images; without them it is skipped and says so.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "eval/detection.hpp"
#include "io/bop.hpp"

namespace osop {
class Rasterizer;
}

namespace osop::eval {

struct EvalOptions {
  std::string split = "test";
  std::string targets_file;   // default: DATASET/test_targets_bop19.json
  double visib_gt_min = -1;
  std::string detections_file;  // optional 2D detections (COCO-style JSON) to score too
};

struct MetricScores {
  std::string name;
  std::vector<double> thresholds;  // as compared (mm for MSSD, px for MSPD)
  std::vector<double> recalls;
  double ar = 0;
  std::map<int, double> ar_per_object;
};

struct EvalResult {
  int targets = 0;               // valid GT instances to find
  int estimates_considered = 0;  // estimates among the top inst_count of each target
  std::vector<MetricScores> metrics;  // MSSD, MSPD (VSD when depth exists)
  double ar = 0;                 // mean of the metrics' AR
  int add_correct = 0;           // ADD(-S) < 0.1 d matches
  std::map<int, std::pair<int, int>> add_per_object;  // obj -> (correct, targets)
  std::string vsd_note;          // why VSD was skipped, if it was
  double mean_time_s = -1;       // mean seconds per image from the results (-1: not given)
  bool has_detection = false;    // detections_file was given
  DetectionScores detection;     // against bbox_visib of the valid GT instances
};

// With a rasterizer and depth images for every target image, VSD is computed too
// (delta 15 mm, tau 0.05..0.5 x diameter, step cost, bop19 visibility) and AR is the mean of
// AR_VSD, AR_MSSD and AR_MSPD; otherwise AR is the mean of AR_MSSD and AR_MSPD.
EvalResult evaluate(const std::string& dataset_dir, const std::vector<bop::Estimate>& results,
                    const EvalOptions& options = {}, Rasterizer* raster = nullptr);

// VSD errors for the given taus (fractions of the diameter) from three depth maps (mm,
// 0 = missing), as pose_error.vsd in the BOP toolkit.
std::vector<double> vsd_errors(const std::vector<float>& depth_test, const std::vector<float>& depth_est,
                               const std::vector<float>& depth_gt, int width, int height, const Intrinsics& K,
                               double delta_mm, const std::vector<double>& taus, double diameter);

}  // namespace osop::eval
