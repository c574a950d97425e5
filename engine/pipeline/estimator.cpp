#include "pipeline/estimator.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <memory>
#include <stdexcept>

#include "kernels/gemm.hpp"
#include "render/rasterizer.hpp"
#include "vk/recorder.hpp"
#include "vk/scheduler.hpp"

namespace osop::pipeline {
namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }
constexpr int T = nets::kTemplateSize;

double rotation_deg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const double c = std::clamp(((a.transpose() * b).trace() - 1) / 2, -1.0, 1.0);
  return std::acos(c) * 180 / M_PI;
}

// Top `n` templates by similarity, none within `deg` of a better one.
std::vector<int> top_templates(const std::vector<float>& sim, const TemplateBank& bank, int n, double deg) {
  std::vector<int> order(sim.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = int(i);
  const size_t keep = std::min(order.size(), size_t(std::max(n, 1)) * 64);
  std::partial_sort(order.begin(), order.begin() + keep, order.end(), [&](int a, int b) { return sim[size_t(a)] > sim[size_t(b)]; });
  std::vector<int> out;
  for (size_t i = 0; i < keep && int(out.size()) < n; ++i) {
    bool near = false;
    for (int j : out) near = near || rotation_deg(bank.views[size_t(order[i])].pose.R, bank.views[size_t(j)].pose.R) < deg;
    if (!near) out.push_back(order[i]);
  }
  return out;
}

// Share of the model's rendered pixels whose observed depth agrees within tol (RGB-D
// verification); pixels without a measurement are ignored.
double depth_fit(Rasterizer& r, int mesh, const Pose& p, const Intrinsics& K, int w, int h, const std::vector<float>& depth,
                 double tol) {
  RenderBatch b;
  b.width = w, b.height = h;
  b.cameras = {K};
  b.instances = {{mesh, {p}}};
  const RenderOutput out = r.render(b);
  int on = 0, good = 0;
  for (size_t i = 0; i < out.depth.size(); ++i) {
    if (out.depth[i] <= 0 || depth[i] <= 0) continue;
    ++on;
    if (std::abs(out.depth[i] - depth[i]) < tol) ++good;
  }
  return on ? double(good) / on : 0.0;
}

// Submits a recording made with profiling; adds its GPU time (timestamp queries) to *ms.
void run_timed(vk::Scheduler& sched, vk::Recorder& rec, double* ms) {
  const auto prof = rec.profile();  // taken before the submit, which consumes the recording
  sched.run(rec);
  if (ms) *ms += prof->total_ms;
}

// Hypotheses best verification score first.
void sort_by_fit(std::vector<std::pair<double, Estimate>>& fits) {
  std::stable_sort(fits.begin(), fits.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
}

}  // namespace

Estimator::PatchMatch Estimator::match_templates(const Image8& patch, const std::vector<float>& mask, const ObjectModel& obj,
                                                double* gpu_ms) {
  const size_t count = obj.bank.count(), dim = nets::kStage2VectorSize;
  vk::Buffer patch_vec(n_.ctx, dim * 4, vk::MemoryUsage::Device, "patch stage2");
  vk::Buffer sims(n_.ctx, count * 4, vk::MemoryUsage::Device, "stage2 similarities");
  PatchMatch m;
  {
    vk::Recorder rec = n_.sched.record(vk::Profiling::Total);
    m.levels = n_.features(rec, patch, "patch.", n_.backbone);  // stage 3 needs them either way
    if (o_.stage2 == EstimatorOptions::Stage2::Trained) n_.stage2.record(rec, m.levels, n_.arena, patch_vec);
    run_timed(n_.sched, rec, gpu_ms);
  }
  if (o_.stage2 == EstimatorOptions::Stage2::PretrainedCells) {
    if (!n_.cells || obj.cells.size() == 0)
      throw std::invalid_argument("stage 2 from pretrained cells needs the pretrained extractor (Networks' pretrained_path)");
    // The crop as the templates show the object: outside the mask black, when asked.
    Image8 p = patch;
    if (o_.cells_masked && !mask.empty())
      for (size_t i = 0; i < mask.size(); ++i)
        if (mask[i] < 0.5f)
          for (int c = 0; c < p.channels; ++c) p.pixels[i * p.channels + c] = 0;
    const std::vector<float> q = n_.cells->describe({p});
    const size_t cdim = q.size();
    vk::Buffer qbuf(n_.ctx, cdim * 4, vk::MemoryUsage::Device, "patch cells");
    n_.sched.upload(qbuf, q.data(), cdim * 4);
    vk::Recorder rec = n_.sched.record(vk::Profiling::Total);
    gemm(n_.ctx, rec, matrix(qbuf, 1, uint32_t(cdim)), matrix(obj.cells, uint32_t(count), uint32_t(cdim)), matrix(sims, 1, uint32_t(count)),
         /*b_transposed=*/true);
    run_timed(n_.sched, rec, gpu_ms);
  } else {
    std::vector<float> v = n_.sched.download<float>(patch_vec, dim);
    nets::mask_stage2_vector(v, mask);
    n_.sched.upload(patch_vec, v.data(), v.size() * 4);
    vk::Recorder rec = n_.sched.record(vk::Profiling::Total);
    gemm(n_.ctx, rec, matrix(patch_vec, 1, uint32_t(dim)), matrix(obj.stage2, uint32_t(count), uint32_t(dim)),
         matrix(sims, 1, uint32_t(count)), /*b_transposed=*/true);
    run_timed(n_.sched, rec, gpu_ms);
  }
  m.similarities = n_.sched.download<float>(sims, count);
  return m;
}

nets::Matches Estimator::match_pixels(const nets::Levels& patch, const ObjectModel& obj, int template_index, double* gpu_ms) {
  const size_t ti = size_t(template_index);
  if (ti >= obj.bank.count()) throw std::out_of_range("match_pixels: template " + std::to_string(template_index) + " of " +
                                                      std::to_string(obj.bank.count()));
  const TemplateMaps& tm = obj.stage3_template(n_, ti);
  vk::Recorder rec = n_.sched.record(vk::Profiling::Total);
  const auto tl = n_.features(rec, tm.rgb, "templ.", n_.backbone);
  const nn::Tensor& o3 = n_.stage3.record(rec, patch, tl, n_.arena);
  run_timed(n_.sched, rec, gpu_ms);
  return nets::decode_stage3(nets::download_chw(n_.sched, o3));
}

void check_intrinsics(const Intrinsics& K, int w, int h) {
  if (!(K.fx > 0) || !(K.fy > 0) || !std::isfinite(K.fx) || !std::isfinite(K.fy))
    throw std::invalid_argument("intrinsics: focal lengths must be positive (fx " + std::to_string(K.fx) + ", fy " + std::to_string(K.fy) + ")");
  if (!(K.cx >= 0 && K.cx < w && K.cy >= 0 && K.cy < h))
    throw std::invalid_argument("intrinsics: principal point (" + std::to_string(K.cx) + ", " + std::to_string(K.cy) +
                                ") lies outside the " + std::to_string(w) + "x" + std::to_string(h) +
                                " image: K does not fit this image");
}

Estimator::Estimator(Networks& nets, EstimatorOptions o) : n_(nets), o_(o) {}

EstimateResult Estimator::estimate(const Image8& rgb, const Intrinsics& K, const std::vector<float>* depth, const ObjectModel& obj) {
  const auto t_start = Clock::now();
  const int W = rgb.width, H = rgb.height;
  if (W < 32 || H < 32 || rgb.channels < 3) throw std::invalid_argument("estimate: need an RGB image of at least 32x32");
  check_intrinsics(K, W, H);
  if (depth && depth->size() != size_t(W) * H)
    throw std::invalid_argument("estimate: the depth map has " + std::to_string(depth->size()) + " pixels, the image " +
                                std::to_string(W) + "x" + std::to_string(H));
  EstimateResult res;

  // Stage 1 at reduced resolution.
  auto t = Clock::now();
  const int m = nets::kInputMultiple;
  const int w1 = std::max(m, int(std::lround(W * o_.stage1_scale / m)) * m), h1 = std::max(m, int(std::lround(H * o_.stage1_scale / m)) * m);
  const Image8 small = resize_area(rgb, w1, h1);
  {
    vk::Recorder rec = n_.sched.record(o_.profile ? vk::Profiling::PerCommand : vk::Profiling::Total);
    const auto levels = n_.features(rec, small, "image.", n_.stage1_backbone);
    const nn::Tensor& mask = n_.stage1.record(rec, levels, *obj.stage1, n_.arena);
    const auto prof = rec.profile();  // kept for the per-layer times below
    run_timed(n_.sched, rec, &res.times.gpu_stage1_ms);
    res.mask = nets::download_chw(n_.sched, mask);
    if (o_.profile) {  // summed per label (a layer name, or the kernel's)
      for (const auto& e : prof->entries) {
        auto it = std::find_if(res.stage1_layers_ms.begin(), res.stage1_layers_ms.end(), [&](const auto& x) { return x.first == e.label; });
        if (it == res.stage1_layers_ms.end()) res.stage1_layers_ms.push_back({e.label, e.ms});
        else it->second += e.ms;
      }
    }
  }
  res.mask_width = w1, res.mask_height = h1;
  res.times.stage1 = since(t);
  const double sx = double(W) / w1, sy = double(H) / h1;

  std::unique_ptr<Rasterizer> raster;
  int raster_mesh = 0;
  int instances = 0;
  for (const Component& c : components(res.mask, w1, h1, o_.mask_threshold)) {
    if (c.pixels < o_.min_instance_pixels || instances >= o_.max_instances) break;
    ++instances;
    Estimate e;
    e.bbox[0] = int(std::floor(c.x0 * sx)), e.bbox[1] = int(std::floor(c.y0 * sy));
    e.bbox[2] = int(std::ceil((c.x1 + 1) * sx)) - e.bbox[0], e.bbox[3] = int(std::ceil((c.y1 + 1) * sy)) - e.bbox[1];
    const double side = std::max(16.0, std::max(e.bbox[2], e.bbox[3]) / o_.crop_fill);
    e.crop = square_crop(e.bbox[0] + e.bbox[2] / 2.0 - 0.5, e.bbox[1] + e.bbox[3] / 2.0 - 0.5, side, T);
    const Image8 patch = sample_crop(rgb, e.crop);
    // The mask in the crop: the same crop in stage-1 pixels (x_map = (x + 0.5) / sx - 0.5).
    Crop cm = e.crop;
    cm.x0 = e.crop.x0 / sx, cm.y0 = e.crop.y0 / sy, cm.scale = e.crop.scale * sx;
    std::vector<float> pmask;
    // Restrict to this component: other instances' pixels do not describe this one.
    {
      std::vector<float> only(res.mask.size(), 0.0f);
      for (int i : c.indices) only[size_t(i)] = res.mask[size_t(i)];
      pmask = sample_crop(only, w1, h1, cm);
    }

    // Stage 2.
    t = Clock::now();
    const PatchMatch pm = match_templates(patch, pmask, obj, &res.times.gpu_stage2_ms);
    const nets::Levels& pl = pm.levels;
    const std::vector<float>& sim = pm.similarities;
    const std::vector<int> hyps = top_templates(sim, obj.bank, o_.hypotheses, o_.suppression_deg);
    res.times.stage2 += since(t);

    // Stages 3-4 per hypothesis.
    std::vector<std::pair<double, Estimate>> fits;  // (verification score, estimate)
    for (int ti : hyps) {
      t = Clock::now();
      const nets::Matches mt = match_pixels(pl, obj, ti, &res.times.gpu_stage3_ms);
      Estimate h = e;
      h.template_index = ti;
      h.similarity = sim[size_t(ti)];
      const TemplateMaps& tm = obj.stage3_template(n_, size_t(ti));
      const uint8_t* tmask = tm.mask.data();
      const float* txyz = tm.xyz.data();
      const int O = nets::kStage3OutSize;
      for (int p = 0; p < O * O; ++p) {
        if (mt.mask[size_t(p)] < 0.5f) continue;
        const int u = mt.u[size_t(p)], vv = mt.v[size_t(p)];
        if (!tmask[size_t(vv) * T + u]) continue;
        const float* X = txyz + (size_t(vv) * T + u) * 3;
        h.points3d.emplace_back(double(X[0]), double(X[1]), double(X[2]));
        h.points2d.push_back(e.crop.to_image(2.0 * (p % O) + 0.5, 2.0 * (p / O) + 0.5));
      }
      res.times.stage3 += since(t);
      t = Clock::now();
      h.matches = int(h.points2d.size());
      double fit = 0;
      if (depth) {  // Kabsch on back-projected depth
        std::vector<Eigen::Vector3d> src, dst;
        for (size_t i = 0; i < h.points2d.size(); ++i) {
          const int x = int(std::lround(h.points2d[i].x())), y = int(std::lround(h.points2d[i].y()));
          if (x < 0 || y < 0 || x >= W || y >= H) continue;
          const float d = (*depth)[size_t(y) * W + x];
          if (d <= 0) continue;
          src.push_back(h.points3d[i]);
          dst.emplace_back((h.points2d[i].x() - K.cx) * d / K.fx, (h.points2d[i].y() - K.cy) * d / K.fy, d);
        }
        pose::KabschOptions ko;
        ko.inlier_mm = 0.05 * obj.mesh.diameter;
        const pose::PoseResult r = src.size() >= 3 ? pose::kabsch_ransac(src, dst, ko) : pose::PoseResult{};
        if (!r.ok) continue;
        h.pose = r.pose, h.inliers = int(r.inliers.size());
        if (!raster) raster = std::make_unique<Rasterizer>(n_.ctx, n_.sched), raster_mesh = raster->add_mesh(obj.mesh);
        fit = hyps.size() > 1 || o_.icp ? depth_fit(*raster, raster_mesh, h.pose, K, W, H, *depth, 0.05 * obj.mesh.diameter)
                                        : r.score;
      } else {
        pose::PnpOptions po = o_.pnp;
        po.reprojection_px = std::max(o_.pnp.reprojection_px, 1.5 / e.crop.scale);  // ~1.5 template pixels
        const pose::PoseResult r = h.matches >= 6 ? pose::solve_pnp_ransac(h.points3d, h.points2d, K, po) : pose::PoseResult{};
        if (!r.ok) continue;
        h.pose = r.pose, h.inliers = int(r.inliers.size());
        fit = double(h.inliers) / std::max(1, h.matches) * std::sqrt(double(h.inliers));  // share and support
      }
      res.times.stage4 += since(t);
      fits.push_back({fit, std::move(h)});
    }
    if (fits.empty()) continue;
    sort_by_fit(fits);
    t = Clock::now();
    if (depth && o_.icp) {
      // ICP from each of the best few hypotheses, then verify again: a hypothesis a few
      // degrees off fits worse than a wrong one before ICP, and better after.
      std::vector<Eigen::Vector3d> pts, normals, model;
      std::vector<float> crop_depth(depth->size(), 0.0f);
      // The observed surface near the instance only (its bbox, grown by a quarter).
      const int gx = e.bbox[2] / 4, gy = e.bbox[3] / 4;
      for (int y = std::max(0, e.bbox[1] - gy); y < std::min(H, e.bbox[1] + e.bbox[3] + gy); ++y)
        for (int x = std::max(0, e.bbox[0] - gx); x < std::min(W, e.bbox[0] + e.bbox[2] + gx); ++x)
          crop_depth[size_t(y) * W + x] = (*depth)[size_t(y) * W + x];
      pose::depth_to_cloud(crop_depth, W, H, K, &pts, &normals);
      for (size_t i = 0; i < obj.mesh.positions.size(); i += std::max<size_t>(1, obj.mesh.positions.size() / 2000))
        model.push_back(obj.mesh.positions[i].cast<double>());
      pose::IcpOptions io;
      io.max_distance_mm = 0.1 * obj.mesh.diameter;
      if (!raster) raster = std::make_unique<Rasterizer>(n_.ctx, n_.sched), raster_mesh = raster->add_mesh(obj.mesh);
      for (size_t k = 0; k < std::min(fits.size(), size_t(std::max(1, o_.icp_hypotheses))); ++k) {
        const pose::PoseResult r = pose::icp_point_to_plane(model, fits[k].second.pose, pts, normals, io);
        if (r.ok) fits[k].second.pose = r.pose;
        fits[k].first = depth_fit(*raster, raster_mesh, fits[k].second.pose, K, W, H, *depth, 0.05 * obj.mesh.diameter);
      }
      sort_by_fit(fits);
    }
    Estimate& best = fits.front().second;
    const double best_fit = fits.front().first;
    res.times.stage4 += since(t);
    best.score = c.mean * (depth && (hyps.size() > 1 || o_.icp) ? best_fit : double(best.inliers) / std::max(1, best.matches));
    res.estimates.push_back(std::move(best));
  }
  std::sort(res.estimates.begin(), res.estimates.end(), [](const Estimate& a, const Estimate& b) { return a.score > b.score; });
  res.times.total = since(t_start);
  return res;
}

}  // namespace osop::pipeline
