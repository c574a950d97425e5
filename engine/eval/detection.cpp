#include "eval/detection.hpp"

#include <algorithm>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <tuple>

namespace osop::eval {

double box_iou(const Box& a, const Box& b) {
  const double ix0 = std::max(a[0], b[0]), iy0 = std::max(a[1], b[1]);
  const double ix1 = std::min(a[0] + a[2], b[0] + b[2]), iy1 = std::min(a[1] + a[3], b[1] + b[3]);
  const double w = ix1 - ix0, h = iy1 - iy0;
  if (w <= 0 || h <= 0) return 0.0;
  const double inter = w * h;
  return inter / (a[2] * a[3] + b[2] * b[3] - inter);
}

double mask_iou(const std::vector<uint8_t>& a, const std::vector<uint8_t>& b) {
  if (a.size() != b.size()) throw std::invalid_argument("mask_iou: masks differ in size");
  size_t inter = 0, uni = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    inter += a[i] && b[i];
    uni += a[i] || b[i];
  }
  return uni ? double(inter) / double(uni) : 0.0;
}

DetectionScores detection_scores(const std::vector<Detection>& dets, const std::vector<GtBox>& gt, double iou_th) {
  DetectionScores s;
  s.gt_count = int(gt.size());
  s.detection_count = int(dets.size());
  using Key = std::tuple<int, int, int>;
  std::map<Key, std::vector<size_t>> gt_of;
  for (size_t i = 0; i < gt.size(); ++i) gt_of[{gt[i].scene_id, gt[i].im_id, gt[i].obj_id}].push_back(i);
  std::vector<size_t> order(dets.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return dets[a].score > dets[b].score; });
  std::vector<bool> taken(gt.size(), false);
  int tp = 0, fp = 0;
  for (size_t k = 0; k < order.size(); ++k) {
    const Detection& d = dets[order[k]];
    int best = -1;
    double best_iou = iou_th;
    if (auto it = gt_of.find({d.scene_id, d.im_id, d.obj_id}); it != gt_of.end())
      for (size_t g : it->second) {
        if (taken[g]) continue;
        const double iou = box_iou(d.bbox, gt[g].bbox);
        if (iou >= best_iou) best = int(g), best_iou = iou;
      }
    if (best >= 0) taken[best] = true, ++tp; else ++fp;
    // The threshold sweep: only where the next detection scores lower (ties stay together).
    if (k + 1 < order.size() && dets[order[k + 1]].score == d.score) continue;
    const double p = double(tp) / double(tp + fp), r = gt.empty() ? 0.0 : double(tp) / double(gt.size());
    const double f1 = p + r > 0 ? 2 * p * r / (p + r) : 0.0;
    s.max_recall = std::max(s.max_recall, r);
    if (f1 > s.best_f1) s.best_f1 = f1, s.precision = p, s.recall = r, s.threshold = d.score;
  }
  return s;
}

std::vector<Detection> read_detections(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot open detections '" + path + "'");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error("detections '" + path + "' are not valid JSON: " + e.what());
  }
  std::vector<Detection> out;
  for (const auto& d : j) {
    try {
      Detection x;
      x.scene_id = d.at("scene_id"), x.im_id = d.at("image_id"), x.obj_id = d.at("category_id"), x.score = d.at("score");
      for (int i = 0; i < 4; ++i) x.bbox[i] = d.at("bbox").at(i);
      out.push_back(x);
    } catch (const nlohmann::json::exception& e) {
      throw std::runtime_error("detections '" + path + "': " + e.what());
    }
  }
  return out;
}

}  // namespace osop::eval
