#include "eval/pose_error.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>

#include "pose/kdtree.hpp"

namespace osop::eval {
namespace {

Points transform(const Points& pts, const Eigen::Matrix3d& R, const Eigen::Vector3d& t) {
  Points out(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) out[i] = R * pts[i] + t;
  return out;
}

// NaN-propagating max, as numpy's .max() (a NaN anywhere makes the result NaN).
double nan_max(double a, double b) { return std::isnan(a) || std::isnan(b) ? std::numeric_limits<double>::quiet_NaN() : std::max(a, b); }
// Python's min() over a list: keeps the first element unless a later one is smaller
// (comparisons with NaN are false).
double py_min(const std::vector<double>& v) {
  double m = v.front();
  for (size_t i = 1; i < v.size(); ++i)
    if (v[i] < m) m = v[i];
  return m;
}

}  // namespace

std::vector<bop::Symmetry> symmetry_transformations(const bop::ModelInfo& info, double max_step) {
  std::vector<bop::Symmetry> disc = {bop::Symmetry{}};
  disc.insert(disc.end(), info.discrete.begin(), info.discrete.end());
  std::vector<bop::Symmetry> cont;
  for (const auto& c : info.continuous) {
    const int steps = int(std::ceil(M_PI / max_step));
    const double step = 2.0 * M_PI / steps;
    for (int i = 0; i < steps; ++i) {
      bop::Symmetry s;
      s.R = Eigen::AngleAxisd(i * step, c.axis.normalized()).toRotationMatrix();
      s.t = -s.R * c.offset + c.offset;
      cont.push_back(s);
    }
  }
  if (cont.empty()) return disc;
  std::vector<bop::Symmetry> out;
  for (const auto& d : disc)
    for (const auto& c : cont) {
      bop::Symmetry s;
      s.R = c.R * d.R;
      s.t = c.R * d.t + c.t;
      out.push_back(s);
    }
  return out;
}

double add(const Pose& est, const Pose& gt, const Points& pts) {
  double sum = 0;
  for (const auto& x : pts) sum += ((est.R * x + est.t) - (gt.R * x + gt.t)).norm();
  return sum / double(pts.size());
}

double adi(const Pose& est, const Pose& gt, const Points& pts) {
  const Points pe = transform(pts, est.R, est.t), pg = transform(pts, gt.R, gt.t);
  for (const auto& p : pe)
    if (!p.allFinite()) return std::numeric_limits<double>::quiet_NaN();
  const pose::KdTree tree(pe);
  double sum = 0;
  for (const auto& q : pg) {
    double d2;
    tree.nearest(q, &d2);
    sum += std::sqrt(d2);
  }
  return sum / double(pg.size());
}

double mssd(const Pose& est, const Pose& gt, const Points& pts, const std::vector<bop::Symmetry>& syms) {
  const Points pe = transform(pts, est.R, est.t);
  std::vector<double> es;
  for (const auto& s : syms) {
    const Eigen::Matrix3d R = gt.R * s.R;
    const Eigen::Vector3d t = gt.R * s.t + gt.t;
    double m = 0;
    for (size_t i = 0; i < pts.size(); ++i) m = nan_max(m, (pe[i] - (R * pts[i] + t)).norm());
    es.push_back(m);
  }
  return py_min(es);
}

double mspd(const Pose& est, const Pose& gt, const Points& pts, const std::vector<bop::Symmetry>& syms,
            const Intrinsics& K) {
  // (K p) / z, in numpy's order of operations: z = 0 gives inf or NaN, never an exception.
  auto proj = [&](const Eigen::Vector3d& p) {
    return Eigen::Vector2d((K.fx * p.x() + K.cx * p.z()) / p.z(), (K.fy * p.y() + K.cy * p.z()) / p.z());
  };
  std::vector<Eigen::Vector2d> pe(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) pe[i] = proj(est.R * pts[i] + est.t);
  std::vector<double> es;
  for (const auto& s : syms) {
    const Eigen::Matrix3d R = gt.R * s.R;
    const Eigen::Vector3d t = gt.R * s.t + gt.t;
    double m = 0;
    for (size_t i = 0; i < pts.size(); ++i) m = nan_max(m, (pe[i] - proj(R * pts[i] + t)).norm());
    es.push_back(m);
  }
  return py_min(es);
}

}  // namespace osop::eval
