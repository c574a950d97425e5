// Pinhole camera and rigid pose, in BOP's conventions: K maps camera coordinates (mm,
// OpenCV frame: x right, y down, z forward) to pixels whose integer coordinates are pixel
// centres; a pose maps model coordinates to camera coordinates, x_c = R x_m + t.
// The geometry every module shares (io, render, pose, eval, pipeline), so none of them
// imports another for it.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>

namespace osop {

struct Intrinsics {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  Eigen::Matrix3d K() const {
    Eigen::Matrix3d k;
    k << fx, 0, cx, 0, fy, cy, 0, 0, 1;
    return k;
  }
  Eigen::Vector2d project(const Eigen::Vector3d& p) const {
    return {fx * p.x() / p.z() + cx, fy * p.y() / p.z() + cy};
  }
  // The camera point at depth z (mm) seen at pixel (x, y): project's inverse.
  Eigen::Vector3d unproject(double x, double y, double z) const { return {(x - cx) * z / fx, (y - cy) * z / fy, z}; }
};

struct Pose {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();  // mm
  Eigen::Vector3d apply(const Eigen::Vector3d& x) const { return R * x + t; }
};

// The angle of the rotation between a and b (a^T b), in degrees, in [0, 180].
inline double rotation_angle_deg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const double c = std::clamp(((a.transpose() * b).trace() - 1) / 2, -1.0, 1.0);
  return std::acos(c) * 180 / M_PI;
}

}  // namespace osop
