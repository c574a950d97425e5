// Reading BOP datasets and reading/writing BOP results files, in the formats of the BOP
// toolkit (docs: bop_toolkit's dataset format). Errors name the file and the problem.
#pragma once

#include <array>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "geometry/camera.hpp"

namespace osop::bop {

class BopError : public std::runtime_error {
 public:
  explicit BopError(const std::string& what) : std::runtime_error(what) {}
};

// BOP's zero-padded ids in file and folder names: 5 -> "000005".
std::string id6(int id);

struct Symmetry {  // x -> R x + t (model frame, mm)
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
};
struct ContinuousSymmetry {
  Eigen::Vector3d axis, offset;
};

struct ModelInfo {
  double diameter = 0;
  Eigen::Vector3d min{0, 0, 0}, size{0, 0, 0};
  std::vector<Symmetry> discrete;
  std::vector<ContinuousSymmetry> continuous;
  bool symmetric() const { return !discrete.empty() || !continuous.empty(); }
};
std::map<int, ModelInfo> load_models_info(const std::string& path);

// camera.json at a dataset's root: the nominal intrinsics, image size and depth scale.
struct DatasetCamera {
  Intrinsics K;
  int width = 0, height = 0;
  double depth_scale = 1.0;
};
DatasetCamera load_camera(const std::string& path);

struct GtPose {
  int obj_id = 0;
  Pose pose;
};
// A box of whole pixels (x, y, and the pixel columns and rows it spans, as Estimate::bbox and
// OpenCV's boundingRect give it) in BOP's convention for bbox_visib and bbox_obj: [x_min,
// y_min, x_max - x_min, y_max - y_min] (the BOP toolkit's calc_2d_bbox; docs/BOP_EVAL.md), so
// that a detection of exactly an object's visible pixels has its ground-truth box. A box
// with a negative side (none) is returned as it is.
std::array<int, 4> bop_box(const int* pixel_box);

struct GtInfo {
  double visib_fract = 0;
  int bbox_obj[4] = {-1, -1, -1, -1}, bbox_visib[4] = {-1, -1, -1, -1};
  int px_count_all = 0, px_count_visib = 0;
};
struct ImageCamera {
  Intrinsics K;
  double depth_scale = 1.0;
};

// One scene folder: per image id.
struct Scene {
  int scene_id = 0;
  std::map<int, std::vector<GtPose>> gt;
  std::map<int, std::vector<GtInfo>> gt_info;  // empty when scene_gt_info.json is absent
  std::map<int, ImageCamera> camera;
};
Scene load_scene(const std::string& scene_dir, int scene_id);

struct Target {
  int scene_id = 0, im_id = 0, obj_id = 0, inst_count = 0;
};
std::vector<Target> load_targets(const std::string& path);  // test_targets_bop19.json

struct Estimate {
  int scene_id = 0, im_id = 0, obj_id = 0;
  double score = 0;
  Pose pose;
  double time = -1;  // seconds for the whole image, or -1
};
// BOP results CSV: scene_id,im_id,obj_id,score,R,t,time (R row-major, 9 values; t in mm).
std::vector<Estimate> read_results(const std::string& path);
void write_results(const std::string& path, const std::vector<Estimate>& estimates);

}  // namespace osop::bop
