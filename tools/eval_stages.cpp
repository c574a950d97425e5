// osop eval-stages: held-out metrics of each network stage on a BOP split, each stage fed
// the ground truth of the stages before it (the paper's table 4 / ablation protocol):
//   stage 1  pixel precision / recall / IoU of the mask (> 0.5) against the target's
//            visible mask, rendered from the GT poses with every GT object as occluder;
//   stage 2  on the GT-mask crop, the rotation error of the best template (after undoing
//            the off-axis viewing rotation of the crop): median and share under 15 deg;
//   stage 3  on the GT crop with the template closest in rotation, the share of visible
//            object pixels whose predicted template pixel lies within 2 pixels of the one
//            showing the closest 3D point.
#include "eval_stages.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <map>

#include "eval/detection.hpp"
#include "io/bop.hpp"
#include "io/bop_split.hpp"
#include "io/image.hpp"
#include "io/progress.hpp"
#include "kernels/gemm.hpp"
#include "nets/mobilenet_v2.hpp"
#include "nets/pretrained_cells.hpp"
#include "nn/tflite.hpp"
#include "pipeline/estimator.hpp"
#include "pipeline/image_ops.hpp"
#include "pipeline/view_refinement.hpp"
#include "pose/kdtree.hpp"
#include "render/rasterizer.hpp"
#include "vk/context.hpp"
#include "vk/recorder.hpp"
#include "vk/scheduler.hpp"

