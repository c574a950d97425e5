#include "peers/linemod_peer.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <opencv2/core/eigen.hpp>
#include <random>
#include <sstream>
#include <stdexcept>

#include "pose/solvers.hpp"
#include "render/view_sampling.hpp"

namespace osop::peers {

namespace fs = std::filesystem;
namespace {

constexpr const char* kCacheFormat = "osop-linemod-v1";

std::string class_name(int obj_id) { return "obj_" + bop::id6(obj_id); }

// The rotation taking the optical axis to the ray through pixel (u, v): an object seen
// off-centre is the template's view turned by it.
Eigen::Matrix3d ray_rotation(const Intrinsics& K, double u, double v) {
  const Eigen::Vector3d ray = Eigen::Vector3d((u - K.cx) / K.fx, (v - K.cy) / K.fy, 1.0).normalized();
  return Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), ray).toRotationMatrix();
}

float median_of(std::vector<float> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + long(v.size() / 2), v.end());
  return v[v.size() / 2];
}

}  // namespace

LinemodPeer::LinemodPeer(Rasterizer& raster, const Mesh& mesh, int obj_id, double focal, const LinemodOptions& o,
                         const std::string& cache)
    : mesh_(mesh), obj_id_(obj_id), focal_(focal), o_(o) {
  const auto t0 = std::chrono::steady_clock::now();
  detector_ = o.depth ? cv::linemod::getDefaultLINEMOD() : cv::linemod::getDefaultLINE();
  std::vector<double> dist = o.distances_mm;
  if (dist.empty())
    for (int i = 0; i < 3; ++i) dist.push_back(o.distance_range[0] + (o.distance_range[1] - o.distance_range[0]) * i / 2.0);
  const std::string cls = class_name(obj_id);
  // Options that change the templates key the cache.
  std::ostringstream ks;
  ks << kCacheFormat << (o.depth ? " rgbd" : " rgb") << " views " << o.views << " inplane " << o.inplane << " f " << focal
     << " model " << mesh.positions.size() << " diameter " << mesh.diameter << " distances";
  for (double d : dist) ks << " " << d;
  const std::string key = ks.str();
  bool loaded = false;
  if (!cache.empty() && fs::exists(cache)) {
    cv::FileStorage fs_in(cache, cv::FileStorage::READ);
    if (fs_in.isOpened() && std::string(fs_in["osop_key"]) == key) {
      detector_->readClass(fs_in.root());
      cv::Mat t;
      fs_in["osop_templates"] >> t;
      for (int i = 0; i < t.rows; ++i) {
        LinemodTemplate lt;
        for (int k = 0; k < 9; ++k) lt.R(k / 3, k % 3) = t.at<double>(i, k);
        lt.distance = t.at<double>(i, 9), lt.offset[0] = t.at<double>(i, 10), lt.offset[1] = t.at<double>(i, 11);
        lt.depth_median = float(t.at<double>(i, 12));
        templates_.push_back(lt);
      }
      loaded = int(templates_.size()) == detector_->numTemplates(cls);
      if (!loaded) templates_.clear(), detector_ = o.depth ? cv::linemod::getDefaultLINEMOD() : cv::linemod::getDefaultLINE();
    }
  }
  if (!loaded) {
    TemplateViewOptions vo;
    vo.views = o.views, vo.inplane = o.inplane;
    const auto views = template_views(mesh, vo);
    const Eigen::Vector3d centre = ((mesh.bbox_min + mesh.bbox_max) * 0.5f).cast<double>();
    const int mesh_id = raster.add_mesh(mesh);
    // The template image holds the object at the nearest distance, with a margin; the
    // side is a multiple of 16 (LINE-MOD's pyramid wants even sizes).
    const int side = (int(std::ceil(1.15 * focal * mesh.diameter / dist.front())) + 15) / 16 * 16;
    const Intrinsics K{focal, focal, side / 2.0, side / 2.0};
    const size_t batch = 48;
    std::vector<std::pair<const TemplateView*, double>> all;
    for (double d : dist)
      for (const auto& v : views) all.push_back({&v, d});
    for (size_t b0 = 0; b0 < all.size(); b0 += batch) {
      RenderBatch rb;
      rb.width = rb.height = side;
      rb.instances = {{mesh_id, {}}};
      const size_t n = std::min(batch, all.size() - b0);
      for (size_t i = 0; i < n; ++i) {
        const auto& [v, d] = all[b0 + i];
        rb.cameras.push_back(K);
        rb.instances[0].poses.push_back({v->pose.R, Eigen::Vector3d(0, 0, d) - v->pose.R * centre});
      }
      const RenderOutput out = raster.render(rb);
      for (size_t i = 0; i < n; ++i) {
        cv::Mat color(side, side, CV_8UC3), depth(side, side, CV_16U), mask(side, side, CV_8U);
        for (int y = 0; y < side; ++y)
          for (int x = 0; x < side; ++x) {
            const size_t p = out.index(int(i), x, y);
            const bool on = out.instance[p] != 0;
            for (int c = 0; c < 3; ++c) color.at<cv::Vec3b>(y, x)[2 - c] = on ? out.rgba[p * 4 + c] : 0;  // BGR
            depth.at<uint16_t>(y, x) = on ? uint16_t(std::lround(out.depth[p])) : 0;
            mask.at<uint8_t>(y, x) = on ? 255 : 0;
          }
        std::vector<cv::Mat> sources{color};
        if (o.depth) sources.push_back(depth);
        cv::Rect bb;
        const int id = detector_->addTemplate(sources, cls, mask, &bb);
        if (id < 0) continue;  // too few features
        LinemodTemplate lt;
        lt.R = all[b0 + i].first->pose.R, lt.distance = all[b0 + i].second;
        lt.offset[0] = K.cx - bb.x, lt.offset[1] = K.cy - bb.y;
        if (o.depth) {  // the depth at the template's own depth features (see depth_features)
          std::vector<float> z;
          for (const auto& [fx, fy] : depth_features(id))
            if (depth.at<uint16_t>(bb.y + fy, bb.x + fx) > 0) z.push_back(depth.at<uint16_t>(bb.y + fy, bb.x + fx));
          lt.depth_median = median_of(z);
        }
        templates_.push_back(lt);
      }
    }
    if (templates_.empty()) throw std::runtime_error("LINE-MOD: no template of object " + std::to_string(obj_id) + " has enough features");
    if (!cache.empty()) {
      if (!fs::path(cache).parent_path().empty()) fs::create_directories(fs::path(cache).parent_path());
      const std::string tmp = cache + ".tmp.yml.gz";
      {
        cv::FileStorage fs_out(tmp, cv::FileStorage::WRITE);
        detector_->writeClass(cls, fs_out);
        cv::Mat t(int(templates_.size()), 13, CV_64F);
        for (int i = 0; i < t.rows; ++i) {
          const auto& lt = templates_[size_t(i)];
          for (int k = 0; k < 9; ++k) t.at<double>(i, k) = lt.R(k / 3, k % 3);
          t.at<double>(i, 9) = lt.distance, t.at<double>(i, 10) = lt.offset[0], t.at<double>(i, 11) = lt.offset[1];
          t.at<double>(i, 12) = lt.depth_median;
        }
        fs_out << "osop_templates" << t << "osop_key" << key;
      }
      fs::rename(tmp, cache);
    }
  }
  // ICP model points: up to 3,000 vertices.
  std::mt19937_64 rng(1);
  for (const auto& p : mesh.positions) model_points_.push_back(p.cast<double>());
  if (model_points_.size() > 3000) {
    std::shuffle(model_points_.begin(), model_points_.end(), rng);
    model_points_.resize(3000);
  }
  onboard_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

std::vector<std::pair<int, int>> LinemodPeer::depth_features(int template_id) const {
  // Templates per id: pyramid level major, modality minor; the depth-normal modality's
  // level-0 features lie inside the silhouette (the gradient ones mostly on it, where the
  // depth is the background's), at offsets from the template box's top-left.
  const auto& tp = detector_->getTemplates(class_name(obj_id_), template_id);
  std::vector<std::pair<int, int>> out;
  if (tp.size() < 2) return out;
  for (const auto& f : tp[1].features) out.push_back({f.x, f.y});
  return out;
}

std::vector<bop::Detection> LinemodPeer::estimate(const bop::SplitImage& img) const {
  const int W = img.rgb.width, H = img.rgb.height;
  const bool use_depth = o_.depth && !img.depth_mm.empty();
  if (o_.depth && img.depth_mm.empty())
    throw std::invalid_argument("LINE-MOD with depth: image " + std::to_string(img.im_id) + " of scene " + std::to_string(img.scene_id) +
                                " has no depth map (run without --depth for colour gradients only)");
  // LINE-MOD's pyramid wants sides divisible by 2^(levels - 1) x T: pad to multiples of 16.
  const int Wp = (W + 15) / 16 * 16, Hp = (H + 15) / 16 * 16;
  cv::Mat color = cv::Mat::zeros(Hp, Wp, CV_8UC3), depth = cv::Mat::zeros(Hp, Wp, CV_16U);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const uint8_t* p = img.rgb.at(x, y);
      color.at<cv::Vec3b>(y, x) = cv::Vec3b(p[2], p[1], p[0]);
      if (use_depth) depth.at<uint16_t>(y, x) = uint16_t(std::clamp(std::lround(img.depth_mm[size_t(y) * W + x]), 0L, 65535L));
    }
  std::vector<cv::Mat> sources{color};
  if (o_.depth) sources.push_back(depth);
  std::vector<cv::linemod::Match> matches;
  detector_->match(sources, o_.threshold, matches, {class_name(obj_id_)});
  // Keep the best match per neighbourhood (matches come sorted by similarity).
  std::vector<bop::Detection> out;
  std::vector<Eigen::Vector2d> kept;
  std::vector<Eigen::Vector3d> cloud, normals;
  if (use_depth && o_.icp) pose::depth_to_cloud(img.depth_mm, W, H, img.K, &cloud, &normals);
  for (const auto& m : matches) {
    if (int(out.size()) >= o_.max_instances) break;
    const LinemodTemplate& t = templates_[size_t(m.template_id)];
    const Eigen::Vector2d c(m.x + t.offset[0], m.y + t.offset[1]);
    const double r_px = 0.5 * focal_ * mesh_.diameter / t.distance;
    if (std::any_of(kept.begin(), kept.end(), [&](const Eigen::Vector2d& k) { return (k - c).norm() < r_px; })) continue;
    kept.push_back(c);
    // Depth of the centre: the template's distance, or the depth map's median under the
    // template's mask shifted by the template's own centre-to-surface offset.
    double z = t.distance * img.K.fx / focal_;  // same pixel size at this image's focal length
    if (use_depth) {
      std::vector<float> zs;
      for (const auto& [fx, fy] : depth_features(m.template_id)) {
        const int x = m.x + fx, y = m.y + fy;
        if (x >= 0 && y >= 0 && x < W && y < H && img.depth_mm[size_t(y) * W + x] > 0) zs.push_back(img.depth_mm[size_t(y) * W + x]);
      }
      if (zs.size() >= 8) z = median_of(zs) + (t.distance - t.depth_median);
    }
    Pose p;
    p.R = ray_rotation(img.K, c.x(), c.y()) * t.R;
    const Eigen::Vector3d centre = ((mesh_.bbox_min + mesh_.bbox_max) * 0.5f).cast<double>();
    const Eigen::Vector3d C((c.x() - img.K.cx) * z / img.K.fx, (c.y() - img.K.cy) * z / img.K.fy, z);
    p.t = C - p.R * centre;
    double score = m.similarity / 100.0;
    if (use_depth && o_.icp && !cloud.empty()) {
      // ICP on the scene points near the detection (within a diameter of its centre).
      std::vector<Eigen::Vector3d> near, near_n;
      for (size_t i = 0; i < cloud.size(); ++i)
        if ((cloud[i] - C).norm() < mesh_.diameter) near.push_back(cloud[i]), near_n.push_back(normals[i]);
      pose::IcpOptions io;
      io.max_distance_mm = 0.1 * mesh_.diameter;
      if (near.size() > 50) {
        const pose::PoseResult r = pose::icp_point_to_plane(model_points_, p, near, near_n, io);
        if (r.ok) p = r.pose, score *= r.score;
      }
    }
    bop::Detection d;
    d.estimate.obj_id = obj_id_, d.estimate.score = score, d.estimate.pose = p;
    const auto& tp = detector_->getTemplates(class_name(obj_id_), m.template_id);
    d.bbox[0] = m.x, d.bbox[1] = m.y, d.bbox[2] = tp[0].width, d.bbox[3] = tp[0].height;
    out.push_back(d);
  }
  return out;
}

}  // namespace osop::peers
