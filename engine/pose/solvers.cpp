#include "pose/solvers.hpp"

#include "pose/kdtree.hpp"

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <algorithm>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <random>

namespace osop::pose {
namespace {

// True when the points span less than a plane's worth: collinear or coincident.
bool degenerate_3d(const std::vector<Eigen::Vector3d>& p) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& x : p) c += x;
  c /= double(p.size());
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  for (const auto& x : p) S += (x - c) * (x - c).transpose();
  const Eigen::Vector3d ev = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(S).eigenvalues();  // ascending
  return !(ev[2] > 0) || ev[1] <= 1e-9 * ev[2];
}

}  // namespace

PoseResult solve_pnp_ransac(const std::vector<Eigen::Vector3d>& obj, const std::vector<Eigen::Vector2d>& img,
                            const Intrinsics& K, const PnpOptions& o) {
  PoseResult r;
  if (obj.size() != img.size()) {
    r.reason = "object and image point counts differ";
    return r;
  }
  if (obj.size() < 4) {
    r.reason = "fewer than 4 matches";
    return r;
  }
  if (degenerate_3d(obj)) {
    r.reason = "the 3D points are collinear or coincident";
    return r;
  }
  std::vector<cv::Point3d> op;
  std::vector<cv::Point2d> ip;
  for (size_t i = 0; i < obj.size(); ++i) {
    op.emplace_back(obj[i].x(), obj[i].y(), obj[i].z());
    ip.emplace_back(img[i].x(), img[i].y());
  }
  const cv::Matx33d Km(K.fx, 0, K.cx, 0, K.fy, K.cy, 0, 0, 1);
  cv::Mat rvec, tvec, inl;
  bool ok = false;
  try {
    ok = cv::solvePnPRansac(op, ip, Km, cv::noArray(), rvec, tvec, false, o.iterations, float(o.reprojection_px),
                            o.confidence, inl, cv::SOLVEPNP_EPNP);
  } catch (const cv::Exception& e) {
    r.reason = std::string("OpenCV: ") + e.what();
    return r;
  }
  if (!ok || inl.rows < 4) {
    r.reason = "RANSAC found no consensus of 4 or more matches";
    return r;
  }
  std::vector<cv::Point3d> op_in;
  std::vector<cv::Point2d> ip_in;
  for (int i = 0; i < inl.rows; ++i) {
    const int k = inl.at<int>(i);
    r.inliers.push_back(k);
    op_in.push_back(op[k]);
    ip_in.push_back(ip[k]);
  }
  cv::solvePnPRefineLM(op_in, ip_in, Km, cv::noArray(), rvec, tvec);
  cv::Mat Rm;
  cv::Rodrigues(rvec, Rm);
  cv::cv2eigen(Rm, r.pose.R);
  r.pose.t = Eigen::Vector3d(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2));
  if (!r.pose.R.allFinite() || !r.pose.t.allFinite() || r.pose.t.z() <= 0) {
    r.reason = "the solution is not finite or lies behind the camera";
    return r;
  }
  double ss = 0;
  for (int k : r.inliers) ss += (K.project(r.pose.apply(obj[k])) - img[k]).squaredNorm();
  r.rms = std::sqrt(ss / double(r.inliers.size()));
  r.score = double(r.inliers.size()) / double(obj.size());
  r.ok = true;
  return r;
}

PoseResult kabsch(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst) {
  PoseResult r;
  if (src.size() != dst.size() || src.size() < 3) {
    r.reason = src.size() != dst.size() ? "point counts differ" : "fewer than 3 matches";
    return r;
  }
  if (degenerate_3d(src) || degenerate_3d(dst)) {
    r.reason = "the points are collinear or coincident";
    return r;
  }
  Eigen::Vector3d cs = Eigen::Vector3d::Zero(), cd = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < src.size(); ++i) cs += src[i], cd += dst[i];
  cs /= double(src.size()), cd /= double(src.size());
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < src.size(); ++i) H += (src[i] - cs) * (dst[i] - cd).transpose();
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1 : 1;  // no reflections
  r.pose.R = svd.matrixV() * D * svd.matrixU().transpose();
  r.pose.t = cd - r.pose.R * cs;
  r.ok = true;
  return r;
}

