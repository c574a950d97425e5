#include "pipeline/estimator.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <memory>
#include <stdexcept>

#include "kernels/gemm.hpp"
#include "pipeline/colour.hpp"
#include "pipeline/edge_fit.hpp"
#include "pipeline/view_refinement.hpp"
#include "render/rasterizer.hpp"
#include "vk/recorder.hpp"
#include "vk/scheduler.hpp"
#include "io/stopwatch.hpp"

namespace osop::pipeline {
namespace {

constexpr int T = nets::kTemplateSize;

// Top `n` templates by similarity, none within `deg` of a better one.
std::vector<int> top_templates(const std::vector<float>& sim, const TemplateBank& bank, int n, double deg) {
  std::vector<int> order(sim.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = int(i);
  const size_t keep = std::min(order.size(), size_t(std::max(n, 1)) * 64);
  std::partial_sort(order.begin(), order.begin() + keep, order.end(), [&](int a, int b) { return sim[size_t(a)] > sim[size_t(b)]; });
  std::vector<int> out;
  for (size_t i = 0; i < keep && int(out.size()) < n; ++i) {
    bool near = false;
    for (int j : out) near = near || rotation_angle_deg(bank.views[size_t(order[i])].pose.R, bank.views[size_t(j)].pose.R) < deg;
    if (!near) out.push_back(order[i]);
  }
  return out;
}

// Submits a recording made with profiling; adds its GPU time (timestamp queries) to *ms.
void run_timed(vk::Scheduler& sched, vk::Recorder& rec, double* ms) {
  const auto prof = rec.profile();  // taken before the submit, which consumes the recording
  sched.run(rec);
  if (ms) *ms += prof->total_ms;
}

// Image distance between where `p` projects model point X and the image point x.
double reprojection_px(const Pose& p, const Eigen::Vector3d& X, const Eigen::Vector2d& x, const Intrinsics& K) {
  const Eigen::Vector3d c = p.apply(X);
  return c.z() > 0 ? (K.project(c) - x).norm() : 1e30;
}

// RgbPose::Guided: PnP on the matches that land within `window` image pixels of where the
// template pose `guide` puts their model points; the guide itself where fewer than 6 remain
// or PnP fails. Inliers are counted over all matches, so that either pose is scored alike.
pose::PoseResult guided_pnp(const std::vector<Eigen::Vector3d>& model, const std::vector<Eigen::Vector2d>& image, const pose::PoseResult& guide,
                            double window, const Intrinsics& K, const pose::PnpOptions& po) {
  std::vector<Eigen::Vector3d> m3;
  std::vector<Eigen::Vector2d> m2;
  for (size_t i = 0; i < image.size(); ++i)
    if (reprojection_px(guide.pose, model[i], image[i], K) < window) m3.push_back(model[i]), m2.push_back(image[i]);
  pose::PoseResult r = m3.size() >= 6 ? pose::solve_pnp_ransac(m3, m2, K, po) : pose::PoseResult{};
  if (!r.ok) r = guide;
  r.inliers.clear();
  for (size_t i = 0; i < image.size(); ++i)
    if (reprojection_px(r.pose, model[i], image[i], K) < po.reprojection_px) r.inliers.push_back(int(i));
  return r;
}

}  // namespace

nets::Levels Estimator::patch_levels(const Image8& patch, double* gpu_ms) {
  vk::Recorder rec = n_.sched.record(vk::Profiling::Total);
  nets::Levels levels = n_.features(rec, patch, "patch.", n_.backbone);
  run_timed(n_.sched, rec, gpu_ms);
  return levels;
}

Estimator::PatchMatch Estimator::match_templates(const Image8& patch, const std::vector<float>& mask, const ObjectModel& obj,
                                                double* gpu_ms) {
  const size_t count = obj.bank.count(), dim = nets::kStage2VectorSize;
  vk::Buffer patch_vec(n_.ctx, dim * 4, vk::MemoryUsage::Device, "patch stage2");
  vk::Buffer sims(n_.ctx, count * 4, vk::MemoryUsage::Device, "stage2 similarities");
  PatchMatch m;
  const bool trained = o_.stage2 == EstimatorOptions::Stage2::Trained;
  if (trained && obj.stage2.size() == 0)
    throw std::invalid_argument("the trained stage 2 needs the object onboarded with its vectors (ObjectOptions::trained_stage2)");
  std::unique_ptr<vk::Buffer> mask_buf;  // trained: the crop's mask, for masking its descriptor on the device
  if (trained && !mask.empty()) {
    if (mask.size() != size_t(T) * T) throw std::invalid_argument("match_templates: the mask must be 64 x 64, got " + std::to_string(mask.size()) + " values");
    mask_buf = std::make_unique<vk::Buffer>(n_.ctx, mask.size() * 4, vk::MemoryUsage::Device, "patch mask");
    n_.sched.upload(*mask_buf, mask.data(), mask.size() * 4);
  }
  {
    vk::Recorder rec = n_.sched.record(vk::Profiling::Total);
    m.levels = n_.features(rec, patch, "patch.", n_.backbone);  // stage 3 needs them either way
    if (trained) {
      n_.stage2.record(rec, m.levels, n_.arena, patch_vec);
      if (mask_buf) nets::record_mask_stage2_vector(n_.ctx, rec, *mask_buf, patch_vec);
      gemm(n_.ctx, rec, matrix(patch_vec, 1, uint32_t(dim)), matrix(obj.stage2, uint32_t(count), uint32_t(dim)),
           matrix(sims, 1, uint32_t(count)), /*b_transposed=*/true);
    }
    run_timed(n_.sched, rec, gpu_ms);
  }
  if (o_.stage2 == EstimatorOptions::Stage2::PretrainedCells) {
    std::vector<float> q;
    m.similarities = std::move(cell_similarities({patch}, {mask}, obj, gpu_ms, &q).front());
    m.query = std::move(q);
    return m;
  }
  m.similarities = n_.sched.download<float>(sims, count);
  return m;
}

std::vector<std::vector<float>> Estimator::cell_similarities(const std::vector<Image8>& patches, const std::vector<std::vector<float>>& masks,
                                                             const ObjectModel& obj, double* gpu_ms) {
  return cell_similarities(patches, masks, obj, gpu_ms, nullptr);
}

std::vector<std::vector<float>> Estimator::cell_similarities(const std::vector<Image8>& patches, const std::vector<std::vector<float>>& masks,
                                                             const ObjectModel& obj, double* gpu_ms, std::vector<float>* query) {
  if (!n_.cells || obj.cells.size() == 0)
    throw std::invalid_argument("stage 2 from pretrained cells needs the pretrained extractor (Networks' pretrained_path)");
  if (masks.size() != patches.size()) throw std::invalid_argument("cell_similarities: one mask (or none) per patch");
  // Each crop as the templates show the object: outside the mask black, when asked.
  std::vector<Image8> shown = patches;
  for (size_t k = 0; k < shown.size(); ++k) {
    const std::vector<float>& mask = masks[k];
    Image8& p = shown[k];
    if (!mask.empty() && mask.size() != size_t(p.width) * p.height)
      throw std::invalid_argument("cell_similarities: mask " + std::to_string(k) + " has " + std::to_string(mask.size()) + " values for a " +
                                  std::to_string(p.width) + "x" + std::to_string(p.height) + " patch");
    if (o_.cells_masked && !mask.empty())
      for (size_t i = 0; i < mask.size(); ++i)
        if (mask[i] < 0.5f)
          for (int c = 0; c < p.channels; ++c) p.pixels[i * p.channels + c] = 0;
  }
  std::vector<float> q = n_.cells->describe(shown);
  const size_t n = shown.size(), cdim = q.size() / n, count = obj.bank.count();
  if (obj.cells_headed)
    for (size_t k = 0; k < n; ++k) n_.cell_head->project_query(q.data() + k * cdim, n_.cells->options().cells);
  vk::Buffer qbuf(n_.ctx, q.size() * 4, vk::MemoryUsage::Device, "patch cells");
  vk::Buffer sims(n_.ctx, n * count * 4, vk::MemoryUsage::Device, "stage2 similarities");
  n_.sched.upload(qbuf, q.data(), q.size() * 4);
  vk::Recorder rec = n_.sched.record(vk::Profiling::Total);
  gemm(n_.ctx, rec, matrix(qbuf, uint32_t(n), uint32_t(cdim)), matrix(obj.cells, uint32_t(count), uint32_t(cdim)),
       matrix(sims, uint32_t(n), uint32_t(count)), /*b_transposed=*/true);
  run_timed(n_.sched, rec, gpu_ms);
  const std::vector<float> all = n_.sched.download<float>(sims, n * count);
  std::vector<std::vector<float>> out(n);
  for (size_t k = 0; k < n; ++k) out[k].assign(all.begin() + long(k * count), all.begin() + long((k + 1) * count));
  if (query) *query = std::move(q);
  return out;
}

Estimator::PixelMatch Estimator::match_pixels(const Image8& patch, const std::vector<float>& mask, const nets::Levels& levels,
                                             const ObjectModel& obj, int template_index, double* gpu_ms) {
  const size_t ti = size_t(template_index);
  if (ti >= obj.bank.count()) throw std::out_of_range("match_pixels: template " + std::to_string(template_index) + " of " +
                                                      std::to_string(obj.bank.count()));
  if (o_.stage3 == EstimatorOptions::Stage3::Pretrained) {
    if (!n_.matcher) throw std::invalid_argument("stage 3 from pretrained features needs the pretrained extractor (Networks' pretrained_path)");
    const BankTemplate& bt = obj.bank_template(n_, ti);
    const int S = bt.rgb.width;
    bank_maps_ = TemplateMaps{bt.rgb, bt.mask, std::vector<float>(bt.xyz.size()), Intrinsics{}};
    for (size_t i = 0; i < bt.xyz.size(); ++i) bank_maps_.xyz[i] = float(bt.xyz[i]);
    if (S != T) throw std::invalid_argument("match_pixels: the bank's templates are " + std::to_string(S) + " px, stage 3 decodes 64");
    return {n_.matcher->match(patch, bt.rgb, bt.mask, mask), &bank_maps_};
  }
  const TemplateMaps& tm = obj.stage3_template(n_, ti);
  vk::Recorder rec = n_.sched.record(vk::Profiling::Total);
  const auto tl = n_.features(rec, tm.rgb, "templ.", n_.backbone);
  const nn::Tensor& o3 = n_.stage3.record(rec, levels, tl, n_.arena);
  run_timed(n_.sched, rec, gpu_ms);
  return {nets::decode_stage3(nets::download_chw(n_.sched, o3)), &tm};
}

pose::PoseResult template_pose(const BankTemplate& t, const Crop& crop, const Intrinsics& K, const nets::GridAlignment* al) {
  const int S = t.rgb.width;
  if (S <= 0 || t.mask.size() != size_t(S) * S || t.xyz.size() != size_t(S) * S * 3)
    throw std::invalid_argument("template_pose: the template's maps do not match its size");
  if (al && (S != 2 * nets::kStage3OutSize || !(al->scale > 0)))
    throw std::invalid_argument("template_pose: an alignment needs a " + std::to_string(2 * nets::kStage3OutSize) + "-px template and a positive scale");
  // Where template pixel u lies in the crop (in S-pixel crop units): the same place, or
  // through the alignment's inverse (grid cell g is pixel 2g + 0.5; cell p of the crop
  // shows cell c + s (p - c) + d of the template).
  const double gc = 0.5 * (nets::kStage3OutSize - 1);
  const auto place = [&](int u, double d) {
    if (!al) return double(u);
    const double g = (u - 0.5) / 2;
    return 2 * (gc + (g - gc - d) / al->scale) + 0.5;
  };
  std::vector<Eigen::Vector3d> model;
  std::vector<Eigen::Vector2d> image;
  for (int v = 0; v < S; v += 2)
    for (int u = 0; u < S; u += 2) {
      const size_t p = size_t(v) * S + u;
      if (t.mask[p] < 128) continue;
      model.emplace_back(double(t.xyz[p * 3]), double(t.xyz[p * 3 + 1]), double(t.xyz[p * 3 + 2]));
      // The template pixel at the same place in the image crop (crops and templates are
      // framed alike, and both are S pixels wide).
      image.push_back(crop.to_image(place(u, al ? al->dx : 0) * double(crop.size) / S, place(v, al ? al->dy : 0) * double(crop.size) / S));
    }
  pose::PnpOptions po;
  po.reprojection_px = std::max(2.0, 2.0 / crop.scale / (al ? al->scale : 1.0));  // the correspondences are exact up to the template's own pixels
  return model.size() >= 6 ? pose::solve_pnp_ransac(model, image, K, po) : pose::PoseResult{false, "the template shows too little of the object"};
}

pose::PoseResult template_pose(const TemplateBank& bank, int ti, const Crop& crop, const Intrinsics& K, const nets::GridAlignment* al) {
  if (ti < 0 || size_t(ti) >= bank.count()) throw std::out_of_range("template_pose: template " + std::to_string(ti) + " of " + std::to_string(bank.count()));
  if (!bank.has_maps()) throw std::invalid_argument("template_pose: a slim bank has no maps (ObjectModel::bank_template renders them)");
  return template_pose(bank_template_of(bank, size_t(ti)), crop, K, al);
}

std::vector<uint8_t> instance_mask(const EstimateResult& r, const Estimate& e, int W, int H) {
  std::vector<uint8_t> m(size_t(W) * size_t(H), 0);
  if (r.mask_width <= 0 || r.mask_height <= 0) return m;
  for (int i : e.stage1_pixels) {
    if (i < 0 || size_t(i) >= size_t(r.mask_width) * size_t(r.mask_height)) continue;
    const PixelBlock b = cell_pixels(i, r.mask_width, r.mask_height, W, H);
    for (int y = b.y0; y < b.y1; ++y)
      for (int x = b.x0; x < b.x1; ++x) m[size_t(y) * W + x] = 1;
  }
  return m;
}

namespace {
// The mesh's vertices (every n-th, n = count / max_points) projected where `pose` puts them;
// nothing where one lies behind the camera or the mesh has none.
std::optional<std::vector<Eigen::Vector2d>> projected_vertices(const Mesh& mesh, const Pose& pose, const Intrinsics& K, size_t max_points) {
  const auto& v = mesh.positions;
  const size_t step = std::max<size_t>(1, v.size() / std::max<size_t>(1, max_points));
  std::vector<Eigen::Vector2d> pts;
  for (size_t i = 0; i < v.size(); i += step) {
    const Eigen::Vector3d X = pose.R * v[i].cast<double>() + pose.t;
    if (!(X.z() > 1e-3)) return std::nullopt;
    pts.push_back(K.project(X));
  }
  if (pts.empty()) return std::nullopt;
  return pts;
}
}  // namespace

std::optional<Crop> pose_crop(const Mesh& mesh, const Pose& pose, const Intrinsics& K, double angle, double fill, double min_side, int size,
                              int max_points) {
  if (max_points < 1) throw std::invalid_argument("pose_crop: max_points must be positive, not " + std::to_string(max_points));
  const auto pts = projected_vertices(mesh, pose, K, size_t(max_points));
  if (!pts) return std::nullopt;
  return turned_crop(*pts, angle, fill, min_side, size);
}

std::array<int, 4> pose_box(const Mesh& mesh, const Pose& pose, const Intrinsics& K, int W, int H) {
  const auto pts = projected_vertices(mesh, pose, K, mesh.positions.size());  // every vertex: the box's extremes
  if (!pts) return {0, 0, 0, 0};
  double u0 = std::numeric_limits<double>::infinity(), v0 = u0, u1 = -u0, v1 = -u0;
  for (const Eigen::Vector2d& u : *pts) u0 = std::min(u0, u.x()), v0 = std::min(v0, u.y()), u1 = std::max(u1, u.x()), v1 = std::max(v1, u.y());
  if (!(u1 >= u0 && v1 >= v0)) return {0, 0, 0, 0};  // not finite
  // The pixels the extremes fall in (pixel j spans [j - 0.5, j + 0.5)), clipped to the image.
  const auto pixel = [](double c, int n) { return int(std::clamp(std::floor(c + 0.5), -1.0, double(n))); };
  const int x0 = std::max(0, pixel(u0, W)), y0 = std::max(0, pixel(v0, H)), x1 = std::min(W - 1, pixel(u1, W)), y1 = std::min(H - 1, pixel(v1, H));
  if (x1 < x0 || y1 < y0) return {0, 0, 0, 0};
  return {x0, y0, x1 - x0 + 1, y1 - y0 + 1};
}

Eigen::Matrix3d in_plane_turn(double angle, const Eigen::Matrix3d& R) {
  return Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitZ()).toRotationMatrix() * R;
}

int EstimatorOptions::query_rotations_for(int inplane) const {
  if (query_rotations > 0) return query_rotations;
  if (query_rotations < 0) throw std::invalid_argument("query_rotations must be >= 0 (0: auto), not " + std::to_string(query_rotations));
  return std::clamp(int(std::lround(36.0 / std::max(1, inplane))), 1, 12);
}

std::vector<double> Estimator::query_angles(const ObjectModel& obj) const {
  const int q = o_.query_rotations_for(obj.bank.options.inplane);
  const double step = 2.0 * M_PI / std::max(1, obj.bank.options.inplane) / q;
  std::vector<double> a;
  for (int k = 0; k < q; ++k) a.push_back(k * step);
  return a;
}

void check_intrinsics(const Intrinsics& K, int w, int h) {
  if (!(K.fx > 0) || !(K.fy > 0) || !std::isfinite(K.fx) || !std::isfinite(K.fy))
    throw std::invalid_argument("intrinsics: focal lengths must be positive (fx " + std::to_string(K.fx) + ", fy " + std::to_string(K.fy) + ")");
  if (!(K.cx >= 0 && K.cx < w && K.cy >= 0 && K.cy < h))
    throw std::invalid_argument("intrinsics: principal point (" + std::to_string(K.cx) + ", " + std::to_string(K.cy) +
                                ") lies outside the " + std::to_string(w) + "x" + std::to_string(h) +
                                " image: K does not fit this image");
}

void check_rgb_distance_scale(double k) {
  if (!(k >= EstimatorOptions::kRgbDistanceScaleMin && k <= EstimatorOptions::kRgbDistanceScaleMax))
    throw std::invalid_argument("rgb_distance_scale must be in [" + std::to_string(EstimatorOptions::kRgbDistanceScaleMin) + ", " +
                                std::to_string(EstimatorOptions::kRgbDistanceScaleMax) + "], not " + std::to_string(k));
}

namespace {
// A setting that lies in [0, max] (NaN does not).
void check_within(const char* name, double v, double max) {
  if (!(v >= 0 && v <= max)) {
    char msg[112];
    std::snprintf(msg, sizeof msg, "%s must be in [0, %g], not %g", name, max, v);
    throw std::invalid_argument(msg);
  }
}
// A setting that is -1 (auto) or lies in [0, max].
void check_auto_or_within(const char* name, double v, double max) {
  if (!(v == -1 || (v >= 0 && v <= max))) {
    char msg[112];
    std::snprintf(msg, sizeof msg, "%s must be -1 (auto) or in [0, %g], not %g", name, max, v);
    throw std::invalid_argument(msg);
  }
}
}  // namespace

void check_rgb_rank_exponent(double e) { check_within("rgb_rank_exponent", e, EstimatorOptions::kRgbRankExponentMax); }


void check_merge_gap(double g) { check_auto_or_within("merge_gap", g, EstimatorOptions::kMergeGapMax); }

void check_complete_window(double w) { check_auto_or_within("complete_window", w, EstimatorOptions::kCompleteWindowMax); }

void check_stage1_third_grows_from(const EstimatorOptions& o) {
  check_within("stage1_third_grows_from", o.stage1_third_grows_from, EstimatorOptions::kStage1ThirdGrowsFromMax);
  if (o.stage1_third_grows_from > 0 && o.stage1_fuse != EstimatorOptions::Stage1Fuse::Max)
    throw std::invalid_argument("stage1_third_grows_from needs stage1_fuse max (the grown cells take the passes' maximum)");
}

double instance_score(const EstimatorOptions& o, double stage1_score, double fit, double colour, int stage1_rank, bool depth) {
  double s = stage1_score * fit * (o.colour_weight > 0 ? std::pow(colour, o.colour_weight) : 1.0);
  if (!depth && o.rgb_rank_exponent > 0) s /= std::pow(1.0 + std::max(0, stage1_rank), o.rgb_rank_exponent);
  return s;
}

Estimator::Estimator(Networks& nets, EstimatorOptions o) : n_(nets), o_(o) {
  o_.reframe_rounds_for(false);  // settings that cannot work are refused before any image
  if (o_.reframe_model_points < 1) throw std::invalid_argument("reframe_model_points must be positive");
  if (!(o_.colour_weight >= 0) || !std::isfinite(o_.colour_weight))
    throw std::invalid_argument("colour_weight must be a finite number >= 0, not " + std::to_string(o_.colour_weight));
  check_rgb_distance_scale(o_.rgb_distance_scale);
  check_rgb_rank_exponent(o_.rgb_rank_exponent);
  check_merge_gap(o_.merge_gap);
  check_complete_window(o_.complete_window);
  check_contour_refine_options(o_.contour);
  check_stage1_third_grows_from(o_);
}

// Share of the model's rendered pixels whose observed depth agrees within tol (RGB-D
// verification); pixels without a measurement are ignored.
class Estimator::Verifier {
 public:
  Verifier(Networks& n, const Mesh& mesh) : n_(n), mesh_(mesh) {}
  double depth_fit(const Pose& p, const Intrinsics& K, int w, int h, const std::vector<float>& depth, double tol) {
    const RenderOutput out = render(p, K, w, h);
    int on = 0, good = 0;
    for (size_t i = 0; i < out.depth.size(); ++i) {
      if (out.depth[i] <= 0 || depth[i] <= 0) continue;
      ++on;
      if (std::abs(out.depth[i] - depth[i]) < tol) ++good;
    }
    return on ? double(good) / on : 0.0;
  }
  // RGB: how well the model's silhouette at the pose covers stage 1's mask in the crop's
  // window (soft IoU at stage-1 resolution): a pose at the wrong place or scale, or
  // turned so that its outline differs, covers less of it.
  double silhouette_fit(const Pose& p, const Intrinsics& K, int image_w, int image_h, const EstimateResult& res, const Crop& crop) {
    const int w = res.mask_width, h = res.mask_height;
    const double sx = double(w) / image_w, sy = double(h) / image_h;  // stage-1 pixels per image pixel
    const Intrinsics Ks{K.fx * sx, K.fy * sy, (K.cx + 0.5) * sx - 0.5, (K.cy + 0.5) * sy - 0.5};
    const RenderOutput out = render(p, Ks, w, h);
    const double side = crop.size / crop.scale;  // image pixels
    return soft_iou(out.depth, res.mask, w, h, int(std::floor(crop.x0 * sx)), int(std::floor(crop.y0 * sy)),
                    int(std::ceil((crop.x0 + side) * sx)), int(std::ceil((crop.y0 + side) * sy)));
  }

