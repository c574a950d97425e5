#include "peers/ppf_peer.hpp"

#include <Eigen/Geometry>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>

#include "pose/solvers.hpp"

namespace osop::peers {

cv::Mat depth_cloud(const std::vector<float>& depth, int w, int h, const Intrinsics& K, int stride) {
  // Subsample first (a coarser map), then osop's normals from the neighbouring samples.
  const int ws = w / stride, hs = h / stride;
  std::vector<float> d(size_t(ws) * hs);
  for (int y = 0; y < hs; ++y)
    for (int x = 0; x < ws; ++x) d[size_t(y) * ws + x] = depth[size_t(y * stride) * w + x * stride];
  const Intrinsics Ks{K.fx / stride, K.fy / stride, K.cx / stride, K.cy / stride};
  std::vector<Eigen::Vector3d> pts, nrm;
  pose::depth_to_cloud(d, ws, hs, Ks, &pts, &nrm);
  cv::Mat out(int(pts.size()), 6, CV_32F);
  for (int i = 0; i < out.rows; ++i)
    for (int c = 0; c < 3; ++c) out.at<float>(i, c) = float(pts[size_t(i)][c]), out.at<float>(i, 3 + c) = float(nrm[size_t(i)][c]);
  return out;
}

PpfPeer::PpfPeer(const Mesh& mesh, int obj_id, const PpfOptions& o)
    : mesh_(mesh), obj_id_(obj_id), o_(o), detector_(o.model_sampling, o.distance_step, o.angles) {
  if (mesh.normals.size() != mesh.positions.size())
    throw std::invalid_argument("PPF: object " + std::to_string(obj_id) + " has no vertex normals");
  model_ = cv::Mat(int(mesh.positions.size()), 6, CV_32F);
  for (int i = 0; i < model_.rows; ++i)
    for (int c = 0; c < 3; ++c)
      model_.at<float>(i, c) = mesh.positions[size_t(i)][c], model_.at<float>(i, 3 + c) = mesh.normals[size_t(i)][c];
  const auto t0 = std::chrono::steady_clock::now();
  detector_.trainModel(model_);
  train_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

std::vector<bop::Detection> PpfPeer::estimate(const bop::SplitImage& img) const {
  if (img.depth_mm.empty())
    throw std::invalid_argument("PPF needs depth: image " + std::to_string(img.im_id) + " of scene " + std::to_string(img.scene_id) +
                                " has no depth map (pass --depth, on a split with depth/)");
  const cv::Mat scene = depth_cloud(img.depth_mm, img.rgb.width, img.rgb.height, img.K, o_.scene_stride);
  std::vector<bop::Detection> out;
  if (scene.rows < 100) return out;
  std::vector<cv::ppf_match_3d::Pose3DPtr> results;
  const auto t0 = std::chrono::steady_clock::now();
  detector_.match(scene, results, o_.scene_sample_step, o_.scene_distance);
  if (std::getenv("OSOP_PEERS_VERBOSE"))
    std::printf("ppf: object %d, %d scene points, match %.2f s, %zu poses\n", obj_id_, scene.rows,
                std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), results.size());
  if (results.empty()) return out;
  results.resize(std::min(results.size(), size_t(o_.icp_candidates)));
  cv::ppf_match_3d::ICP icp(100, 0.005f, 2.5f, 8);
  icp.registerModelToScene(model_, scene, results);  // refines each pose in place
  std::vector<std::pair<double, Pose>> poses;
  for (const auto& r : results) {
    Pose p;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) p.R(i, j) = r->pose(i, j);
      p.t[i] = r->pose(i, 3);
    }
    poses.push_back({double(r->numVotes) / (1.0 + r->residual), p});
  }
  std::sort(poses.begin(), poses.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  const Eigen::Vector3d centre = ((mesh_.bbox_min + mesh_.bbox_max) * 0.5f).cast<double>();
  std::vector<Eigen::Vector3d> kept;
  for (const auto& [score, p] : poses) {
    if (int(out.size()) >= o_.max_instances) break;
    const Eigen::Vector3d c = p.apply(centre);
    if (std::any_of(kept.begin(), kept.end(), [&](const Eigen::Vector3d& k) { return (k - c).norm() < 0.5 * mesh_.diameter; })) continue;
    kept.push_back(c);
    bop::Detection d;
    d.estimate.obj_id = obj_id_, d.estimate.score = score, d.estimate.pose = p;
    // The detection box: the projected bounding-box corners.
    double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
    for (int k = 0; k < 8; ++k) {
      const Eigen::Vector3d m(k & 1 ? mesh_.bbox_max.x() : mesh_.bbox_min.x(), k & 2 ? mesh_.bbox_max.y() : mesh_.bbox_min.y(),
                              k & 4 ? mesh_.bbox_max.z() : mesh_.bbox_min.z());
      const Eigen::Vector3d q = p.apply(m);
      if (q.z() <= 0) continue;
      const double u = img.K.fx * q.x() / q.z() + img.K.cx, v = img.K.fy * q.y() / q.z() + img.K.cy;
      x0 = std::min(x0, u), y0 = std::min(y0, v), x1 = std::max(x1, u), y1 = std::max(y1, v);
    }
    if (x1 > x0) d.bbox[0] = int(x0), d.bbox[1] = int(y0), d.bbox[2] = int(x1 - x0), d.bbox[3] = int(y1 - y0);
    out.push_back(d);
  }
  return out;
}

}  // namespace osop::peers