PoseResult kabsch_ransac(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst,
                         const KabschOptions& o) {
  PoseResult best;
  if (src.size() != dst.size() || src.size() < 3) {
    best.reason = src.size() != dst.size() ? "point counts differ" : "fewer than 3 matches";
    return best;
  }
  if (degenerate_3d(src)) {
    best.reason = "the points are collinear or coincident";
    return best;
  }
  std::mt19937_64 rng(o.seed);
  std::uniform_int_distribution<size_t> pick(0, src.size() - 1);
  const double th2 = o.inlier_mm * o.inlier_mm;
  size_t best_count = 0;
  Pose best_pose;
  for (int it = 0; it < o.iterations; ++it) {
    const size_t a = pick(rng), b = pick(rng), c = pick(rng);
    if (a == b || b == c || a == c) continue;
    const PoseResult h = kabsch({src[a], src[b], src[c]}, {dst[a], dst[b], dst[c]});
    if (!h.ok) continue;
    size_t count = 0;
    for (size_t i = 0; i < src.size(); ++i) count += (h.pose.apply(src[i]) - dst[i]).squaredNorm() < th2;
    if (count > best_count) best_count = count, best_pose = h.pose;
  }
  if (best_count < 3) {
    best.reason = "RANSAC found no consensus of 3 or more matches";
    return best;
  }
  std::vector<Eigen::Vector3d> si, di;
  std::vector<int> idx;
  for (size_t i = 0; i < src.size(); ++i)
    if ((best_pose.apply(src[i]) - dst[i]).squaredNorm() < th2) si.push_back(src[i]), di.push_back(dst[i]), idx.push_back(int(i));
  PoseResult r = kabsch(si, di);
  if (!r.ok) {
    r.reason = "the inliers are degenerate: " + r.reason;
    return r;
  }
  r.inliers = idx;
  double ss = 0;
  for (size_t i = 0; i < si.size(); ++i) ss += (r.pose.apply(si[i]) - di[i]).squaredNorm();
  r.rms = std::sqrt(ss / double(si.size()));
  r.score = double(idx.size()) / double(src.size());
  return r;
}

PoseResult icp_point_to_plane(const std::vector<Eigen::Vector3d>& model, const Pose& initial,
                              const std::vector<Eigen::Vector3d>& obs, const std::vector<Eigen::Vector3d>& nrm,
                              const IcpOptions& o) {
  PoseResult r;
  if (obs.size() < 6 || nrm.size() != obs.size()) {
    r.reason = obs.size() < 6 ? "fewer than 6 observed points (no valid depth?)" : "normals do not match the points";
    return r;
  }
  if (model.size() < 6) {
    r.reason = "fewer than 6 model points";
    return r;
  }
  const KdTree tree(obs);
  Pose p = initial;
  const double max2 = o.max_distance_mm * o.max_distance_mm;
  for (int it = 0; it < o.iterations; ++it) {
    Eigen::Matrix<double, 6, 6> A = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> b = Eigen::Matrix<double, 6, 1>::Zero();
    int used = 0;
    for (const auto& m : model) {
      const Eigen::Vector3d x = p.apply(m);
      double d2;
      const size_t k = tree.nearest(x, &d2);
      if (d2 > max2) continue;
      const Eigen::Vector3d& n = nrm[k];
      // Linearised point-to-plane residual n . (x + w x x + dt - q).
      Eigen::Matrix<double, 6, 1> J;
      J << x.cross(n), n;
      const double res = n.dot(x - obs[k]);
      A += J * J.transpose();
      b -= J * res;
      ++used;
    }
    if (used < 6) {
      r.reason = "fewer than 6 model points within " + std::to_string(o.max_distance_mm) + " mm of the surface";
      return r;
    }
    const Eigen::Matrix<double, 6, 1> dx = A.ldlt().solve(b);
    if (!dx.allFinite()) {
      r.reason = "the ICP system is singular (a planar or degenerate surface)";
      return r;
    }
    const Eigen::Vector3d w = dx.head<3>();
    const Eigen::Matrix3d dR = w.norm() > 0 ? Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix()
                                            : Eigen::Matrix3d::Identity();
    p.R = dR * p.R;
    p.t = dR * p.t + dx.tail<3>();
    if (w.norm() * 100.0 + dx.tail<3>().norm() < o.converged_mm) break;
  }
  // Score: model points within the correspondence distance at the final pose.
  int on = 0;
  double ss = 0;
  for (const auto& m : model) {
    const Eigen::Vector3d x = p.apply(m);
    double d2;
    const size_t k = tree.nearest(x, &d2);
    if (d2 <= max2) ++on, ss += std::pow(nrm[k].dot(x - obs[k]), 2);
  }
  r.ok = true;
  r.pose = p;
  r.score = double(on) / double(model.size());
  r.rms = on ? std::sqrt(ss / on) : 0.0;
  return r;
}

void depth_to_cloud(const std::vector<float>& depth, int w, int h, const Intrinsics& K, std::vector<Eigen::Vector3d>* pts,
                    std::vector<Eigen::Vector3d>* nrm) {
  auto at = [&](int x, int y) {
    const double z = depth[size_t(y) * w + x];
    return K.unproject(x, y, z);
  };
  pts->clear();
  nrm->clear();
  for (int y = 1; y + 1 < h; ++y)
    for (int x = 1; x + 1 < w; ++x) {
      const size_t i = size_t(y) * w + x;
      if (!(depth[i] > 0) || !(depth[i + 1] > 0) || !(depth[i - 1] > 0) || !(depth[i + w] > 0) || !(depth[i - w] > 0)) continue;
      const Eigen::Vector3d n = (at(x + 1, y) - at(x - 1, y)).cross(at(x, y + 1) - at(x, y - 1));
      if (n.norm() == 0) continue;
      Eigen::Vector3d u = n.normalized();
      if (u.z() > 0) u = -u;  // towards the camera
      pts->push_back(at(x, y));
      nrm->push_back(u);
    }
}

}  // namespace osop::pose
