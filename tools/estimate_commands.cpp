#include "estimate_commands.hpp"

#include <Eigen/Geometry>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <unistd.h>

#include "eval/pose_error.hpp"
#include "io/bop.hpp"
#include "io/progress.hpp"
#include "io/bop_split.hpp"
#include "io/image.hpp"
#include "io/text_file.hpp"
#include "pipeline/estimator.hpp"
#include "pipeline/visualize.hpp"
#include "render/backgrounds.hpp"
#include "render/rasterizer.hpp"
#include "render/synth.hpp"
#include "vk/context.hpp"
#include "vk/scheduler.hpp"
#include "io/stopwatch.hpp"

namespace osop::cli {

namespace fs = std::filesystem;


using json = nlohmann::json;
namespace {


// An object's model and cache, with the progress of each onboarding stage on stderr.
pipeline::ObjectModel load_with_progress(pipeline::Networks& nets, const std::string& path, const pipeline::ObjectOptions& o) {
  StagedProgress progress;
  return pipeline::load_object(nets, path, o, progress.callback());
}

// Bytes of the files under `dir` (the cache a command wrote).
uintmax_t folder_bytes(const std::string& dir) {
  uintmax_t n = 0;
  std::error_code ec;
  for (const auto& e : fs::recursive_directory_iterator(dir, ec))
    if (e.is_regular_file(ec)) n += e.file_size(ec);
  return n;
}

Intrinsics parse_K(const std::string& s) {
  std::vector<double> v;
  std::stringstream ss(s);
  std::string tok;
  while (std::getline(ss, tok, ',')) {
    try {
      v.push_back(std::stod(tok));
    } catch (const std::exception&) {
      throw std::runtime_error("--K '" + s + "': '" + tok + "' is not a number (expected fx,fy,cx,cy)");
    }
  }
  if (v.size() != 4) throw std::runtime_error("--K '" + s + "': expected 4 values fx,fy,cx,cy");
  return {v[0], v[1], v[2], v[3]};
}

// camera.json as BOP writes it ({fx, fy, cx, cy}) or a scene_camera entry ({cam_K: [9]}).
Intrinsics load_K(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw std::runtime_error("camera file '" + path + "' cannot be read");
  json j;
  try {
    f >> j;
    if (j.contains("cam_K")) {
      const auto& k = j.at("cam_K");
      return {k.at(0).get<double>(), k.at(4).get<double>(), k.at(2).get<double>(), k.at(5).get<double>()};
    }
    return {j.at("fx").get<double>(), j.at("fy").get<double>(), j.at("cx").get<double>(), j.at("cy").get<double>()};
  } catch (const std::exception& e) {
    throw std::runtime_error("camera file '" + path + "': expected {fx, fy, cx, cy} or {cam_K: [9 values]} (" + e.what() + ")");
  }
}

json pose_json(const pipeline::Estimate& e) {
  json R = json::array(), t = json::array();
  for (int i = 0; i < 9; ++i) R.push_back(e.pose.R(i / 3, i % 3));
  for (int i = 0; i < 3; ++i) t.push_back(e.pose.t[i]);
  return {{"R", R}, {"t_mm", t}, {"score", e.score}, {"bbox", {e.bbox[0], e.bbox[1], e.bbox[2], e.bbox[3]}},
          {"pose_bbox", {e.pose_bbox[0], e.pose_bbox[1], e.pose_bbox[2], e.pose_bbox[3]}}, {"visible_bbox", {e.visible_bbox[0], e.visible_bbox[1], e.visible_bbox[2], e.visible_bbox[3]}}, {"template", e.template_index}, {"similarity", e.similarity}, {"colour", e.colour}, {"edge_fit", e.edge_fit}, {"contour_refined", e.contour_refined}, {"region_fit", e.region_fit}, {"matches", e.matches}, {"inliers", e.inliers},
          {"stage1_parts", e.stage1_parts}, {"stage1_completed", e.stage1_completed}};
}

void print_times(const pipeline::StageTimes& t) {
  std::printf("times: stage 1 %.3f s, stage 2 %.3f s, stage 3 %.3f s, stage 4 %.3f s, total %.3f s\n", t.stage1, t.stage2,
              t.stage3, t.stage4, t.total);
  std::printf("GPU (timestamp queries): stage 1 %.1f ms, stage 2 %.1f ms, stage 3 %.1f ms\n", t.gpu_stage1_ms, t.gpu_stage2_ms,
              t.gpu_stage3_ms);
}

}  // namespace

int cmd_onboard_object(const OnboardObjectArgs& a) {
  check_model_args(a.m);
  if (!fs::exists(a.model)) throw std::runtime_error("model file '" + a.model + "' does not exist");
  vk::Context ctx;
  vk::Scheduler sched(ctx);
  const auto nets = make_networks(ctx, sched, a.m);
  pipeline::ObjectOptions o = object_options(a.m, a.units, a.cache, /*with_depth=*/false);
  o.force = a.force;
  const Stopwatch t;
  const pipeline::ObjectModel obj = load_with_progress(*nets, a.model, o);
  std::printf("onboarded %s: %zu templates (%d views x %d in-plane) into %s in %.1f s (%.0f templates/s), cache %.1f MB\n",
              a.model.c_str(), obj.bank.count(), a.m.views, a.m.inplane, a.cache.c_str(), t.seconds(), obj.bank.count() / t.seconds(),
              folder_bytes(a.cache) / 1e6);
  const auto& ot = obj.onboard_times;
  if (ot.descriptor + ot.render + ot.cells > 0)
    std::printf("  of which: stage-1 descriptor %.1f s, rendering %.1f s (%.2f ms a template), pretrained cells %.1f s (%.2f ms a "
                "template), the rest %.1f s\n",
                ot.descriptor, ot.render, 1e3 * ot.render / obj.bank.count(), ot.cells, 1e3 * ot.cells / obj.bank.count(),
                obj.onboard_seconds - ot.descriptor - ot.render - ot.cells);
  return 0;
}

int cmd_estimate(const EstimateArgs& a) {
  if (!fs::exists(a.model)) throw std::runtime_error("model file '" + a.model + "' does not exist");
  for (const auto& out : {a.out, a.vis}) check_not_an_input(out, {a.model, a.rgb, a.depth, a.camera});
  const Image8 rgb = to_rgb(read_image8(a.rgb, 3));  // a grey photo runs as grey RGB
  if (a.m.icp && a.depth.empty()) throw std::invalid_argument("--icp refines with the depth map: give --depth too");
  check_model_args(a.m, !a.depth.empty());
  if (a.camera.empty() == a.K.empty()) throw std::runtime_error("give the intrinsics with exactly one of --camera or --K");
  const Intrinsics K = a.camera.empty() ? parse_K(a.K) : load_K(a.camera);
  pipeline::check_intrinsics(K, rgb.width, rgb.height);
  std::vector<float> depth;
  if (!a.depth.empty()) depth = bop::load_depth_mm(a.depth, rgb.width, rgb.height, a.depth_scale);
  vk::Context ctx;
  vk::Scheduler sched(ctx);
  const auto nets_ptr = make_networks(ctx, sched, a.m);
  pipeline::Networks& nets = *nets_ptr;
  const std::string cache = a.cache.empty() ? default_cache_dir(a.model) : a.cache;
  const pipeline::ObjectModel obj = load_with_progress(nets, a.model, object_options(a.m, a.units, cache, !a.depth.empty()));
  pipeline::Estimator est(nets, estimator_options(a.m));
  const pipeline::EstimateResult r = est.estimate(rgb, K, depth.empty() ? nullptr : &depth, obj);
  json out = {{"model", a.model}, {"image", a.rgb}, {"instances", json::array()},
              {"times_s", {{"stage1", r.times.stage1}, {"stage2", r.times.stage2}, {"stage3", r.times.stage3},
                           {"stage4", r.times.stage4}, {"total", r.times.total}}},
              {"gpu_ms", {{"stage1", r.times.gpu_stage1_ms}, {"stage2", r.times.gpu_stage2_ms}, {"stage3", r.times.gpu_stage3_ms}}}};
  for (const auto& e : r.estimates) out["instances"].push_back(pose_json(e));
  std::printf("%zu instance(s)\n", r.estimates.size());
  for (const auto& e : r.estimates)
    std::printf("  score %.3f  t = (%.1f, %.1f, %.1f) mm  bbox %d,%d,%d,%d  %d/%d inliers\n", e.score, e.pose.t.x(), e.pose.t.y(),
                e.pose.t.z(), e.bbox[0], e.bbox[1], e.bbox[2], e.bbox[3], e.inliers, e.matches);
  print_times(r.times);
  if (!r.stage1_layers_ms.empty()) {
    std::printf("stage 1 per layer (GPU ms, timestamp queries):\n");
    for (const auto& [name, ms] : r.stage1_layers_ms) std::printf("  %-22s %8.2f\n", name.c_str(), ms);
  }
  if (!a.out.empty()) write_text_atomic(a.out, out.dump(2) + "\n");
  if (!a.vis.empty()) write_image8(a.vis, pipeline::overlay(rgb, K, r, obj));
  return 0;
}

int cmd_demo(const DemoArgs& a) {
  check_model_args(a.m);
  const Stopwatch t0;
  const std::string model = assets_dir() + "/demo/demo_object.obj";
  if (!fs::exists(model)) throw std::runtime_error("the demo object '" + model + "' is missing (assets/demo)");
  fs::create_directories(a.out);
  vk::Context ctx;
  vk::Scheduler sched(ctx);
  const auto nets_ptr = make_networks(ctx, sched, a.m);
  pipeline::Networks& nets = *nets_ptr;
  ModelArgs m = a.m;
  // The object for RGB and, where they differ (--cells-weight, --stage1-grid auto), for RGB-D (its cache reused).
  const std::string cache = (fs::path(a.out) / "cache").string();
  const pipeline::ObjectOptions for_rgb = object_options(m, "mm", cache, false), for_depth = object_options(m, "mm", cache, true);
  const pipeline::ObjectModel obj = load_with_progress(nets, model, for_rgb);
  const std::unique_ptr<pipeline::ObjectModel> obj_depth =
      for_depth.cells_template_masked == for_rgb.cells_template_masked && for_depth.stage1_grid_box == for_rgb.stage1_grid_box ? nullptr
                                                                       : std::make_unique<pipeline::ObjectModel>(load_with_progress(nets, model, for_depth));
  std::printf("onboarded the demo object (%zu templates, diameter %.0f mm) in %.1f s\n", obj.bank.count(), obj.mesh.diameter,
              obj.onboard_seconds);
  // A synthetic scene: the object in a random pose ~ 4 diameters away over a procedural
  // background, rendered by osop's rasterizer (RGB and depth).
  std::mt19937_64 rng(a.seed);
  const int W = 640, H = 480;
  const Intrinsics K{572.4, 573.6, 325.3, 242.0};  // LINEMOD's camera
  Pose gt;
  gt.R = random_rotation(rng);
  std::uniform_real_distribution<double> u(-1, 1);
  const Eigen::Vector3d c = ((obj.mesh.bbox_min + obj.mesh.bbox_max) * 0.5f).cast<double>();
  // Drawn last to first, the order that made the demo's scene so far (argument order is
  // unspecified: GCC takes the last first, clang the first).
  const double tz = 4.0 * obj.mesh.diameter + 100 * u(rng), ty = 40 * u(rng), tx = 60 * u(rng);
  gt.t = Eigen::Vector3d(tx, ty, tz) - gt.R * c;
  Rasterizer raster(ctx, sched);
  const int mid = raster.add_mesh(obj.mesh);
  const ObjectScene scene = render_object_scene(raster, mid, K, gt, W, H, rng);
  const Image8& rgb = scene.rgb;
  const std::vector<float>& depth = scene.depth;
  write_image8((fs::path(a.out) / "scene.png").string(), rgb);
  const std::vector<Eigen::Vector3d> pts = [&] {
    std::vector<Eigen::Vector3d> p;
    for (const auto& v : obj.mesh.positions) p.push_back(v.cast<double>());
    return p;
  }();
  int code = 0;
  for (int with_depth = 0; with_depth < 2; ++with_depth) {
    pipeline::Estimator est(nets, estimator_options(m));
    const pipeline::EstimateResult r = est.estimate(rgb, K, with_depth ? &depth : nullptr, with_depth && obj_depth ? *obj_depth : obj);
    using RgbPose = pipeline::EstimatorOptions::RgbPose;
    const RgbPose rp = est.options().rgb_pose;
    std::printf("%s: ", with_depth                 ? "RGB-D (Kabsch)"
                        : rp == RgbPose::Template ? "RGB (template pose)"
                        : rp == RgbPose::Aligned  ? "RGB (aligned template pose)"
                                                  : "RGB (PnP)");
    if (r.estimates.empty()) {
      std::printf("no instance found\n");
      print_times(r.times);
      code = 1;
      continue;
    }
    const pipeline::Estimate& e = r.estimates.front();
    const double add = eval::add(e.pose, gt, pts);
    const double rot = rotation_angle_deg(e.pose.R, gt.R);
    std::printf("rotation error %.1f deg, translation error %.1f mm, ADD %.1f mm = %.3f diameters (%s 0.1d)\n", rot,
                (e.pose.t - gt.t).norm(), add, add / obj.mesh.diameter, add < 0.1 * obj.mesh.diameter ? "within" : "beyond");
    print_times(r.times);
    const std::string vis = (fs::path(a.out) / (with_depth ? "overlay_rgbd.png" : "overlay_rgb.png")).string();
    write_image8(vis, pipeline::overlay(rgb, K, r, obj, gt));
    std::printf("wrote %s\n", vis.c_str());
  }
  std::printf("demo finished in %.1f s\n", t0.seconds());
  return code;
}

int cmd_run_bop(const RunBopArgs& a) {
  check_model_args(a.m, a.split.depth);
  bop::SplitRunOptions so = a.split;
  vk::Context ctx;
  vk::Scheduler sched(ctx);
  const auto nets_ptr = make_networks(ctx, sched, a.m);
  pipeline::Networks& nets = *nets_ptr;
  // What the results depend on: a resumed run must match (bop::SplitRunOptions::settings).
  const pipeline::EstimatorOptions eo = estimator_options(a.m);
  const int query_rotations = eo.query_rotations_for(a.m.inplane);
  // detection_boxes: the detections file's box convention (session 32 moved it from whole
  // pixels to bbox_visib's), so a run begun in the other convention does not resume into one file.
  so.settings = "weights=" + std::to_string(nets.weights_hash) + "\ndetection_boxes=bbox_visib" + (a.detection_box != RunBopArgs{}.detection_box ? "\ndetection_box=" + a.detection_box : "") + "\nviews=" + std::to_string(a.m.views) + "x" + std::to_string(a.m.inplane) +
                "\nhypotheses=" + std::to_string(a.m.hypotheses) + "\nicp=" + std::to_string(a.m.icp) + "\nstage1=" +
                (nets.stage1.features() == nets::Stage1Features::Pretrained ? "pretrained" : "scratch") + "\nstage2=" + a.m.stage2 +
                (a.m.cells_unmasked ? " unmasked" : "") + " weight=" + a.m.cells_weight + " head=" + a.m.cells_head + " input=" + std::to_string(a.m.cells_input) +
                (a.m.stage1_grid != ModelArgs{}.stage1_grid ? "\nstage1_grid=" + a.m.stage1_grid : "") + "\nmask_grow=" + std::to_string(a.m.mask_grow) +
                "\nstage1_scale=" + std::to_string(a.m.stage1_scale) +
                "\nstage1_second=" + std::to_string(a.m.stage1_second_scale) + " " + a.m.stage1_fuse +
                (a.m.stage1_third_scale != 0 ? "\nstage1_third=" + std::to_string(a.m.stage1_third_scale) +
                 (a.m.stage1_third_grows_from != 0 ? " grows_from=" + std::to_string(a.m.stage1_third_grows_from) : "") : "") +
                (a.m.max_instances != ModelArgs{}.max_instances ? "\nmax_instances=" + std::to_string(a.m.max_instances) : "") +
                (a.m.mask_threshold != ModelArgs{}.mask_threshold ? "\nmask_threshold=" + std::to_string(a.m.mask_threshold) : "") + (a.from_source ? "\nmodels=source " + a.source_units : "") +
                (a.m.refine_view ? "\nrefine_view=" + std::to_string(a.m.refine_view) : "") +
                (eo.reframe_rounds_for(a.split.depth) ? "\nreframe=" + std::to_string(eo.reframe_rounds_for(a.split.depth)) : "") +
                (eo.merge_gap_for(a.split.depth) != 0 ? "\nmerge_gap=" + std::to_string(eo.merge_gap_for(a.split.depth)) : "") +
                (eo.complete_window_for(a.split.depth) != 0 ? "\ncomplete_window=" + std::to_string(eo.complete_window_for(a.split.depth)) : "") +
                (a.m.colour_weight != 0 ? "\ncolour_weight=" + std::to_string(a.m.colour_weight) : "") +
                (a.split.depth ? "" : "\nrgb_distance_scale=" + std::to_string(a.m.rgb_distance_scale)) +
                (a.split.depth || a.m.rgb_rank_exponent == 0 ? "" : "\nrgb_rank_exponent=" + std::to_string(a.m.rgb_rank_exponent)) +
                (query_rotations > 1 ? "\nquery_rotations=" + std::to_string(query_rotations) : "") + "\nrgb_verify=" + a.m.rgb_verify + "\nrgb_pose=" + a.m.rgb_pose + "\nstage3=" + a.m.stage3 + " align=" + a.m.align + "\ncrop_scales=" + [&] {
                  std::string c;
                  for (double x : a.m.crop_scales) c += std::to_string(x) + " ";
                  return c;
                }();
  pipeline::Estimator est(nets, eo);
  std::map<int, std::unique_ptr<pipeline::ObjectModel>> objects;
  const std::string cache = a.cache.empty() ? (fs::path(so.out).parent_path() / "osop-cache").string() : a.cache;
  pipeline::StageTimes sum;  // over every (image, object) estimate of this invocation
  int runs = 0;
  bop::run_split(so, [&](const bop::SplitImage& img) {
    std::vector<bop::Detection> mine;
    for (int obj_id : img.obj_ids) {
      if (!objects.count(obj_id)) {
        const Stopwatch t;
        objects[obj_id] = std::make_unique<pipeline::ObjectModel>(load_with_progress(
            nets, a.from_source ? bop::source_model_path(so.dataset, obj_id) : bop::model_path(so.dataset, obj_id),
            object_options(a.m, a.from_source ? a.source_units : "mm", (fs::path(cache) / ("obj_" + bop::id6(obj_id))).string(), so.depth)));
        std::printf("object %d ready (%zu templates) in %.1f s\n", obj_id, objects[obj_id]->bank.count(), t.seconds());
        std::fflush(stdout);  // seen now in a log, not when the buffer fills
      }
      const auto r = est.estimate(img.rgb, img.K, img.depth_mm.empty() ? nullptr : &img.depth_mm, *objects[obj_id]);
      const pipeline::StageTimes& t = r.times;
      sum.stage1 += t.stage1, sum.stage2 += t.stage2, sum.stage3 += t.stage3, sum.stage4 += t.stage4, sum.total += t.total;
      sum.gpu_stage1_ms += t.gpu_stage1_ms, sum.gpu_stage2_ms += t.gpu_stage2_ms, sum.gpu_stage3_ms += t.gpu_stage3_ms;
      ++runs;
      for (const auto& e : r.estimates) {
        bop::Detection d;
        d.estimate.obj_id = obj_id, d.estimate.score = e.score, d.estimate.pose = e.pose;
        // The pose's box where it has one (none behind the camera or off the image: stage 1's then).
        const bool by_pose = a.detection_box == "pose" && e.pose_bbox[2] > 0 && e.pose_bbox[3] > 0;
        const bool by_visible = a.detection_box == "visible" && e.visible_bbox[2] > 0 && e.visible_bbox[3] > 0;
        // In bbox_visib's convention (bop::bop_box), against which the detections are scored;
        // the stage1_* fields keep Estimate::bbox, in whole pixels.
        const std::array<int, 4> box = bop::bop_box(by_pose ? e.pose_bbox : by_visible ? e.visible_bbox : e.bbox);
        std::copy(box.begin(), box.end(), d.bbox);
        d.extra = {{"pose_box", by_pose ? 1 : 0}, {"visible_box", by_visible ? 1 : 0}, {"stage1_x", e.bbox[0]}, {"stage1_y", e.bbox[1]}, {"stage1_w", e.bbox[2]}, {"stage1_h", e.bbox[3]},
                   {"pose_x", e.pose_bbox[0]}, {"pose_y", e.pose_bbox[1]}, {"pose_w", e.pose_bbox[2]}, {"pose_h", e.pose_bbox[3]},
                   {"visible_x", e.visible_bbox[0]}, {"visible_y", e.visible_bbox[1]}, {"visible_w", e.visible_bbox[2]}, {"visible_h", e.visible_bbox[3]},
                   {"stage1_score", e.stage1_score}, {"stage1_rank", e.stage1_rank}, {"stage1_parts", e.stage1_parts}, {"stage1_completed", e.stage1_completed}, {"stage1_pixels", double(e.stage1_pixels.size())},
                   {"similarity", e.similarity}, {"colour", e.colour}, {"edge_fit", e.edge_fit}, {"contour_refined", e.contour_refined ? 1 : 0}, {"region_fit", e.region_fit}, {"inliers", e.inliers}, {"matches", e.matches}};
        mine.push_back(d);
      }
    }
    return mine;
  });
  if (runs > 0) {
    const double n = runs;
    std::printf("per object and image (mean of %d): stage 1 %.3f s, stage 2 %.3f s, stage 3 %.3f s, stage 4 %.3f s, total %.3f s; "
                "GPU stage 1 %.1f ms, stage 2 %.1f ms, stage 3 %.1f ms\n",
                runs, sum.stage1 / n, sum.stage2 / n, sum.stage3 / n, sum.stage4 / n, sum.total / n, sum.gpu_stage1_ms / n,
                sum.gpu_stage2_ms / n, sum.gpu_stage3_ms / n);
  }
  return 0;
}

}  // namespace osop::cli