  // edge_fit of the model's outline at the pose, rendered only in the pose's box and a
  // margin (a full-image render per hypothesis costs more than the rest of the check).
  double outline_fit(const ImageGradients& g, const Pose& p, const Intrinsics& K) {
    ImageWindow win;
    if (!image_window(pose_box(mesh_, p, K, g.width, g.height), K, g.width, g.height, 2, win)) return 0.0;
    return edge_fit(g, silhouette(p, win.K, win.w, win.h), win.x0, win.y0, win.w, win.h);
  }

  // The model's silhouette at the pose (1 on it, 0 elsewhere), w x h.
  std::vector<float> silhouette(const Pose& p, const Intrinsics& K, int w, int h) {
    const RenderOutput out = render(p, K, w, h);
    std::vector<float> m(out.depth.size());
    for (size_t i = 0; i < m.size(); ++i) m[i] = out.depth[i] > 0 ? 1.0f : 0.0f;
    return m;
  }

  // The model at the pose seen through K, w x h (a window's where K is shifted to it).
  RenderOutput render(const Pose& p, const Intrinsics& K, int w, int h) {
    if (!raster_) raster_ = std::make_unique<Rasterizer>(n_.ctx, n_.sched), id_ = raster_->add_mesh(mesh_);
    RenderBatch b;
    b.width = w, b.height = h;
    b.cameras = {K};
    b.instances = {{id_, {p}}};
    return raster_->render(b);
  }