namespace osop::cli {

namespace fs = std::filesystem;
namespace {

constexpr int T = nets::kTemplateSize;

// The rotation that turns the viewing ray through `p` (camera frame) onto the optical axis.
Eigen::Matrix3d centring_rotation(const Eigen::Vector3d& p) {
  return Eigen::Quaterniond::FromTwoVectors(p.normalized(), Eigen::Vector3d::UnitZ()).toRotationMatrix();
}

// ---- the stage-2 floors: descriptors every trained stage 2 must beat -----------------------

void normalise(std::vector<float>& v) {
  double n = 0;
  for (float x : v) n += double(x) * x;
  const float s = n > 0 ? float(1 / std::sqrt(n)) : 0.f;
  for (float& x : v) x *= s;
}

// Grey pixels 2x2-averaged to 32 x 32, unit length (a cosine).
std::vector<float> raw_pixels(const Image8& img) {
  const std::vector<float> g = pipeline::grey_levels(img);
  const int w = img.width / 2, h = img.height / 2;
  std::vector<float> v(size_t(w) * h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      v[size_t(y) * w + x] = g[size_t(2 * y) * img.width + 2 * x] + g[size_t(2 * y) * img.width + 2 * x + 1] +
                             g[size_t(2 * y + 1) * img.width + 2 * x] + g[size_t(2 * y + 1) * img.width + 2 * x + 1];
  normalise(v);
  return v;
}

// HOG: 8 x 8 cells of 9 unsigned orientation bins (central differences, magnitude
// weighted), each cell L2-normalised, the whole unit length.
std::vector<float> hog(const Image8& img) {
  const std::vector<float> g = pipeline::grey_levels(img);
  const int W = img.width, H = img.height, C = 8, bins = 9;
  std::vector<float> v(size_t(C) * C * bins, 0.f);
  for (int y = 1; y < H - 1; ++y)
    for (int x = 1; x < W - 1; ++x) {
      const float gx = g[size_t(y) * W + x + 1] - g[size_t(y) * W + x - 1], gy = g[size_t(y + 1) * W + x] - g[size_t(y - 1) * W + x];
      const float mag = std::sqrt(gx * gx + gy * gy);
      if (mag == 0) continue;
      double ang = std::atan2(gy, gx);
      if (ang < 0) ang += M_PI;
      const int b = std::min(bins - 1, int(ang / M_PI * bins));
      v[(size_t(y * C / H) * C + x * C / W) * bins + b] += mag;
    }
  for (int c = 0; c < C * C; ++c) {
    double n = 0;
    for (int b = 0; b < bins; ++b) n += double(v[size_t(c) * bins + b]) * v[size_t(c) * bins + b];
    for (int b = 0; b < bins; ++b) v[size_t(c) * bins + b] *= n > 0 ? float(1 / std::sqrt(n)) : 0.f;
  }
  normalise(v);
  return v;
}

// The crop with everything outside the mask (64 x 64 in [0, 1]) black, as templates are.
Image8 masked(const Image8& img, const std::vector<float>& mask) {
  Image8 out = img;
  for (size_t p = 0; p < mask.size(); ++p)
    if (mask[p] < 0.5f)
      for (int c = 0; c < img.channels; ++c) out.pixels[p * img.channels + c] = 0;
  return out;
}

struct Floor {
  std::string name;
  std::function<std::vector<float>(const std::vector<Image8>&)> describe;  // rows of dim floats
  std::map<int, std::vector<float>> bank;  // object -> every template's descriptor
  std::vector<double> errors[2];           // background left in, ground-truth mask applied
  const nets::PretrainedCells* template_masked = nullptr;  // these cells, each template's weighted by its mask (nets::weight_cells)
  // The templates' descriptors where they differ from the query's (the cell head weights the
  // query's cells only); empty: `describe`.
  std::function<std::vector<float>(const std::vector<Image8>&)> describe_bank = {};
};

std::function<std::vector<float>(const std::vector<Image8>&)> per_image(std::vector<float> (*f)(const Image8&)) {
  return [f](const std::vector<Image8>& imgs) {
    std::vector<float> out;
    for (const auto& i : imgs) {
      const auto v = f(i);
      out.insert(out.end(), v.begin(), v.end());
    }
    return out;
  };
}

// Lower quartile, median, upper quartile (v[n / 4], v[n / 2], v[3n / 4] sorted); zeros when empty.
std::array<double, 3> quartiles(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? std::array<double, 3>{0, 0, 0} : std::array<double, 3>{v[v.size() / 4], v[v.size() / 2], v[v.size() * 3 / 4]};
}

size_t best_row(const std::vector<float>& bank, const std::vector<float>& q) {
  const size_t dim = q.size(), n = bank.size() / dim;
  size_t best = 0;
  double bs = -1e30;
  for (size_t i = 0; i < n; ++i) {
    double s = 0;
    for (size_t d = 0; d < dim; ++d) s += double(bank[i * dim + d]) * q[d];
    if (s > bs) bs = s, best = i;
  }
  return best;
}

// A map in one crop's pixels resampled into another crop's (bilinear; 0 outside): `to`
// expressed in `from`'s pixels, sampled as sample_crop samples an image.
std::vector<float> recrop(const std::vector<float>& m, const pipeline::Crop& from, const pipeline::Crop& to) {
  const Eigen::Vector2d c = from.from_image(to.centre());  // `to` in `from`'s pixels: same centre, relative scale and turn
  pipeline::Crop rel = pipeline::square_crop(c.x(), c.y(), to.size * from.scale / to.scale, to.size);
  rel.angle = to.angle - from.angle;
  return pipeline::sample_crop(m, from.size, from.size, rel);
}

struct Summary {
  double median = 0, under15 = 0, under30 = 0;
};
Summary summarise(std::vector<double> e) {
  Summary s;
  if (e.empty()) return s;
  std::sort(e.begin(), e.end());
  s.median = e[e.size() / 2];
  s.under15 = 100.0 * double(std::count_if(e.begin(), e.end(), [](double x) { return x < 15; })) / e.size();
  s.under30 = 100.0 * double(std::count_if(e.begin(), e.end(), [](double x) { return x < 30; })) / e.size();
  return s;
}

}  // namespace

int cmd_eval_stages(const EvalStagesArgs& a) {
  {  // the settings it shares with the estimator, checked as the estimator's are (RGB)
    ModelArgs m;
    m.views = a.views, m.inplane = a.inplane, m.query_rotations = a.query_rotations, m.refine_view = a.refine_view;
    m.reframe = a.reframe;
    m.mask_grow = a.mask_grow, m.stage1_scale = a.stage1_scale, m.stage1_second_scale = a.stage1_second_scale;
    m.stage1_third_scale = a.stage1_third_scale, m.stage1_fuse = a.stage1_fuse, m.stage1_third_grows_from = a.stage1_third_grows_from;
    check_model_args(m);
  }
  const fs::path root(a.dataset);
  const auto targets = bop::load_targets(a.targets.empty() ? (root / "test_targets_bop19.json").string() : a.targets);
  vk::Context ctx;
  vk::Scheduler sched(ctx);
  // Stage 1 as the estimator runs it (on the shipped pretrained extractor unless --stage1 scratch).
  pipeline::Networks nets(ctx, sched, a.weights.empty() ? default_weights() : a.weights, a.stage1 == "scratch" ? "" : default_pretrained(),
                          stage1_choice(a.stage1));
  if (nets.cells) {  // the untrained stage 3 as asked for
    nets::PretrainedMatchOptions mo;
    mo.blocks = a.stage3_blocks, mo.radius = a.stage3_radius, mo.align = !a.stage3_no_align, mo.local_radius = a.stage3_local_radius;
    mo.align_centred = a.stage3_align_centred;
    nets.matcher = std::make_unique<nets::PretrainedMatcher>(ctx, sched, nets.cells->network(), mo);
  }
  std::printf("stage 1 on %s features\n", nets.stage1.features() == nets::Stage1Features::Pretrained ? "pretrained MobileNetV2" : "osop's backbone");
  Rasterizer raster(ctx, sched);
  // The floors of stage 2: raw pixels, HOG and untrained pretrained cells, each framed
  // exactly as osop's stage 2 is (the same crop, the same bank).
  std::vector<Floor> floors;
  if (!a.no_floors) {
    floors.push_back({"raw grey pixels 32x32", per_image(raw_pixels), {}, {}});
    floors.push_back({"HOG 8x8 cells x 9 bins", per_image(hog), {}, {}});
  }
  const std::string pretrained = !a.pretrained.empty() ? a.pretrained : std::string(OSOP_SHARED_DATA) + "/pretrained/mobilenet_v2_1.0_224_quant.tflite";
  std::unique_ptr<nets::PretrainedCells> cells;
  if (!a.no_floors && fs::exists(pretrained)) {
    nets::PretrainedCellsOptions po;
    po.input = a.cells_input;
    const nn::WeightFile w = nets::import_mobilenet_v2(nn::tflite::load(pretrained), po.block + 1);
    cells = std::make_unique<nets::PretrainedCells>(ctx, sched, w, po);
    floors.push_back({"pretrained MobileNetV2 block " + std::to_string(po.block) + ", 8x8 cells (untrained, " + std::to_string(po.input) + "^2)",
                      [&](const std::vector<Image8>& imgs) { return cells->describe(imgs); }, {}, {}});
    floors.push_back({"  the same, each template's cells weighted by its mask", [&](const std::vector<Image8>& imgs) { return cells->describe(imgs); },
                      {}, {}, cells.get()});
  } else if (!a.no_floors) {
    std::fprintf(stderr, "eval-stages: %s is absent: no pretrained-cells row\n", pretrained.c_str());
  }
  // The estimator's own cells (128^2, template-weighted) with and without the trained cell
  // head (osop-train stage2m): the as-run row below already measures the variant the objects
  // are loaded with (--cells-head), so only the other one is a floor row here (each floor
  // describes every template of every object again).
  const bool headed = a.cells_head == "trained";
  if (nets.cells && headed && !a.no_floors) {  // the untrained cells the head is measured against
    nets::PretrainedCells& c = *nets.cells;
    floors.push_back({"  the estimator's cells (" + std::to_string(c.options().input) + "^2, untrained), template-weighted",
                      [&c](const std::vector<Image8>& imgs) { return c.describe(imgs); }, {}, {}, nets.cells.get()});
  }
  if (nets.cells && nets.cell_head && !headed && !a.no_floors) {  // what training would add
    nets::PretrainedCells& c = *nets.cells;
    const nets::CellHead& h = *nets.cell_head;
    const int C = c.options().cells;
    floors.push_back({"  trained cell head on the cells (" + std::to_string(c.options().input) + "^2), template-weighted",
                      [&c, &h, C](const std::vector<Image8>& imgs) {
                        std::vector<float> d = c.describe(imgs);
                        for (size_t i = 0; i < imgs.size(); ++i) h.project_query(d.data() + i * size_t(c.dim()), C);
                        return d;
                      },
                      {}, {}, nets.cells.get(),
                      [&c, &h, C](const std::vector<Image8>& imgs) {
                        std::vector<float> d = c.describe(imgs);
                        h.project(d.data(), imgs.size(), C);
                        return d;
                      }});
  }
  const auto model_file = [&](int obj_id) {
    return a.from_source ? bop::source_model_path(a.dataset, obj_id) : bop::model_path(a.dataset, obj_id);
  };
  std::map<int, std::unique_ptr<pipeline::ObjectModel>> objs;
  std::map<int, int> raster_ids;
  std::map<int, bop::Scene> scenes;
  double tp = 0, fp = 0, fn = 0;
  std::vector<double> rot_errors, stage1_crop_errors;
  // Stage 2 on the detected instances, one factor at a time: [0] stage 1's crop without a
  // mask, [1] stage 1's crop with the GT mask, [2] the GT crop with stage 1's mask.
  std::vector<double> own_crop_unmasked, own_crop_gt_mask, gt_crop_own_mask;
  std::vector<double> gt_crop_as_run[2];  // the estimator's stage 2 on every GT crop: background in, GT mask
  std::vector<double> gt_crop_refined[2];  // the same, the best template refined off the grid (--refine-view)
  double refine_renders = 0;
  double crop_tp = 0, crop_fp = 0, crop_fn = 0;  // stage 1's mask in its own crop against the GT visible mask
  std::vector<double> crop_side_ratio, crop_offset;  // stage 1's crop against the GT crop: side ratio, centre offset / GT side
  struct Stage3Score {
    double within2 = 0, matched = 0, decoded = 0, decoded_right = 0;
  } stage3_scores[2];  // the trained head, the untrained pretrained matcher
  // The closest template's pose in the crop, relative depth error (signed: + too far): GT
  // crop + GT mask as placed, aligned; stage 1's crop + mask as placed, aligned.
  std::vector<double> template_depth_error[4];
  int done = 0;
  Progress progress("eval-stages", targets.size());  // targets visited (instances are counted inside)
  size_t visited = 0;
  for (const auto& t : targets) {
    progress.update(visited++);
    if (a.max_targets > 0 && done >= a.max_targets) break;
    if (!a.objects.empty() && std::find(a.objects.begin(), a.objects.end(), t.obj_id) == a.objects.end()) continue;
    const fs::path sdir = root / a.split / bop::id6(t.scene_id);
    if (!scenes.count(t.scene_id)) scenes[t.scene_id] = bop::load_scene(sdir.string(), t.scene_id);
    const bop::Scene& sc = scenes[t.scene_id];
    const auto& gts = sc.gt.at(t.im_id);
    const Intrinsics K = sc.camera.at(t.im_id).K;
    fs::path rgb_path = sdir / "rgb" / (bop::id6(t.im_id) + ".png");
    if (!fs::exists(rgb_path)) rgb_path = sdir / "rgb" / (bop::id6(t.im_id) + ".jpg");
    const Image8 rgb = read_image8(rgb_path.string(), 3);
    const int W = rgb.width, H = rgb.height;
    // Every GT object of the image, rendered together: visible masks with occlusion.
    RenderBatch rb;
    rb.width = W, rb.height = H;
    rb.cameras = {K};
    for (const auto& g : gts) {
      const bool measured = a.objects.empty() || std::find(a.objects.begin(), a.objects.end(), g.obj_id) != a.objects.end();
      if (!measured && !raster_ids.count(g.obj_id)) {  // only occludes: its mesh, not its onboarding
        MeshOptions mo;
        if (a.from_source) mo.unit = parse_length_unit(a.source_units);
        raster_ids[g.obj_id] = raster.add_mesh(load_mesh(model_file(g.obj_id), mo));
      }
      if (measured && !objs.count(g.obj_id)) {
        pipeline::ObjectOptions oo;
        oo.onboard.views.views = a.views, oo.onboard.views.inplane = a.inplane, oo.onboard.views.size = T;
        if (a.from_source) oo.onboard.mesh.unit = parse_length_unit(a.source_units);
        oo.onboard.views.framing = a.framing == "sphere" ? TemplateViewOptions::Framing::Sphere : TemplateViewOptions::Framing::BoundingBox;
        oo.cache_dir = (fs::path(a.cache) / ("obj_" + bop::id6(g.obj_id))).string();
        oo.cells_template_masked = cells_template_masked(a.cells_weight, /*with_depth=*/false);  // eval-stages is RGB
        oo.stage1_grid_box = true;  // stage 1's grid as the RGB estimator frames it (session 27)
        oo.cells_head = a.cells_head == "trained";
        StagedProgress onboarding;  // minutes per object at paper scale: say so on stderr
        objs[g.obj_id] = std::make_unique<pipeline::ObjectModel>(
            pipeline::load_object(nets, model_file(g.obj_id), oo, onboarding.callback()));
        raster_ids[g.obj_id] = raster.add_mesh(objs[g.obj_id]->mesh);
      }
      rb.instances.push_back({raster_ids[g.obj_id], {g.pose}});
    }
    const RenderOutput gt_render = raster.render(rb);
    const pipeline::ObjectModel& obj = *objs[t.obj_id];
    pipeline::EstimatorOptions trained;  // the stage-2 row: osop's trained stage 2 (cells are a floor row)
    trained.stage2 = pipeline::EstimatorOptions::Stage2::Trained;
    pipeline::Estimator est(nets, trained);
    pipeline::EstimatorOptions untrained3;  // stage 3 from the pretrained features (nets/pretrained_matches.hpp)
    untrained3.stage3 = pipeline::EstimatorOptions::Stage3::Pretrained;
    pipeline::Estimator est_matcher(nets, untrained3);
    pipeline::EstimatorOptions as_run;  // the estimator as it runs (stage 2 = pretrained cells, masked by stage 1)
    as_run.mask_grow_threshold = a.mask_grow;
    as_run.stage1_scale = a.stage1_scale;
    as_run.stage1_second_scale = a.stage1_second_scale;
    as_run.stage1_third_scale = a.stage1_third_scale;
    as_run.stage1_third_grows_from = a.stage1_third_grows_from;
    as_run.stage1_fuse = stage1_fuse(a.stage1_fuse);
    as_run.cells_masked = !a.cells_unmasked;
    as_run.view_refine_rounds = a.refine_view;
    as_run.reframe_rounds = a.reframe;
    as_run.query_rotations = a.query_rotations;
    pipeline::Estimator est_default(nets, as_run);
    as_run.cells_masked = false;
    pipeline::Estimator est_unmasked(nets, as_run);
    for (size_t k = 0; k < gts.size(); ++k) {
      if (gts[k].obj_id != t.obj_id) continue;
      const uint32_t inst = uint32_t(k + 1);
      std::vector<float> visible(size_t(W) * H, 0.0f);
      int x0 = W, y0 = H, x1 = -1, y1 = -1, px = 0;
      for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x)
          if (gt_render.instance[size_t(y) * W + x] == inst) {
            visible[size_t(y) * W + x] = 1, ++px;
            x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y);
          }
      if (px < 16) continue;
      ++done;
      // Stage 1 (the whole image; the estimator's own input size).
      const pipeline::EstimateResult r = est_default.estimate(rgb, K, nullptr, obj);
      const int mw = r.mask_width, mh = r.mask_height;
      for (int y = 0; y < mh; ++y)
        for (int x = 0; x < mw; ++x) {
          // GT at mask resolution: the share of the cell that is visible, > 0.5.
          const int gx0 = x * W / mw, gx1 = (x + 1) * W / mw, gy0 = y * H / mh, gy1 = (y + 1) * H / mh;
          int on = 0, all = 0;
          for (int yy = gy0; yy < gy1; ++yy)
            for (int xx = gx0; xx < gx1; ++xx) on += gt_render.instance[size_t(yy) * W + xx] == inst, ++all;
          const bool g = on * 2 > all, p = r.mask[size_t(y) * mw + x] > 0.5f;
          tp += g && p, fp += !g && p, fn += g && !p;
        }
      const Pose& g = gts[k].pose;
      const Eigen::Vector3d centre = ((obj.mesh.bbox_min + obj.mesh.bbox_max) * 0.5f).cast<double>();
      const Eigen::Matrix3d R_view = centring_rotation(g.apply(centre)) * g.R;  // as a centred template would see it
      // The GT crop (visible bbox / 0.8, as the estimator frames a crop).
      const double side = std::max(16.0, std::max(x1 - x0 + 1, y1 - y0 + 1) / 0.8);
      const pipeline::Crop crop = pipeline::square_crop((x0 + x1) / 2.0, (y0 + y1) / 2.0, side, T);
      const Image8 patch = pipeline::sample_crop(rgb, crop);
      // The GT crop turned as the estimator turns its crops (query_rotations), each framed
      // by the visible pixels' box in its own axes.
      std::vector<int> visible_px;
      for (size_t p = 0; p < visible.size(); ++p)
        if (visible[p] > 0) visible_px.push_back(int(p));
      const std::vector<Eigen::Vector2d> visible_corners = pipeline::pixel_corners(visible_px, W, 1.0, 1.0);
      const auto gt_crop_at = [&](double angle) { return angle == 0 ? crop : pipeline::turned_crop(visible_corners, angle, 0.8, 16.0, T); };
      // Stage 2's best template over the estimator's turned crops (cut(angle): each crop's
      // patch and mask), as the estimator keeps the best-matching crop: its error.
      const auto best_turned = [&](pipeline::Estimator& e, const std::function<std::pair<Image8, std::vector<float>>(double)>& cut) {
        double best_sim = -1e30, err = 0;
        for (double angle : e.query_angles(obj)) {
          const auto [p, m] = cut(angle);
          const std::vector<float> sim = e.match_templates(p, m, obj).similarities;
          const size_t t = size_t(std::max_element(sim.begin(), sim.end()) - sim.begin());
          if (sim[t] > best_sim) best_sim = sim[t], err = rotation_angle_deg(pipeline::in_plane_turn(angle, obj.bank.views[t].pose.R), R_view);
        }
        return err;
      };
      // Stage 2 as the estimator runs it, on stage 1's own crop of this instance: the
      // estimate whose box overlaps the visible GT box best (IoU >= 0.5).
      const pipeline::Estimate* detected = nullptr;  // stage 1's estimate of this instance, if any
      {
        const eval::Box gt_box{double(x0), double(y0), double(x1 - x0 + 1), double(y1 - y0 + 1)};
        double best_iou = 0;
        const pipeline::Estimate* hit = nullptr;
        for (const auto& e : r.estimates) {
          const double iou = eval::box_iou({double(e.bbox[0]), double(e.bbox[1]), double(e.bbox[2]), double(e.bbox[3])}, gt_box);
          if (iou > best_iou) best_iou = iou, hit = &e;
        }
        if (hit && best_iou >= 0.5) {
          detected = hit;
          stage1_crop_errors.push_back(rotation_angle_deg(hit->template_rotation, R_view));
          const Image8 own_patch = pipeline::sample_crop(rgb, hit->crop);
          const std::vector<float> gt_in_own = pipeline::sample_crop(visible, W, H, hit->crop);
          for (size_t p = 0; p < gt_in_own.size(); ++p) {
            const bool gp = gt_in_own[p] > 0.5f, pp = hit->crop_mask[p] > 0.5f;
            crop_tp += gp && pp, crop_fp += !gp && pp, crop_fn += gp && !pp;
          }
          const double own_side = hit->crop.size / hit->crop.scale, gt_side = crop.size / crop.scale;
          crop_side_ratio.push_back(own_side / gt_side);
          crop_offset.push_back(std::hypot(hit->crop.x0 + own_side / 2 - (crop.x0 + gt_side / 2), hit->crop.y0 + own_side / 2 - (crop.y0 + gt_side / 2)) / gt_side);
          // One factor at a time, each over the turned crops the estimator would try.
          own_crop_unmasked.push_back(best_turned(est_unmasked, [&](double a) {
            return std::pair{est_default.instance_crop(rgb, r, *hit, a).patch, std::vector<float>{}};
          }));
          own_crop_gt_mask.push_back(best_turned(est_default, [&](double a) {
            pipeline::Estimator::InstanceCrop ic = est_default.instance_crop(rgb, r, *hit, a);
            return std::pair{std::move(ic.patch), pipeline::sample_crop(visible, W, H, ic.crop)};
          }));
          gt_crop_own_mask.push_back(best_turned(est_default, [&](double a) {
            const pipeline::Crop gc = gt_crop_at(a);
            return std::pair{pipeline::sample_crop(rgb, gc), recrop(hit->crop_mask, hit->crop, gc)};
          }));
        }
      }
      // Stage 2 on the GT crop, masked by the GT visible mask.
      const std::vector<float> pmask = pipeline::sample_crop(visible, W, H, crop);
      const size_t count = obj.bank.count();
      const pipeline::Estimator::PatchMatch pm = est.match_templates(patch, pmask, obj);
      const std::vector<float>& sim = pm.similarities;
      const size_t best = size_t(std::max_element(sim.begin(), sim.end()) - sim.begin());
      rot_errors.push_back(rotation_angle_deg(obj.bank.views[best].pose.R, R_view));
      const Image8 patch_masked = masked(patch, pmask);
      for (int m = 0; m < 2; ++m) {  // the acceptance row: stage 2 exactly as the estimator runs it, on the GT crop
        pipeline::Estimator& e = m ? est_default : est_unmasked;
        pipeline::Estimator::PatchMatch pm_run;
        double best_sim = -1e30, best_angle = 0;
        size_t top = 0;
        for (double angle : e.query_angles(obj)) {
          const pipeline::Crop turned = gt_crop_at(angle);
          pipeline::Estimator::PatchMatch pt = e.match_templates(angle == 0 ? patch : pipeline::sample_crop(rgb, turned),
                                                                 m ? (angle == 0 ? pmask : pipeline::sample_crop(visible, W, H, turned)) : std::vector<float>{}, obj);
          const std::vector<float>& s = pt.similarities;
          const size_t t = size_t(std::max_element(s.begin(), s.end()) - s.begin());
          if (s[t] > best_sim) best_sim = s[t], top = t, best_angle = angle, pm_run = std::move(pt);
        }
        gt_crop_as_run[m].push_back(rotation_angle_deg(pipeline::in_plane_turn(best_angle, obj.bank.views[top].pose.R), R_view));
        if (a.refine_view > 0) {
          pipeline::ViewRefineOptions ro;
          ro.rounds = a.refine_view;
          const pipeline::RefinedView rv = pipeline::refine_view(nets, obj, pm_run.query, obj.bank.views[top], ro);
          gt_crop_refined[m].push_back(rotation_angle_deg(pipeline::in_plane_turn(best_angle, rv.view.pose.R), R_view));
          refine_renders += rv.rendered;
        }
      }
      for (Floor& f : floors) {
        if (!f.bank.count(t.obj_id)) {
          // Every template's maps, rendered again (the object keeps a slim bank).
          TemplateBank full = obj.bank;
          render_bank_maps(ctx, sched, obj.mesh, full);
          std::vector<Image8> templ;
          for (size_t i = 0; i < count; ++i)
            templ.push_back(full.rgb_image(i));
          f.bank[t.obj_id] = f.describe_bank ? f.describe_bank(templ) : f.describe(templ);
          if (f.template_masked)
            pipeline::weight_cells_by_template_masks(f.bank[t.obj_id], pipeline::template_cell_coverage(full, *f.template_masked),
                                                     *f.template_masked);
        }
        for (int m = 0; m < 2; ++m) {
          const size_t b = best_row(f.bank[t.obj_id], f.describe({m ? patch_masked : patch}));
          f.errors[m].push_back(rotation_angle_deg(obj.bank.views[b].pose.R, R_view));
        }
      }
      // Stage 3 with the template closest in rotation: of the bank's templates seen through
      // each of the estimator's turned crops (query_rotations), on that turned GT crop.
      const auto closest_through = [&](double angle) {
        size_t best_i = 0;
        double e_best = 1e9;
        for (size_t i = 0; i < count; ++i) {
          const double e = rotation_angle_deg(pipeline::in_plane_turn(angle, obj.bank.views[i].pose.R), R_view);
          if (e < e_best) e_best = e, best_i = i;
        }
        return std::pair{best_i, e_best};
      };
      size_t closest = 0;
      double cbest = 1e9, closest_angle = 0;
      for (double angle : est_default.query_angles(obj))
        if (const auto [i, e] = closest_through(angle); e < cbest) cbest = e, closest = i, closest_angle = angle;
      const pipeline::Crop crop3 = gt_crop_at(closest_angle);
      const Image8 patch3 = closest_angle == 0 ? patch : pipeline::sample_crop(rgb, crop3);
      const std::vector<float> pmask3 = closest_angle == 0 ? pmask : pipeline::sample_crop(visible, W, H, crop3);
      const nets::Levels levels3 = closest_angle == 0 ? pm.levels : est.match_templates(patch3, pmask3, obj).levels;
      // The template pose of that template (stage 4 of the template-pose RGB path), placed
      // as it is and through the untrained matcher's alignment: its relative depth error,
      // on the GT crop with the GT mask and on stage 1's own crop with its own mask.
      if (nets.matcher) {
        const auto depth_error = [&](const Image8& p, const std::vector<float>& m, const pipeline::Crop& c, int slot) {
          const pipeline::BankTemplate& bt = obj.bank_template(nets, c.angle == closest_angle ? closest : closest_through(c.angle).first);
          nets::GridAlignment al;
          nets.matcher->match(p, bt.rgb, bt.mask, m, &al);
          for (int k = 0; k < 2; ++k) {
            const pose::PoseResult tp = pipeline::template_pose(bt, c, K, k ? &al : nullptr);
            if (tp.ok) template_depth_error[slot + k].push_back((tp.pose.t.z() - g.t.z()) / g.t.z());
          }
        };
        depth_error(patch3, pmask3, crop3, 0);
        if (detected) depth_error(pipeline::sample_crop(rgb, detected->crop), detected->crop_mask, detected->crop, 2);
      }
      // Each matcher against its own rendering of that template (the trained one's sphere-
      // framed, the untrained one's the bank's): the GT template pixel of each output pixel is
      // the template pixel showing the same model point (within 0.03 d).
      for (int k3 = 0; k3 < 2; ++k3) {
        Stage3Score& sc3 = stage3_scores[k3];
        if (k3 == 1 && !nets.matcher) continue;
        const pipeline::Estimator::PixelMatch pmt = (k3 ? est_matcher : est).match_pixels(patch3, k3 ? pmask3 : std::vector<float>{}, levels3, obj, int(closest));
        const nets::Matches& mt = pmt.matches;
        const pipeline::TemplateMaps& tmaps = *pmt.templ;
        std::vector<Eigen::Vector3d> tpts;
        std::vector<int> tpix;
        for (int p = 0; p < T * T; ++p)
          if (tmaps.mask[size_t(p)]) {
            const float* X = tmaps.xyz.data() + size_t(p) * 3;
            tpts.emplace_back(double(X[0]), double(X[1]), double(X[2]));
            tpix.push_back(p);
          }
        if (tpts.empty()) continue;
        const pose::KdTree tree(tpts);
        const int O = nets::kStage3OutSize;
        std::vector<int> gt_uv(size_t(O) * O, -1);  // the GT template pixel of each output pixel (v * T + u), -1: none
        for (int p = 0; p < O * O; ++p) {
          // The GT 3D point at this output pixel (patch pixel 2j + 0.5: sample the image there).
          const Eigen::Vector2d q = crop3.to_image(2.0 * (p % O) + 0.5, 2.0 * (p / O) + 0.5);
          const int x = int(std::lround(q.x())), y = int(std::lround(q.y()));
          if (x < 0 || y < 0 || x >= W || y >= H || gt_render.instance[size_t(y) * W + x] != inst) continue;
          const size_t i = size_t(y) * W + x;
          const Eigen::Vector3d X(gt_render.xyz[i * 4], gt_render.xyz[i * 4 + 1], gt_render.xyz[i * 4 + 2]);
          double d2 = 0;
          const size_t nn = tree.nearest(X, &d2);
          if (std::sqrt(d2) > 0.03 * obj.mesh.diameter) continue;  // not visible in the template
          const int tu = tpix[nn] % T, tv = tpix[nn] / T;
          gt_uv[size_t(p)] = tpix[nn];
          ++sc3.matched;
          if (std::hypot(mt.u[size_t(p)] - tu, mt.v[size_t(p)] - tv) <= 2.0) ++sc3.within2;
        }
        // The correspondences the estimator keeps (the same decode): how many are right. The
        // untrained matcher's are restricted to the GT mask here (the estimator: stage 1's).
        nets::Matches kept = mt;
        if (k3 == 1)
          for (int p = 0; p < O * O; ++p) {
            const Eigen::Vector2d q = crop3.to_image(2.0 * (p % O) + 0.5, 2.0 * (p / O) + 0.5);
            const int x = int(std::lround(q.x())), y = int(std::lround(q.y()));
            if (x < 0 || y < 0 || x >= W || y >= H || gt_render.instance[size_t(y) * W + x] != inst) kept.mask[size_t(p)] = 0;
          }
        for (int p : pipeline::decode_correspondences(kept, tmaps, crop).output_pixel) {
          ++sc3.decoded;
          const int g = gt_uv[size_t(p)];
          if (g >= 0 && std::hypot(mt.u[size_t(p)] - g % T, mt.v[size_t(p)] - g / T) <= 2.0) ++sc3.decoded_right;
        }
      }
    }
  }
  std::sort(rot_errors.begin(), rot_errors.end());
  const double median = rot_errors.empty() ? 0 : rot_errors[rot_errors.size() / 2];
  const double under15 = rot_errors.empty() ? 0 : double(std::count_if(rot_errors.begin(), rot_errors.end(), [](double e) { return e < 15; })) / rot_errors.size();
  progress.finish();
  std::printf("eval-stages on %s (%s), %d instances, %zu templates per object\n", a.dataset.c_str(), a.split.c_str(), done,
              objs.empty() ? size_t(0) : objs.begin()->second->bank.count());
  std::printf("stage 1  precision %.3f  recall %.3f  IoU %.3f   (paper, LM: 0.47 / 0.86 / 0.72)\n", tp / std::max(1.0, tp + fp),
              tp / std::max(1.0, tp + fn), tp / std::max(1.0, tp + fp + fn));
  std::printf("stage 2  trained stage 2, best-template rotation error: median %.1f deg, %.1f %% under 15 deg  (templates framed: %s)\n", median,
              100 * under15, a.framing.c_str());
  {
    const Summary s1 = summarise(stage1_crop_errors);
    char reframed[128] = "";
    pipeline::EstimatorOptions rounds;
    rounds.reframe_rounds = a.reframe;
    if (const int n = rounds.reframe_rounds_for(false); n > 0)
      std::snprintf(reframed, sizeof reframed, ", framed again by its pose up to %d round%s; so are the side-ratio, mask and GT-crop rows", n,
                    n > 1 ? "s" : "");
    std::printf("stage 2  the estimator's own (cells on stage 1's crop and mask%s): %zu of %d instances detected (box IoU >= 0.5), "
                "their template's error median %.1f deg, %.1f %% < 15, %.1f %% < 30\n",
                reframed, stage1_crop_errors.size(), done, s1.median, s1.under15, s1.under30);
    const auto row = [](const char* what, const std::vector<double>& e) {
      const Summary s = summarise(e);
      std::printf("           %-44s %6.1f / %5.1f / %5.1f\n", what, s.median, s.under15, s.under30);
    };
    std::printf("         the same instances, one factor at a time (median deg / %% < 15 / %% < 30):\n");
    row("stage 1's crop, no mask", own_crop_unmasked);
    row("stage 1's crop, GT mask", own_crop_gt_mask);
    row("GT crop (bbox / 0.8), stage 1's mask", gt_crop_own_mask);
    const auto sr = quartiles(crop_side_ratio), off = quartiles(crop_offset);
    std::printf("           stage 1's crop against the GT crop: side ratio %.2f / %.2f / %.2f, centre offset %.2f / %.2f / %.2f of the GT side "
                "(quartiles)\n", sr[0], sr[1], sr[2], off[0], off[1], off[2]);
    std::printf("           stage 1's mask in its own crop: precision %.3f recall %.3f IoU %.3f\n", crop_tp / std::max(1.0, crop_tp + crop_fp),
                crop_tp / std::max(1.0, crop_tp + crop_fn), crop_tp / std::max(1.0, crop_tp + crop_fp + crop_fn));
  }
  {
    const Summary in = summarise(gt_crop_as_run[0]), gm = summarise(gt_crop_as_run[1]);
    char turned[64] = "";
    pipeline::EstimatorOptions turns;
    turns.query_rotations = a.query_rotations;
    if (const int q = turns.query_rotations_for(a.inplane); q > 1) std::snprintf(turned, sizeof turned, ", %d turned crops", q);
    std::printf("stage 2  the estimator's stage 2 on every GT crop (as run: cells %s%s), background left in | GT mask applied:\n"
                "         %-58s %6.1f / %5.1f / %5.1f | %6.1f / %5.1f / %5.1f\n",
                objs.empty() || !objs.begin()->second->cells_headed ? "untrained" : "through the trained head", turned, "", in.median, in.under15,
                in.under30, gm.median, gm.under15, gm.under30);
    if (a.refine_view > 0) {
      const Summary ri = summarise(gt_crop_refined[0]), rg = summarise(gt_crop_refined[1]);
      char what[96];
      std::snprintf(what, sizeof what, "the best template refined (%d rounds, %.0f views each)", a.refine_view,
                    refine_renders / std::max<size_t>(1, gt_crop_refined[0].size() + gt_crop_refined[1].size()));
      std::printf("         %-58s %6.1f / %5.1f / %5.1f | %6.1f / %5.1f / %5.1f\n", what, ri.median, ri.under15, ri.under30, rg.median,
                  rg.under15, rg.under30);
    }
  }
  if (a.no_floors) std::printf("stage 2  floors not run (--no-floors)\n");
  else std::printf("stage 2  floors on the same crops and bank (median deg / %% < 15 / %% < 30), background left in | GT mask applied:\n");
  for (const Floor& f : floors) {
    const Summary in = summarise(f.errors[0]), gm = summarise(f.errors[1]);
    std::printf("         %-58s %6.1f / %5.1f / %5.1f | %6.1f / %5.1f / %5.1f\n", f.name.c_str(), in.median, in.under15, in.under30,
                gm.median, gm.under15, gm.under30);
  }
  if (nets.matcher) {
    const auto q = [](std::vector<double> v) {  // quartiles of |error|
      for (double& x : v) x = std::abs(x);
      return quartiles(std::move(v));
    };
    const auto median = [](const std::vector<double>& v) { return quartiles(v)[1]; };  // signed: a bias (+ too far, - too near)
    std::printf("stage 4  the closest template's pose in the crop, relative depth error (quartiles of |error|, then the signed median: "
                "+ too far), placed as framed | through the untrained matcher's alignment:\n");
    const char* what[2] = {"GT crop, GT mask", "stage 1's crop and mask (detected)"};
    for (int k = 0; k < 2; ++k) {
      const auto a0 = q(template_depth_error[2 * k]), a1 = q(template_depth_error[2 * k + 1]);
      std::printf("         %-36s %5.3f / %5.3f / %5.3f, %+6.3f | %5.3f / %5.3f / %5.3f, %+6.3f  (%zu)\n", what[k], a0[0], a0[1], a0[2],
                  median(template_depth_error[2 * k]), a1[0], a1[1], a1[2], median(template_depth_error[2 * k + 1]),
                  template_depth_error[2 * k].size());
    }
  }
  for (int k3 = 0; k3 < 2; ++k3) {
    const Stage3Score& sc3 = stage3_scores[k3];
    if (k3 == 1 && !nets.matcher) continue;
    // Built by append (a GCC 12 -Wrestrict false positive on `"..." + std::string` chains).
    std::string what = "trained head";
    if (k3) {
      what = "untrained, pretrained blocks ";
      for (size_t i = 0; i < a.stage3_blocks.size(); ++i) what.append(i ? "," : "").append(std::to_string(a.stage3_blocks[i]));
      if (a.stage3_no_align) what.append(" radius ").append(std::to_string(a.stage3_radius));
      else what.append(a.stage3_align_centred ? " aligned (centred)" : " aligned").append(", radius ").append(std::to_string(a.stage3_local_radius));
      what.append(" (on the GT mask)");
    }
    std::printf("stage 3  %s: %.1f %% of %d visible pixels matched within 2 template pixels; of the %d correspondences the estimator "
                "keeps, %.1f %% are\n",
                what.c_str(),
                100 * sc3.within2 / std::max(1.0, sc3.matched), int(sc3.matched), int(sc3.decoded),
                100 * sc3.decoded_right / std::max(1.0, sc3.decoded));
  }
  return 0;
}

}  // namespace osop::cli
