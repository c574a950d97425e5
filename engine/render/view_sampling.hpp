// Template viewpoints: points on a sphere around the object times in-plane rotations.
// `views` points: an icosphere when the count is one (12, 42, 162, 642, 2562, 10242, ...,
// 10 * 4^k + 2), else a Fibonacci sphere of exactly that many points. Each point v gives
// the camera direction (camera at v * distance looking at the object), the in-plane
// rotations spin the camera about its optical axis: 2562 views x 36 in-plane = 92,232.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "geometry/camera.hpp"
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
  // How each template is cropped. BoundingBox (the default) frames it the way the
  // estimator frames an image crop: a square of side max(w, h) / crop_fill about the
  // centre of the object's projected bounding box, so the object appears at the same scale
  // in templates and in run-time crops whatever its shape and view. Sphere frames every
  // view alike (the bounding sphere at `fill`), which disagrees with run-time crops by up
  // to the object's aspect ratio. Poses are exact either way: each template keeps its
  // own crop intrinsics.
  enum class Framing { Sphere = 0, BoundingBox = 1 } framing = Framing::BoundingBox;
  double crop_fill = 0.8;         // BoundingBox: the box's longer side over the crop's
};

// Templates on the view sphere times the in-plane rotations, cropped as `o.framing` says.
std::vector<TemplateView> template_views(const Mesh& mesh, const TemplateViewOptions& o);

// The crop camera that frames `points` (pixels of a camera) the estimator's way: a square
// of side max(w, h) / crop_fill about their bounding box's centre, `size` pixels wide.
Intrinsics bounding_box_crop(const Intrinsics& K, const std::vector<Eigen::Vector2d>& points, double crop_fill, int size);

// The template of any rotation R (model -> camera), framed as template_views frames the
// bank's: the camera on the bank's sphere looking at the box centre, cropped as `o.framing`
// says. Stage 2's view refinement renders views between the bank's (view_refinement.hpp).
// view and inplane are -1: the view is off the grid.
TemplateView template_view(const Mesh& mesh, const TemplateViewOptions& o, const Eigen::Matrix3d& R);

// The angle between neighbouring points of sphere_points(views), about sqrt(4 pi / views)
// radians (8.0 deg for 642 views, 4.0 for 2562), in degrees.
double view_spacing_deg(int views);

// The same template camera for any rotation (the trainer's templates, single views).
struct TemplateFrame {
  Eigen::Vector3d centre;  // bounding-box centre, model frame
  double distance = 0;     // camera to centre, mm
  Intrinsics camera;       // of the size x size crop
  Pose pose(const Eigen::Matrix3d& R) const { return {R, Eigen::Vector3d(0, 0, distance) - R * centre}; }
};
TemplateFrame template_frame(const Mesh& mesh, const TemplateViewOptions& o);

}  // namespace osop
