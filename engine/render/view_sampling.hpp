// Template viewpoints: points on a sphere around the object times in-plane rotations.
// `views` points: an icosphere when the count is one (12, 42, 162, 642, 2562, 10242, ...,
// 10 * 4^k + 2), else a Fibonacci sphere of exactly that many points. Each point v gives
// the camera direction (camera at v * distance looking at the object), the in-plane
// rotations spin the camera about its optical axis: 2562 views x 36 in-plane = 92,232.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "render/camera.hpp"
#include "render/mesh.hpp"

namespace osop {

std::vector<Eigen::Vector3d> sphere_points(int count);
std::vector<Eigen::Vector3d> icosphere(int subdivisions);

// Rotation model -> camera for a camera on direction `dir` (unit, from the object centre)
// looking at the centre, spun by `inplane` radians about its optical axis.
Eigen::Matrix3d look_at_rotation(const Eigen::Vector3d& dir, double inplane);

struct TemplateView {
  Pose pose;           // model -> template camera
  Intrinsics camera;   // of the size x size crop
  int view = 0;        // index of the sphere point
  int inplane = 0;     // index of the in-plane rotation
};

struct TemplateViewOptions {
  int views = 2562;
  int inplane = 36;
  int size = 64;                  // crop side in pixels
  double distance_factor = 3.0;   // camera distance = factor x diameter
  double fill = 0.9;              // the enclosing sphere's projection spans this much of the crop
};

// Crops centred on the bounding-box centre, scale fixed per object: the sphere about that
// centre holding every vertex projects to `fill` of the crop whatever the view.
std::vector<TemplateView> template_views(const Mesh& mesh, const TemplateViewOptions& o);

// The same template camera for any rotation (the trainer's templates, single views).
struct TemplateFrame {
  Eigen::Vector3d centre;  // bounding-box centre, model frame
  double distance = 0;     // camera to centre, mm
  Intrinsics camera;       // of the size x size crop
  Pose pose(const Eigen::Matrix3d& R) const { return {R, Eigen::Vector3d(0, 0, distance) - R * centre}; }
};
TemplateFrame template_frame(const Mesh& mesh, const TemplateViewOptions& o);

}  // namespace osop
