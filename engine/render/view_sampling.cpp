#include "render/view_sampling.hpp"

#include <algorithm>

#include <Eigen/Geometry>
#include <cmath>
#include <map>
#include <stdexcept>

namespace osop {

std::vector<Eigen::Vector3d> icosphere(int subdivisions) {
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<Eigen::Vector3d> v = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0}, {0, -1, t}, {0, 1, t},
                                    {0, -1, -t}, {0, 1, -t}, {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  for (auto& p : v) p.normalize();
  std::vector<Eigen::Vector3i> f = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                                    {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
                                    {3, 8, 9},  {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  for (int s = 0; s < subdivisions; ++s) {
    std::map<std::pair<int, int>, int> mid;
    auto midpoint = [&](int a, int b) {
      const auto key = std::minmax(a, b);
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      v.push_back((v[a] + v[b]).normalized());
      return mid[key] = int(v.size()) - 1;
    };
    std::vector<Eigen::Vector3i> nf;
    for (const auto& tri : f) {
      const int a = midpoint(tri[0], tri[1]), b = midpoint(tri[1], tri[2]), c = midpoint(tri[2], tri[0]);
      nf.insert(nf.end(), {{tri[0], a, c}, {tri[1], b, a}, {tri[2], c, b}, {a, b, c}});
    }
    f = std::move(nf);
  }
  return v;
}

std::vector<Eigen::Vector3d> sphere_points(int count) {
  if (count < 1) throw std::invalid_argument("sphere_points: count must be positive");
  for (int s = 0; s <= 7; ++s)
    if (10 * (1 << (2 * s)) + 2 == count) return icosphere(s);
  // Fibonacci lattice: near-uniform for any count.
  std::vector<Eigen::Vector3d> out;
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < count; ++i) {
    const double z = count == 1 ? 1.0 : 1.0 - 2.0 * (i + 0.5) / count;
    const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
    out.emplace_back(r * std::cos(golden * i), r * std::sin(golden * i), z);
  }
  return out;
}

Eigen::Matrix3d look_at_rotation(const Eigen::Vector3d& dir, double inplane) {
  // Camera axes in model coordinates: z looks at the centre, x and y span the image plane.
  const Eigen::Vector3d z = -dir.normalized();
  Eigen::Vector3d up = std::abs(z.z()) < 0.99 ? Eigen::Vector3d(0, 0, 1) : Eigen::Vector3d(0, 1, 0);
  const Eigen::Vector3d x = up.cross(z).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d R;  // rows: camera axes -> maps model to camera
  R.row(0) = x.transpose();
  R.row(1) = y.transpose();
  R.row(2) = z.transpose();
  return Eigen::AngleAxisd(inplane, Eigen::Vector3d::UnitZ()).toRotationMatrix() * R;
}

TemplateFrame template_frame(const Mesh& mesh, const TemplateViewOptions& o) {
  if (o.views < 1 || o.inplane < 1 || o.size < 8 || !(o.distance_factor > 0.5) || !(o.fill > 0 && o.fill <= 1))
    throw std::invalid_argument("template views: need views >= 1, inplane >= 1, size >= 8, distance factor > 0.5, 0 < fill <= 1");
  TemplateFrame t;
  t.centre = ((mesh.bbox_min + mesh.bbox_max) * 0.5f).cast<double>();
  t.distance = o.distance_factor * mesh.diameter;
  // The smallest sphere about the centre that holds every vertex (its radius is between
  // diameter / 2 and diameter / sqrt(3)) subtends asin(r / dist): map it to fill * size / 2,
  // so the whole object lies in the crop from every view.
  double radius = 0;
  for (const auto& p : mesh.positions) radius = std::max(radius, (p.cast<double>() - t.centre).norm());
  const double half_angle = std::asin(std::min(0.999, radius / t.distance));
  const double f = o.fill * o.size / 2.0 / std::tan(half_angle);
  const double c = (o.size - 1) / 2.0;
  t.camera = {f, f, c, c};
  return t;
}

namespace {

// The convex hull of 2-D points (Andrew's monotone chain): the bounding box of any
// rotation of the points is the hull's.
std::vector<Eigen::Vector2d> convex_hull(std::vector<Eigen::Vector2d> p) {
  std::sort(p.begin(), p.end(), [](const auto& a, const auto& b) { return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y()); });
  if (p.size() < 3) return p;
  const auto cross = [](const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return (a - o).x() * (b - o).y() - (a - o).y() * (b - o).x();
  };
  std::vector<Eigen::Vector2d> h(2 * p.size());
  size_t k = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    while (k >= 2 && cross(h[k - 2], h[k - 1], p[i]) <= 0) --k;
    h[k++] = p[i];
  }
  for (size_t i = p.size() - 1, t = k + 1; i > 0; --i) {
    while (k >= t && cross(h[k - 2], h[k - 1], p[i - 1]) <= 0) --k;
    h[k++] = p[i - 1];
  }
  h.resize(k - 1);
  return h;
}

}  // namespace

