// OpenCV's LINE-MOD (cv::linemod, Hinterstoisser et al.) as a one-shot peer of osop:
// templates of colour gradients (and, with depth, surface normals) rendered by osop's
// rasterizer from the same viewpoints as osop's bank, at a few distances; the pose of a
// match is the template's rotation, corrected for the viewing ray through the matched
// position, at the template's distance (RGB) or at the depth the map shows there (RGB-D),
// then point-to-plane ICP when depth is present.
#pragma once

#include <memory>
#include <opencv2/rgbd/linemod.hpp>
#include <string>
#include <vector>

#include "io/bop_split.hpp"
#include "render/mesh.hpp"
#include "render/rasterizer.hpp"

namespace osop::peers {

struct LinemodOptions {
  bool depth = true;            // getDefaultLINEMOD (gradients + normals); false: getDefaultLINE
  int views = 162, inplane = 4;   // template rotations (osop's view sampling): x 3 distances = 1,944, osop's bank size
  std::vector<double> distances_mm{};  // template distances; empty: 3 spread over `distance_range`
  double distance_range[2] = {550, 1250};  // LM-O's object distances span about this
  float threshold = 80;         // LINE-MOD similarity (percent) a match must reach
  int max_instances = 3;        // matches kept per object after suppressing overlaps
  bool icp = true;              // with depth
};

struct LinemodTemplate {  // what a template id stands for
  Eigen::Matrix3d R;      // model -> template camera
  double distance = 0;    // of the bounding-box centre, mm
  double offset[2] = {0, 0};  // centre's pixel relative to the template bbox's top-left
  float depth_median = 0;     // median template depth at its depth features (mm)
};

class LinemodPeer {
 public:
  // Renders and adds the templates of `mesh` for a camera of focal length f (px), or loads
  // them from `cache` (a .yml.gz written by a previous run with the same options).
  LinemodPeer(Rasterizer& raster, const Mesh& mesh, int obj_id, double focal, const LinemodOptions& o, const std::string& cache = "");
  std::vector<bop::Detection> estimate(const bop::SplitImage& img) const;
  size_t templates() const { return templates_.size(); }
  double onboard_seconds = 0;

 private:
  std::vector<std::pair<int, int>> depth_features(int template_id) const;
  const Mesh& mesh_;
  int obj_id_;
  double focal_;
  LinemodOptions o_;
  cv::Ptr<cv::linemod::Detector> detector_;
  std::vector<LinemodTemplate> templates_;
  std::vector<Eigen::Vector3d> model_points_;  // for ICP
};

}  // namespace osop::peers
