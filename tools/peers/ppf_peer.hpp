// OpenCV's point-pair features (cv::ppf_match_3d, Drost et al. 2010 — the PPF rows of the
// paper's tables) as a one-shot peer of osop for RGB-D: the model's vertices with normals
// train a PPF3DDetector; the scene cloud comes from the depth map and K; the best pose
// clusters are refined by OpenCV's multi-scale ICP.
//
// Parameters (chosen on osop synth scenes, never on LM-O's real images): OpenCV's training
// time grows steeply with the model sampling (LM-O ape, 5,841 vertices: 0.2 s at 0.10,
// 1.8 s at 0.08, 6.9 s at 0.07, 73 s at 0.05 on this machine), so the model is sampled at
// 0.08 of its diameter; distance step 0.05, 30 angles; the scene on a 2-pixel grid of the
// depth map, sampled at 0.05 of the diameter, every 5th point a reference point
// (relativeSceneSampleStep 1/5).
// OpenCV 4.6 declares PPF3DDetector::read/write but does not implement them (no such
// symbols in libopencv_surface_matching), so the trained detector is kept per process, not
// on disk: training takes seconds per object (printed).
#pragma once

#include <opencv2/surface_matching.hpp>
#include <vector>

#include "io/bop_split.hpp"
#include "render/mesh.hpp"

namespace osop::peers {

struct PpfOptions {
  double model_sampling = 0.08, distance_step = 0.05, angles = 30;
  double scene_sample_step = 1.0 / 5.0, scene_distance = 0.05;
  int scene_stride = 2;      // depth pixels
  int icp_candidates = 5;    // best PPF poses refined by ICP
  int max_instances = 3;     // kept after suppressing near-duplicates
};

class PpfPeer {
 public:
  PpfPeer(const Mesh& mesh, int obj_id, const PpfOptions& o = {});
  std::vector<bop::Detection> estimate(const bop::SplitImage& img) const;
  double train_seconds = 0;

 private:
  const Mesh& mesh_;
  int obj_id_;
  PpfOptions o_;
  cv::Mat model_;  // N x 6 float: x y z nx ny nz (mm)
  mutable cv::ppf_match_3d::PPF3DDetector detector_;  // match() is not const in OpenCV
};

// A camera-frame cloud (N x 6 float, mm) of a depth map on a `stride` grid, normals towards
// the camera.
cv::Mat depth_cloud(const std::vector<float>& depth_mm, int width, int height, const Intrinsics& K, int stride);

}  // namespace osop::peers
