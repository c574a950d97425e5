// Pose from correspondences, and refinement:
//   solve_pnp_ransac  2D-3D matches (RGB): OpenCV's solvePnPRansac with EPnP minimal
//                     solutions, then Levenberg-Marquardt refinement on the inliers
//                     (solvePnPRefineLM) — EPnP is fast and stable on the noisy, outlier-rich
//                     dense matches of stage 3, LM polishes the consensus set.
//   kabsch_ransac     3D-3D matches (RGB-D): osop's own RANSAC over 3-point Kabsch fits,
//                     refit on the inliers.
//   icp_point_to_plane  refines a pose against an observed point cloud (kd-tree: nanoflann).
// Degenerate input (too few matches, collinear points, no valid depth) gives ok = false
// with a reason — never a garbage pose.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "geometry/camera.hpp"

namespace osop::pose {

struct PoseResult {
  bool ok = false;
  std::string reason;        // why there is no pose
  Pose pose;
  std::vector<int> inliers;  // indices into the matches
  double score = 0;          // inlier fraction (ICP: fraction of model points on the surface)
  double rms = 0;            // RMS residual of the inliers (px for PnP, mm for Kabsch and ICP)
};

struct PnpOptions {
  double reprojection_px = 4.0;
  int iterations = 1000;
  double confidence = 0.999;
};
PoseResult solve_pnp_ransac(const std::vector<Eigen::Vector3d>& object_points,
                            const std::vector<Eigen::Vector2d>& image_points, const Intrinsics& K,
                            const PnpOptions& options = {});

// Least-squares rigid transform dst ~ R src + t (Kabsch / Umeyama without scale).
PoseResult kabsch(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst);

struct KabschOptions {
  double inlier_mm = 10.0;
  int iterations = 1000;
  uint64_t seed = 1;
};
PoseResult kabsch_ransac(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst,
                         const KabschOptions& options = {});

struct IcpOptions {
  int iterations = 30;
  double max_distance_mm = 20.0;  // correspondences further apart are ignored
  double converged_mm = 1e-3;     // stop when the update moves points less than this
};
// Refines `initial` (model -> camera) so that the model points land on the observed
// surface (camera frame points with normals).
PoseResult icp_point_to_plane(const std::vector<Eigen::Vector3d>& model_points, const Pose& initial,
                              const std::vector<Eigen::Vector3d>& observed,
                              const std::vector<Eigen::Vector3d>& observed_normals, const IcpOptions& options = {});

// Camera-frame points and normals of a depth map (mm; 0 = missing), normals from the
// neighbouring pixels.
void depth_to_cloud(const std::vector<float>& depth, int width, int height, const Intrinsics& K,
                    std::vector<Eigen::Vector3d>* points, std::vector<Eigen::Vector3d>* normals);

}  // namespace osop::pose