 private:
  Networks& n_;
  const Mesh& mesh_;
  std::unique_ptr<Rasterizer> raster_;
  int id_ = 0;
};

struct Estimator::Instance {
  Estimate estimate;          // bbox, crop, crop_mask and stage1_score filled in
  Image8 patch;               // the 64 x 64 crop
};

struct Estimator::Solved {
  Instance instance;         // the crop stage 2 chose
  std::vector<float> query;  // its pretrained cells as compared (view refinement)
  std::vector<Fit> fits;     // best first, never empty
  bool verified = false;     // the fits' scores come from verification
};

double soft_iou(const std::vector<float>& depth, const std::vector<float>& map, int w, int h, int x0, int y0, int x1, int y1) {
  if (depth.size() != size_t(w) * h || map.size() != size_t(w) * h)
    throw std::invalid_argument("soft_iou: the rendered depth and the map must both be " + std::to_string(w) + "x" + std::to_string(h));
  double inter = 0, uni = 0;
  for (int y = std::max(0, y0); y < std::min(h, y1); ++y)
    for (int x = std::max(0, x0); x < std::min(w, x1); ++x) {
      const size_t i = size_t(y) * w + x;
      const double a = depth[i] > 0 ? 1.0 : 0.0, b = std::clamp(double(map[i]), 0.0, 1.0);
      inter += std::min(a, b), uni += std::max(a, b);
    }
  return uni > 0 ? inter / uni : 0.0;
}

Correspondences decode_correspondences(const nets::Matches& m, const TemplateMaps& t, const Crop& crop) {
  Correspondences c;
  const int O = nets::kStage3OutSize;
  for (int p = 0; p < O * O; ++p) {
    if (m.mask[size_t(p)] < 0.5f) continue;
    const int u = m.u[size_t(p)], v = m.v[size_t(p)];
    if (!t.mask[size_t(v) * T + u]) continue;
    const float* X = t.xyz.data() + (size_t(v) * T + u) * 3;
    c.model.emplace_back(double(X[0]), double(X[1]), double(X[2]));
    // Output pixel j covers patch pixels 2j, 2j + 1: its centre is patch pixel 2j + 0.5.
    c.image.push_back(crop.to_image(2.0 * (p % O) + 0.5, 2.0 * (p / O) + 0.5));
    c.output_pixel.push_back(p);
  }
  return c;
}

// Stage 1 at stage1_scale_for(depth) of the image (sides multiples of 16) -> res.mask; with
// a second scale, its map resampled to that size and fused in.
void Estimator::run_stage1(const Image8& rgb, bool depth, const ObjectModel& obj, EstimateResult& res) {
  const auto pass = [&](double s, int* w, int* h) {
    const int m = nets::kInputMultiple;
    const double scale = std::min(s, o_.stage1_max_side / std::max(rgb.width, rgb.height));
    *w = std::max(m, int(std::lround(rgb.width * scale / m)) * m);
    *h = std::max(m, int(std::lround(rgb.height * scale / m)) * m);
    const Image8 small = resize_area(rgb, *w, *h);
    vk::Recorder rec = n_.sched.record(o_.profile ? vk::Profiling::PerCommand : vk::Profiling::Total);
    const auto levels = n_.stage1_levels(rec, small, "image.");
    const nn::Tensor& mask = n_.stage1.record(rec, levels, *obj.stage1, n_.arena);
    const auto prof = rec.profile();  // kept for the per-layer times below
    run_timed(n_.sched, rec, &res.times.gpu_stage1_ms);
    if (o_.profile) {  // summed per label (a layer name, or the kernel's)
      for (const auto& e : prof->entries) {
        auto it = std::find_if(res.stage1_layers_ms.begin(), res.stage1_layers_ms.end(), [&](const auto& x) { return x.first == e.label; });
        if (it == res.stage1_layers_ms.end()) res.stage1_layers_ms.push_back({e.label, e.ms});
        else it->second += e.ms;
      }
    }
    return nets::download_chw(n_.sched, mask);
  };
  res.mask = pass(o_.stage1_scale_for(depth), &res.mask_width, &res.mask_height);
  const double second_scale = o_.stage1_second_scale_for(depth);
  if (second_scale <= 0) return;
  using F = EstimatorOptions::Stage1Fuse;
  if (o_.stage1_fuse == F::Grow || o_.stage1_fuse == F::Frame) res.first_pass_mask = res.mask;
  std::vector<double> more{second_scale};
  if (const double third = o_.stage1_third_scale_for(depth); third > 0) more.push_back(third);
  for (size_t k = 0; k < more.size(); ++k) {  // pass k + 2, resampled to the first's size
    int w2 = 0, h2 = 0;
    const std::vector<float> map = pass(more[k], &w2, &h2);
    const std::vector<float> up = resize_bilinear(map, w2, h2, res.mask_width, res.mask_height);
    if (k == 1 && o_.stage1_third_grows_from > 0) {  // the third pass kept aside: it grows large components only
      res.grow_mask.resize(res.mask.size());
      for (size_t i = 0; i < res.mask.size(); ++i) res.grow_mask[i] = std::max(res.mask[i], up[i]);
      continue;
    }
    const float kept = float(k + 1) / float(k + 2);  // Mean: the running mean of the passes so far
    for (size_t i = 0; i < res.mask.size(); ++i)
      res.mask[i] = o_.stage1_fuse == F::Mean ? kept * res.mask[i] + (1 - kept) * up[i] : std::max(res.mask[i], up[i]);
  }
}

// The pixels of component c where the first pass's map is above the grow threshold (the
// threshold itself where growing is off), with their box and mean.
Component Estimator::first_pass_part(const Component& c, const EstimateResult& res) const {
  const float thr = o_.grow_threshold();
  Component p;
  p.x0 = res.mask_width, p.y0 = res.mask_height, p.x1 = p.y1 = -1;
  double sum = 0;
  for (int i : c.indices) {
    const float v = res.first_pass_mask[size_t(i)];
    if (v <= thr) continue;
    const int x = i % res.mask_width, y = i / res.mask_width;
    p.x0 = std::min(p.x0, x), p.y0 = std::min(p.y0, y), p.x1 = std::max(p.x1, x), p.y1 = std::max(p.y1, y);
    p.indices.push_back(i), sum += v;
  }
  p.pixels = int(p.indices.size());
  p.mean = p.pixels ? sum / p.pixels : 0;
  return p;
}

namespace {
// Stage-1 map `map`'s pixels `indices` (one component), 0 elsewhere, sampled into `crop`
// (x_map = (x + 0.5) / sx - 0.5): other instances' pixels do not describe this one.
std::vector<float> component_crop_mask(const std::vector<int>& indices, const std::vector<float>& map, const EstimateResult& res, const Crop& crop,
                                       double sx, double sy) {
  Crop cm = crop;
  cm.x0 = crop.x0 / sx, cm.y0 = crop.y0 / sy, cm.scale = crop.scale * sx;
  std::vector<float> only(map.size(), 0.0f);
  for (int i : indices) only[size_t(i)] = map[size_t(i)];
  return sample_crop(only, res.mask_width, res.mask_height, cm);
}
}  // namespace

// A component's square crop (side = bbox / crop_fill, as the bank frames its templates)
// and its own mask in the crop.
Estimator::Instance Estimator::crop_instance(const Component& c, const Image8& rgb, const EstimateResult& res, double enlarge, double angle) const {
  const int w1 = res.mask_width, h1 = res.mask_height;
  const double sx = double(rgb.width) / w1, sy = double(rgb.height) / h1;
  // Stage1Fuse::Frame: the box and mask from the first pass's pixels of the component.
  const Component part = o_.stage1_fuse == EstimatorOptions::Stage1Fuse::Frame && !res.first_pass_mask.empty()
                             ? first_pass_part(c, res)
                             : Component{};
  const bool framed_by_first = part.pixels >= std::max(1, o_.min_instance_pixels);
  const Component& f = framed_by_first ? part : c;
  const std::vector<float>& map = framed_by_first ? res.first_pass_mask : res.mask;
  Instance in;
  Estimate& e = in.estimate;
  e.bbox[0] = int(std::floor(f.x0 * sx)), e.bbox[1] = int(std::floor(f.y0 * sy));
  e.bbox[2] = int(std::ceil((f.x1 + 1) * sx)) - e.bbox[0], e.bbox[3] = int(std::ceil((f.y1 + 1) * sy)) - e.bbox[1];
  const double side = std::max(o_.min_crop_side, std::max(e.bbox[2], e.bbox[3]) / o_.crop_fill) * enlarge;
  e.crop = square_crop(e.bbox[0] + e.bbox[2] / 2.0 - 0.5, e.bbox[1] + e.bbox[3] / 2.0 - 0.5, side, T);
  if (angle != 0) {  // framed by the component's box in the turned crop's own axes
    e.crop = turned_crop(pixel_corners(f.indices, w1, sx, sy), angle, o_.crop_fill, o_.min_crop_side, T);
    e.crop = square_crop(e.crop.centre().x(), e.crop.centre().y(), e.crop.size / e.crop.scale * enlarge, T), e.crop.angle = angle;
  }
  in.patch = sample_crop(rgb, e.crop);
  e.crop_mask = component_crop_mask(f.indices, map, res, e.crop, sx, sy);
  e.stage1_pixels = c.indices;
  e.stage1_score = c.mean;
  return in;
}

Estimator::InstanceCrop Estimator::instance_crop(const Image8& rgb, const EstimateResult& res, const Estimate& e, double angle) const {
  if (e.stage1_pixels.empty()) throw std::invalid_argument("instance_crop: the estimate has no stage-1 pixels");
  Component c;  // e's component, as components() made it
  c.x0 = res.mask_width, c.y0 = res.mask_height, c.x1 = c.y1 = -1;
  for (int i : e.stage1_pixels) {
    const int x = i % res.mask_width, y = i / res.mask_width;
    c.x0 = std::min(c.x0, x), c.y0 = std::min(c.y0, y), c.x1 = std::max(c.x1, x), c.y1 = std::max(c.y1, y);
  }
  c.indices = e.stage1_pixels, c.pixels = int(c.indices.size()), c.mean = e.stage1_score;
  Instance in = crop_instance(c, rgb, res, 1.0, angle);
  return {in.estimate.crop, std::move(in.patch), std::move(in.estimate.crop_mask)};
}

std::optional<Estimator::Fit> Estimator::solve(const Estimate& base, const Image8& patch, const nets::Levels& levels, int ti, const std::vector<float>& sim,
                                               bool verify, const Intrinsics& K, int W, int H, const std::vector<float>* depth,
                                               const ObjectModel& obj, Verifier& verifier, EstimateResult& res) {
  Stopwatch t;
  if (!depth && (o_.rgb_pose == EstimatorOptions::RgbPose::Template || o_.rgb_pose == EstimatorOptions::RgbPose::Aligned)) {
    Estimate h = base;
    h.template_index = ti;
    h.template_rotation = in_plane_turn(base.crop.angle, obj.bank.views[size_t(ti)].pose.R);
    h.similarity = sim[size_t(ti)];
    double align_score = 0;
    const pose::PoseResult r = place_template(obj.bank_template(n_, size_t(ti)), base, patch, K, &align_score);
    res.times.stage4 += t.seconds();
    if (!r.ok) return std::nullopt;
    h.pose = r.pose;
    double score = std::max(0.0, h.similarity);
    if (verify && o_.rgb_pose == EstimatorOptions::RgbPose::Aligned && o_.rgb_alignment_verify) score *= std::max(0.0, align_score);
    if (verify && o_.rgb_silhouette) score *= verifier.silhouette_fit(h.pose, K, W, H, res, base.crop);
    std::optional<double> edge_free;
    if (verify && o_.rgb_edge_verify) edge_free = score, score *= verifier.outline_fit(grads_, h.pose, K);
    return Fit{score, std::move(h), edge_free};
  }
  const PixelMatch pmt = match_pixels(patch, base.crop_mask, levels, obj, ti, &res.times.gpu_stage3_ms);
  Estimate h = base;
  h.template_index = ti;
  h.template_rotation = in_plane_turn(base.crop.angle, obj.bank.views[size_t(ti)].pose.R);
  h.similarity = sim[size_t(ti)];
  Correspondences c = decode_correspondences(pmt.matches, *pmt.templ, base.crop);
  h.points2d = std::move(c.image), h.points3d = std::move(c.model);
  h.matches = int(h.points2d.size());
  res.times.stage3 += t.seconds();
  t.restart();
  const double d = obj.mesh.diameter;
  double score = 0;
  if (depth) {  // Kabsch on back-projected depth
    std::vector<Eigen::Vector3d> src, dst;
    for (size_t i = 0; i < h.points2d.size(); ++i) {
      const int x = int(std::lround(h.points2d[i].x())), y = int(std::lround(h.points2d[i].y()));
      if (x < 0 || y < 0 || x >= W || y >= H) continue;
      const float z = (*depth)[size_t(y) * W + x];
      if (z <= 0) continue;
      src.push_back(h.points3d[i]);
      dst.push_back(K.unproject(h.points2d[i].x(), h.points2d[i].y(), z));
    }
    pose::KabschOptions ko;
    ko.inlier_mm = o_.kabsch_inlier_d * d;
    const pose::PoseResult r = src.size() >= 3 ? pose::kabsch_ransac(src, dst, ko) : pose::PoseResult{};
    res.times.stage4 += t.seconds();
    if (!r.ok) return std::nullopt;
    h.pose = r.pose, h.inliers = int(r.inliers.size());
    score = verify ? verifier.depth_fit(h.pose, K, W, H, *depth, o_.depth_fit_d * d) : r.score;
  } else {
    pose::PnpOptions po = o_.pnp;
    po.reprojection_px = std::max(o_.pnp.reprojection_px, o_.pnp_template_px / base.crop.scale);
    pose::PoseResult r;
    if (o_.rgb_pose == EstimatorOptions::RgbPose::Guided) {
      const pose::PoseResult guide = template_pose(obj.bank_template(n_, size_t(ti)), base.crop, K);
      if (!guide.ok) return std::nullopt;
      r = guided_pnp(h.points3d, h.points2d, guide, o_.guided_window_px / base.crop.scale, K, po);
    } else {
      r = h.matches >= 6 ? pose::solve_pnp_ransac(h.points3d, h.points2d, K, po) : pose::PoseResult{};
    }
    res.times.stage4 += t.seconds();
    if (!r.ok) return std::nullopt;
    h.pose = r.pose, h.inliers = int(r.inliers.size());
    score = double(h.inliers) / std::max(1, h.matches) * std::sqrt(double(h.inliers));  // share and support
    if (verify && o_.rgb_silhouette) score *= verifier.silhouette_fit(h.pose, K, W, H, res, base.crop);
    // (The instance's score carries the inlier share here, not this fit: nothing to keep apart.)
    if (verify && o_.rgb_edge_verify) score *= verifier.outline_fit(grads_, h.pose, K);
  }
  return Fit{score, std::move(h)};
}

pose::PoseResult Estimator::place_template(const BankTemplate& bt, const Estimate& base, const Image8& patch, const Intrinsics& K,
                                           double* align_score, bool centred) const {
  std::optional<nets::GridAlignment> al;
  if (o_.rgb_pose == EstimatorOptions::RgbPose::Aligned) {
    if (!n_.matcher)
      throw std::invalid_argument("the aligned template pose (the RGB default) needs the pretrained extractor (Networks' pretrained_path); "
                                  "without it ask for the template pose (EstimatorOptions::RgbPose::Template, --rgb-pose template)");
    al.emplace();
    n_.matcher->match(patch, bt.rgb, bt.mask, base.crop_mask, &*al, centred);
    if (align_score) *align_score = al->score;
  }
  return template_pose(bt, base.crop, K, al ? &*al : nullptr);
}

void Estimator::refine_view_of(Estimate& best, const std::vector<float>& query, const Image8& patch, const Intrinsics& K,
                               const ObjectModel& obj, EstimateResult& res) {
  const Stopwatch t;
  ViewRefineOptions vo;
  vo.rounds = o_.view_refine_rounds;
  vo.inplane_divisions = o_.query_rotations_for(obj.bank.options.inplane);
  const RefinedView rv = refine_view(n_, obj, query, obj.bank.views[size_t(best.template_index)], vo);
  if (rv.similarity > rv.start_similarity) {
    const pose::PoseResult r = place_template(rv.maps, best, patch, K, nullptr, o_.rgb_final_centred);
    if (r.ok) best.pose = r.pose, best.template_rotation = in_plane_turn(best.crop.angle, rv.view.pose.R), best.template_rgb = rv.maps.rgb;
  }
  res.times.stage2 += t.seconds();
}

// ICP from each of the best few hypotheses, then verify again: a hypothesis a few degrees
// off fits worse than a wrong one before ICP, and better after.
void Estimator::refine_icp(std::vector<Fit>& fits, const Estimate& base, const Intrinsics& K, int W, int H, const std::vector<float>& depth,
                           const ObjectModel& obj, Verifier& verifier) const {
  std::vector<Eigen::Vector3d> pts, normals, model;
  std::vector<float> crop_depth(depth.size(), 0.0f);
  // The observed surface near the instance only (its bbox, grown).
  const int gx = int(base.bbox[2] * o_.icp_region_grow), gy = int(base.bbox[3] * o_.icp_region_grow);
  for (int y = std::max(0, base.bbox[1] - gy); y < std::min(H, base.bbox[1] + base.bbox[3] + gy); ++y)
    for (int x = std::max(0, base.bbox[0] - gx); x < std::min(W, base.bbox[0] + base.bbox[2] + gx); ++x)
      crop_depth[size_t(y) * W + x] = depth[size_t(y) * W + x];
  pose::depth_to_cloud(crop_depth, W, H, K, &pts, &normals);
  const size_t step = std::max<size_t>(1, obj.mesh.positions.size() / size_t(std::max(1, o_.icp_model_points)));
  for (size_t i = 0; i < obj.mesh.positions.size(); i += step) model.push_back(obj.mesh.positions[i].cast<double>());
  pose::IcpOptions io;
  io.max_distance_mm = o_.icp_max_distance_d * obj.mesh.diameter;
  for (size_t k = 0; k < std::min(fits.size(), size_t(std::max(1, o_.icp_hypotheses))); ++k) {
    const pose::PoseResult r = pose::icp_point_to_plane(model, fits[k].estimate.pose, pts, normals, io);
    if (r.ok) fits[k].estimate.pose = r.pose;
    fits[k].score = verifier.depth_fit(fits[k].estimate.pose, K, W, H, depth, o_.depth_fit_d * obj.mesh.diameter);
  }
  std::stable_sort(fits.begin(), fits.end(), [](const Fit& a, const Fit& b) { return a.score > b.score; });
}

// Stages 2-4 for one instance: stage 2 on each candidate crop, the one whose best template
// matches best kept; its top templates through stages 3-4, best fit first. Nothing where no
// hypothesis gives a pose.
std::optional<Estimator::Solved> Estimator::solve_instance(std::vector<Instance> cands, const Intrinsics& K, int W, int H,
                                                           const std::vector<float>* depth, const ObjectModel& obj, Verifier& verifier,
                                                           EstimateResult& res) {
  Stopwatch t;
  size_t best_k = 0;
  PatchMatch pm;
  const bool batched = cands.size() > 1 && o_.stage2 == EstimatorOptions::Stage2::PretrainedCells;
  if (cands.size() > 1) {
    std::vector<std::vector<float>> sims;
    std::vector<float> queries;
    if (batched) {  // every candidate in one batch
      std::vector<Image8> patches;
      std::vector<std::vector<float>> masks;
      for (const Instance& k : cands) patches.push_back(k.patch), masks.push_back(k.estimate.crop_mask);
      sims = cell_similarities(patches, masks, obj, &res.times.gpu_stage2_ms, &queries);
    } else {
      for (const Instance& k : cands) sims.push_back(match_templates(k.patch, k.estimate.crop_mask, obj, &res.times.gpu_stage2_ms).similarities);
    }
    double best_sim = -1e30;
    for (size_t k = 0; k < sims.size(); ++k) {
      const double top = sims[k].empty() ? -1e30 : *std::max_element(sims[k].begin(), sims[k].end());
      if (top > best_sim) best_sim = top, best_k = k;
    }
    if (batched) {  // the winner's similarities and query from the batch
      const size_t dim = queries.size() / cands.size();
      pm.similarities = std::move(sims[best_k]);
      pm.query.assign(queries.begin() + long(best_k * dim), queries.begin() + long((best_k + 1) * dim));
    }
  }
  Solved s{std::move(cands[best_k]), {}, {}, false};
  // The patch features (stage 3's) live in the arena until the next match: the winner's
  // are made last. One candidate, or trained stage 2: matched on its own.
  if (batched) pm.levels = patch_levels(s.instance.patch, &res.times.gpu_stage2_ms);
  else pm = match_templates(s.instance.patch, s.instance.estimate.crop_mask, obj, &res.times.gpu_stage2_ms);
  const std::vector<int> hyps = top_templates(pm.similarities, obj.bank, o_.hypotheses_for(depth != nullptr), o_.suppression_deg);
  res.times.stage2 += t.seconds();
  // With depth, hypotheses are ranked by how well the rendered model fits the depth map
  // (several hypotheses or ICP); a single one keeps Kabsch's own inlier score. Without,
  // by PnP's inliers, times the silhouette's fit to stage 1's mask where asked.
  s.verified = depth ? hyps.size() > 1 || o_.icp : hyps.size() > 1 && (o_.rgb_silhouette || o_.rgb_alignment_verify || o_.rgb_edge_verify);
  for (int ti : hyps)  // stages 3-4 per hypothesis
    if (auto f = solve(s.instance.estimate, s.instance.patch, pm.levels, ti, pm.similarities, s.verified, K, W, H, depth, obj, verifier, res))
      s.fits.push_back(std::move(*f));
  if (s.fits.empty()) return std::nullopt;
  std::stable_sort(s.fits.begin(), s.fits.end(), [](const Fit& a, const Fit& b) { return a.score > b.score; });
  s.query = std::move(pm.query);
  return s;
}

std::vector<Estimator::Instance> Estimator::reframed_instances(const Instance& in, const Pose& pose, const Intrinsics& K, const Image8& rgb,
                                                               const EstimateResult& res, const ObjectModel& obj, Verifier& verifier) const {
  const std::optional<Crop> frame = pose_crop(obj.mesh, pose, K, 0.0, o_.crop_fill, o_.min_crop_side, T, o_.reframe_model_points);
  if (!frame) return {};
  // A frame off the image, or larger than it several times over, shows nothing of it.
  const double side = frame->size / frame->scale, W = rgb.width, H = rgb.height;
  if (frame->x0 + side < 0 || frame->y0 + side < 0 || frame->x0 > W || frame->y0 > H || side > 4 * std::max(W, H)) return {};
  const double sx = W / res.mask_width, sy = H / res.mask_height;
  // The object's pixels: stage 1's, and with ReframeMask::Silhouette also the model's at the pose.
  const std::vector<float> sil =
      o_.reframe_mask == EstimatorOptions::ReframeMask::Silhouette ? verifier.silhouette(pose, K, rgb.width, rgb.height) : std::vector<float>{};
  std::vector<Instance> out;
  for (double angle : query_angles(obj)) {
    Instance k;
    k.estimate = in.estimate;
    k.estimate.crop = angle == 0 ? *frame : *pose_crop(obj.mesh, pose, K, angle, o_.crop_fill, o_.min_crop_side, T, o_.reframe_model_points);
    k.patch = sample_crop(rgb, k.estimate.crop);
    k.estimate.crop_mask = component_crop_mask(in.estimate.stage1_pixels, res.mask, res, k.estimate.crop, sx, sy);
    if (!sil.empty()) {
      const std::vector<float> m = sample_crop(sil, rgb.width, rgb.height, k.estimate.crop);
      for (size_t i = 0; i < m.size(); ++i) k.estimate.crop_mask[i] = std::max(k.estimate.crop_mask[i], m[i]);
    }
    out.push_back(std::move(k));
  }
  return out;
}

std::vector<Component> Estimator::stage1_components(EstimateResult& res) const {
  const bool seeded = o_.stage1_fuse == EstimatorOptions::Stage1Fuse::Grow && !res.first_pass_mask.empty();
  std::vector<Component> comps = components(res.mask, res.mask_width, res.mask_height, o_.mask_threshold, o_.mask_grow_threshold,
                                            seeded ? &res.first_pass_mask : nullptr);
  if (!res.grow_mask.empty())
    comps = grow_large_components(comps, res.mask, res.grow_mask, res.mask_width, res.mask_height, o_.mask_threshold, o_.mask_grow_threshold,
                                  int(std::ceil(o_.stage1_third_grows_from)));  // the map's cells are the first pass's input pixels
  return comps;
}

int Estimator::complete_component(Component& c, const Image8& rgb, bool depth, EstimateResult& res) const {
  const double window = o_.complete_window_for(depth);
  if (window <= 0) return 0;
  const Stopwatch t;  // counts as stage 1
  const float free_below = o_.grow_threshold();  // cells at or below it are no component's
  ColourCompletion cc = o_.colour_completion;
  cc.window = window;
  Completed k = complete_by_colour(c, rgb, res.mask, res.mask_width, res.mask_height, free_below, cc);
  // The joined cells take the seed threshold's value (above free_below, where hysteresis is
  // off too): c's crop mask and the overlays show them, and no later completion takes them.
  const float joined_value = std::max(o_.mask_threshold, std::nextafter(free_below, 1.0f));
  for (size_t j = size_t(c.pixels); j < k.component.indices.size(); ++j) res.mask[size_t(k.component.indices[j])] = joined_value;
  c = std::move(k.component);
  res.times.stage1 += t.seconds();
  return k.joined;
}

// The contour refinement's view of the object (its box and renders at a pose).
ContourModel Estimator::contour_model(const ObjectModel& obj, const Intrinsics& K, const Image8& rgb, Verifier& verifier) {
  ContourModel m;
  m.box = [&obj, K, w = rgb.width, h = rgb.height](const Pose& p) { return pose_box(obj.mesh, p, K, w, h); };
  m.render = [&verifier](const Pose& p, const Intrinsics& k, int w, int h) { return verifier.render(p, k, w, h); };
  m.diameter = obj.mesh.diameter;
  return m;
}

void Estimator::finish_pose(Estimate& e, const Solved& s, bool template_fit, const Intrinsics& K, const Image8& rgb, bool depth,
                            const ObjectModel& obj, Verifier& verifier, EstimateResult& res) {
  Stopwatch t;
  // The template placed once more, on centred cosines: after every choice, so that
  // reframing and ranking stay the plain alignment's (EstimatorOptions::rgb_final_centred).
  if (template_fit && o_.rgb_final_centred && o_.rgb_pose == EstimatorOptions::RgbPose::Aligned && e.template_index >= 0) {
    const pose::PoseResult r = place_template(obj.bank_template(n_, size_t(e.template_index)), e, s.instance.patch, K, nullptr, true);
    if (r.ok) e.pose = r.pose;
    res.times.stage4 += t.seconds();
  }
  if (template_fit && o_.view_refine_rounds > 0 && !s.query.empty() && e.template_index >= 0)
    refine_view_of(e, s.query, s.instance.patch, K, obj, res);
  if (template_fit) e.pose.t *= o_.rgb_distance_scale;  // last, so that reframing and view refinement see the pose as placed
  if (!depth && o_.contour.levels > 0) {  // after every placement: it moves the pose only
    t.restart();
    const ContourRefinement r = refine_on_contour(rgb, K, e.pose, contour_model(obj, K, rgb, verifier), o_.contour);
    e.pose = r.pose, e.contour_refined = r.kept;
    res.times.stage4 += t.seconds();
  }
}

Estimate Estimator::finish_estimate(Solved& s, double fit, bool template_fit, const Intrinsics& K, const Image8& rgb, bool depth,
                                    const ObjectModel& obj, Verifier& verifier, EstimateResult& res) {
  size_t chosen = 0;
  double region = 0;
  if (!depth && template_fit && o_.rgb_region_verify && s.verified && s.fits.size() > 1) {
    std::vector<Pose> poses;
    for (Fit& f : s.fits) {
      finish_pose(f.estimate, s, template_fit, K, rgb, depth, obj, verifier, res);
      poses.push_back(f.estimate.pose);
    }
    const Stopwatch t;
    const std::vector<double> r = region_fits(rgb, K, poses, contour_model(obj, K, rgb, verifier), o_.contour);
    for (size_t k = 1; k < s.fits.size(); ++k)
      if (s.fits[k].score * r[k] > s.fits[chosen].score * r[chosen]) chosen = k;
    region = r[chosen];
    res.times.stage4 += t.seconds();
  } else {
    finish_pose(s.fits.front().estimate, s, template_fit, K, rgb, depth, obj, verifier, res);
  }
  Estimate best = std::move(s.fits[chosen].estimate);
  best.region_fit = region;
  Stopwatch t;  // the colours (the object's rendered on first use) count as stage 2
  best.colour = colour_agreement(obj.colours(n_), region_colours(rgb, best.stage1_pixels, res.mask_width, res.mask_height));
  res.times.stage2 += t.seconds();
  best.score = instance_score(o_, best.stage1_score, fit, best.colour, best.stage1_rank, depth);
  // For overlays: the bank's template, unless view refinement left the refined view's.
  if (best.template_index >= 0 && best.template_rgb.pixels.empty()) best.template_rgb = obj.bank_template(n_, size_t(best.template_index)).rgb;
  t.restart();  // the outline's check of the final pose counts as stage 4
  best.edge_fit = verifier.outline_fit(grads_, best.pose, K);
  res.times.stage4 += t.seconds();
  const std::array<int, 4> pb = pose_box(obj.mesh, best.pose, K, rgb.width, rgb.height);
  std::copy(pb.begin(), pb.end(), best.pose_bbox);
  t.restart();  // as the outline's check
  const std::array<int, 4> vb =
      visible_box(rgb, K, best.pose, contour_model(obj, K, rgb, verifier), instance_mask(res, best, rgb.width, rgb.height), o_.contour);
  std::copy(vb.begin(), vb.end(), best.visible_bbox);
  res.times.stage4 += t.seconds();
  return best;
}

EstimateResult Estimator::estimate(const Image8& rgb, const Intrinsics& K, const std::vector<float>* depth, const ObjectModel& obj) {
  const Stopwatch t_start;
  const int W = rgb.width, H = rgb.height;
  if (W < 32 || H < 32 || rgb.channels < 3) throw std::invalid_argument("estimate: need an RGB image of at least 32x32");
  check_intrinsics(K, W, H);
  if (depth && depth->size() != size_t(W) * H)
    throw std::invalid_argument("estimate: the depth map has " + std::to_string(depth->size()) + " pixels, the image " +
                                std::to_string(W) + "x" + std::to_string(H));
  EstimateResult res;
  Stopwatch t;
  grads_ = image_gradients(rgb);
  run_stage1(rgb, depth != nullptr, obj, res);
  res.times.stage1 = t.seconds();

  Verifier verifier(n_, obj.mesh);
  int instances = 0;
  const std::vector<Component> comps = stage1_components(res);
  std::vector<bool> used(comps.size(), false);  // taken into an earlier instance's union (merge_gap)
  for (size_t ci = 0; ci < comps.size(); ++ci) {
    if (comps[ci].pixels < o_.min_instance_pixels || instances >= o_.max_instances) break;
    if (used[ci]) continue;
    ++instances;
    Component c = comps[ci];
    const int completed = complete_component(c, rgb, depth != nullptr, res);  // cells the colour completion joined to c
    t.restart();  // cutting the crops counts as stage 2
    const std::vector<double> scales = o_.crop_scales.empty() ? std::vector<double>{1.0} : o_.crop_scales;
    const auto crops_of = [&](const Component& comp) {  // stage 2 on the crop (enlarged, turned) whose best template matches best
      std::vector<Instance> cands;
      for (double scale : scales)
        for (double angle : query_angles(obj)) {
          cands.push_back(crop_instance(comp, rgb, res, scale, angle));
          cands.back().estimate.stage1_rank = instances - 1;
          cands.back().estimate.stage1_completed = completed;
        }
      return cands;
    };
    std::vector<Instance> cands = crops_of(c);
    std::vector<size_t> near;  // c's fragments (merge_gap)
    if (const double gap = o_.merge_gap_for(depth != nullptr); gap > 0)
      for (size_t j = ci + 1; j < comps.size() && comps[j].pixels >= o_.min_instance_pixels; ++j)
        if (!used[j] && box_gap(c, comps[j]) <= gap * std::max(c.x1 - c.x0 + 1, c.y1 - c.y0 + 1)) near.push_back(j);
    // The fit an instance's pose was chosen by, which its score carries: the verification's
    // (with depth, where verified), a template pose's similarity (times the alignment's or
    // the silhouette's, where verified: it has no matches to count inliers of, so instances
    // of one object still rank), else the inlier share of its matches.
    const bool template_fit = !depth && (o_.rgb_pose == EstimatorOptions::RgbPose::Template || o_.rgb_pose == EstimatorOptions::RgbPose::Aligned);
    const auto fit_of = [&](const Solved& x) {
      const Estimate& b = x.fits.front().estimate;
      return (depth && x.verified) || template_fit ? x.fits.front().score : double(b.inliers) / std::max(1, b.matches);
    };
    // x beats y: solved, and y not, or its fit higher (fits compare only when measured alike:
    // suppression can leave one hypothesis unverified).
    const auto better = [&](const std::optional<Solved>& x, const std::optional<Solved>& y) {
      return x && (!y || (x->verified == y->verified && fit_of(*x) > fit_of(*y)));
    };
    // Stages 2-4 on a set of candidate crops, ICP included: crops compare by their final fit.
    const auto solve_crops = [&](std::vector<Instance> crops) {
      std::optional<Solved> x = solve_instance(std::move(crops), K, W, H, depth, obj, verifier, res);
      if (x && depth && o_.icp) {
        t.restart();
        refine_icp(x->fits, x->instance.estimate, K, W, H, *depth, obj, verifier);
        res.times.stage4 += t.seconds();
      }
      return x;
    };
    res.times.stage2 += t.seconds();
    std::optional<Solved> s = solve_crops(std::move(cands));
    if (!near.empty()) {  // c with its fragments, kept where it fits better
      t.restart();
      std::vector<const Component*> parts;
      for (size_t j : near) parts.push_back(&comps[j]);
      std::vector<Instance> whole = crops_of(merge_components(c, parts));
      for (Instance& k : whole) k.estimate.stage1_parts = int(parts.size()) + 1;
      res.times.stage2 += t.seconds();
      std::optional<Solved> u = solve_crops(std::move(whole));
      if (better(u, s)) {
        s = std::move(u);
        for (size_t j : near) used[j] = true;
      }
    }
    if (!s) continue;
    // Framed again where the pose puts the model, while the new crop's fit beats the last.
    for (int round = 0, rounds = o_.reframe_rounds_for(depth != nullptr); round < rounds; ++round) {
      t.restart();
      std::vector<Instance> again = reframed_instances(s->instance, s->fits.front().estimate.pose, K, rgb, res, obj, verifier);
      res.times.stage2 += t.seconds();
      if (again.empty()) break;
      std::optional<Solved> r = solve_crops(std::move(again));
      if (!better(r, s)) break;
      s = std::move(r);
    }
    const double fit = s->fits.front().edge_free ? *s->fits.front().edge_free : fit_of(*s);
    res.estimates.push_back(finish_estimate(*s, fit, template_fit, K, rgb, depth != nullptr, obj, verifier, res));
  }
  std::sort(res.estimates.begin(), res.estimates.end(), [](const Estimate& a, const Estimate& b) { return a.score > b.score; });
  res.times.total = t_start.seconds();
  return res;
}

}  // namespace osop::pipeline
