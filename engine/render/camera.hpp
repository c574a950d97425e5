// Pinhole camera and rigid pose, in BOP's conventions: K maps camera coordinates (mm,
// OpenCV frame: x right, y down, z forward) to pixels whose integer coordinates are pixel
// centres; a pose maps model coordinates to camera coordinates, x_c = R x_m + t.
#pragma once

#include <Eigen/Core>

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
};

struct Pose {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();  // mm
  Eigen::Vector3d apply(const Eigen::Vector3d& x) const { return R * x + t; }
};

}  // namespace osop