Intrinsics bounding_box_crop(const Intrinsics& K, const std::vector<Eigen::Vector2d>& pts, double crop_fill, int size) {
  if (pts.empty() || !(crop_fill > 0 && crop_fill <= 1) || size < 1)
    throw std::invalid_argument("bounding_box_crop: need points, 0 < crop_fill <= 1 and a positive size");
  Eigen::Vector2d lo = pts.front(), hi = pts.front();
  for (const auto& q : pts) lo = lo.cwiseMin(q), hi = hi.cwiseMax(q);
  // As the estimator crops (pipeline/image_ops.hpp square_crop): the box centre maps to the
  // crop centre, one crop pixel spans side / size camera pixels.
  const double side = std::max({hi.x() - lo.x(), hi.y() - lo.y(), 1e-3}) / crop_fill;
  const double scale = size / side;
  const double x0 = (lo.x() + hi.x()) / 2.0 - side / 2.0 + 0.5, y0 = (lo.y() + hi.y()) / 2.0 - side / 2.0 + 0.5;
  return {K.fx * scale, K.fy * scale, (K.cx - x0 + 0.5) * scale - 0.5, (K.cy - y0 + 0.5) * scale - 0.5};
}

std::vector<TemplateView> template_views(const Mesh& mesh, const TemplateViewOptions& o) {
  const TemplateFrame frame = template_frame(mesh, o);
  if (o.framing == TemplateViewOptions::Framing::BoundingBox && !(o.crop_fill > 0 && o.crop_fill <= 1))
    throw std::invalid_argument("template views: crop_fill must lie in (0, 1]");
  const auto dirs = sphere_points(o.views);
  std::vector<TemplateView> out;
  out.reserve(size_t(o.views) * o.inplane);
  const double c = frame.camera.cx;  // principal point on both axes: the optical axis
  for (int v = 0; v < int(dirs.size()); ++v) {
    // An in-plane rotation spins the projection about the principal point, so one hull of
    // the view's projected vertices gives every in-plane template's bounding box.
    std::vector<Eigen::Vector2d> hull;
    if (o.framing == TemplateViewOptions::Framing::BoundingBox) {
      const Pose p0 = frame.pose(look_at_rotation(dirs[v], 0.0));
      std::vector<Eigen::Vector2d> proj;
      proj.reserve(mesh.positions.size());
      for (const auto& x : mesh.positions) proj.push_back(frame.camera.project(p0.apply(x.cast<double>())) - Eigen::Vector2d(c, c));
      hull = convex_hull(std::move(proj));
    }
    for (int k = 0; k < o.inplane; ++k) {
      const double a = 2.0 * M_PI * k / o.inplane;
      TemplateView t;
      t.pose = frame.pose(look_at_rotation(dirs[v], a));
      t.camera = frame.camera;
      if (!hull.empty()) {
        const Eigen::Matrix2d rot = Eigen::Rotation2Dd(a).toRotationMatrix();
        std::vector<Eigen::Vector2d> pts;
        pts.reserve(hull.size());
        for (const auto& h : hull) pts.push_back(rot * h + Eigen::Vector2d(c, c));
        t.camera = bounding_box_crop(frame.camera, pts, o.crop_fill, o.size);
      }
      t.view = v;
      t.inplane = k;
      out.push_back(t);
    }
  }
  return out;
}

TemplateView template_view(const Mesh& mesh, const TemplateViewOptions& o, const Eigen::Matrix3d& R) {
  const TemplateFrame frame = template_frame(mesh, o);
  TemplateView t;
  t.pose = frame.pose(R);
  t.camera = frame.camera;
  t.view = t.inplane = -1;
  if (o.framing == TemplateViewOptions::Framing::BoundingBox) {
    std::vector<Eigen::Vector2d> proj;
    proj.reserve(mesh.positions.size());
    for (const auto& x : mesh.positions) proj.push_back(frame.camera.project(t.pose.apply(x.cast<double>())));
    t.camera = bounding_box_crop(frame.camera, proj, o.crop_fill, o.size);
  }
  return t;
}

double view_spacing_deg(int views) { return std::sqrt(4.0 * M_PI / std::max(1, views)) * 180.0 / M_PI; }

}  // namespace osop
