// 2D detection scores as the OSOP paper reports them (tables 1 and 4): detections are
// greedily matched to ground-truth boxes in order of decreasing score (IoU >= 0.5, each
// box at most once); precision, recall and F1 are swept over the score threshold and
// reported at the threshold with the best F1, with the highest recall reached at any
// threshold beside them. Mask IoU is the mean IoU of matched detections' masks.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace osop::eval {

using Box = std::array<double, 4>;  // x, y, w, h with w = x_max - x_min (BOP's convention)

// misc.iou of the BOP toolkit.
double box_iou(const Box& a, const Box& b);
// IoU of two binary masks of the same size (0 when both are empty).
double mask_iou(const std::vector<uint8_t>& a, const std::vector<uint8_t>& b);

struct Detection {
  int scene_id = 0, im_id = 0, obj_id = 0;
  double score = 0;
  Box bbox{0, 0, 0, 0};
};
struct GtBox {
  int scene_id = 0, im_id = 0, obj_id = 0;
  Box bbox{0, 0, 0, 0};
};

struct DetectionScores {
  int gt_count = 0, detection_count = 0;
  double best_f1 = 0, precision = 0, recall = 0, threshold = 0;  // at the best-F1 threshold
  double max_recall = 0;
};

DetectionScores detection_scores(const std::vector<Detection>& detections, const std::vector<GtBox>& gt,
                                 double iou_threshold = 0.5);

// BOP/COCO 2D detection results: [{"scene_id", "image_id", "category_id", "score",
// "bbox": [x, y, w, h]}, ...].
std::vector<Detection> read_detections(const std::string& path);

}  // namespace osop::eval
