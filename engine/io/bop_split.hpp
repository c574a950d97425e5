// Running an estimator over a BOP split: the images that have targets, each loaded with its
// intrinsics (and depth), the estimates written as a BOP results CSV (+ COCO-style
// detections) after every image, and resuming after an interruption. `osop run-bop` and
// `osop-peers` (LINE-MOD, PPF) share it, so their outputs are alike and `osop eval` scores
// either.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "io/bop.hpp"
#include "io/image.hpp"

namespace osop::bop {

struct SplitImage {
  int scene_id = 0, im_id = 0;
  std::vector<int> obj_ids;  // the targets in this image
  Image8 rgb;
  std::vector<float> depth_mm;  // width * height (0 = missing); empty without depth
  Intrinsics K;
};

struct Detection {
  Estimate estimate;  // its time is filled in by run_split
  int bbox[4] = {-1, -1, -1, -1};  // x, y, w, h; w < 0: none
  // More of the estimate's figures for the detections file (stage 1's score, the
  // similarity, ...), so that a score can be studied without running again.
  std::vector<std::pair<std::string, double>> extra;
};

struct SplitRunOptions {
  std::string dataset, split = "test", targets;  // targets: default DATASET/test_targets_bop19.json
  std::string out;                               // results CSV; OUT.detections.json and OUT.done beside it
  std::vector<int> objects;                      // only these object ids (empty: all)
  bool depth = false;                            // load depth maps where the split has them
  int max_images = 0;                            // 0: all
  std::string name = "run-bop";                  // for the progress line
  // What the results depend on (the estimator's settings), stored beside the CSV as
  // OUT.settings: a resumed run with other settings (or other objects or targets) is
  // refused instead of mixing two configurations in one file.
  std::string settings;
};

// The models folder of a dataset: models/ if present, else models_eval/.
std::string models_dir(const std::string& dataset);
// DATASET/models.../obj_<id>.ply
std::string model_path(const std::string& dataset, int obj_id);
// The file `osop synth` rendered object <id> from (models_info.json "source": a textured
// OBJ, say, where models/*.ply holds geometry only); throws naming what is missing.
std::string source_model_path(const std::string& dataset, int obj_id);

// A 16-bit depth PNG as millimetres; throws naming the file if it is not w x h.
std::vector<float> load_depth_mm(const std::string& path, int w, int h, double scale);

// Calls `estimate` on every image with targets, in (scene, image) order, skipping those a
// previous run finished; the whole-image time goes on each row, as BOP wants.
void run_split(const SplitRunOptions& o, const std::function<std::vector<Detection>(const SplitImage&)>& estimate);

}  // namespace osop::bop
