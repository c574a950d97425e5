// osop: the command-line tool.
//   osop devices                         list Vulkan devices and their limits
//   osop onboard MODEL --out DIR [...]   the estimator's cache of a model (--full-bank: every template's maps)
//   osop synth --models DIR --out DIR    synthetic scenes in BOP format
//   osop eval --dataset DIR --results F  BOP19 scores of a results CSV (as the BOP toolkit)
//   osop estimate --model M --rgb I (--camera J | --K fx,fy,cx,cy)   poses in one image
//   osop demo                            a synthetic scene of the bundled object, end to end
//   osop run-bop --dataset DIR --out F   a BOP split -> results CSV (resumable)
//   osop classify --tflite F IMAGE...    top-5 classes by an imported TFLite classifier
//   osop tflite FILE                     a TFLite model's graph
//   osop import-tflite FILE --out W      its MobileNetV2 as osop weights
// Exit codes: 0 success, 1 runtime error (message names the input and the problem),
// 2 usage error.
#include <CLI/CLI.hpp>

#include <chrono>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <string>
#include <unistd.h>

#include "pipeline/tile_tuning.hpp"
#include "estimate_commands.hpp"
#include "split_options.hpp"
#include "eval_stages.hpp"
#include "tflite_commands.hpp"
#include "render/onboarding.hpp"
#include "render/synth.hpp"
#include "eval_command.hpp"
#include "render/rasterizer.hpp"
#include <functional>
#include <memory>
#include <vector>
#include "vk/capabilities.hpp"
#include "vk/context.hpp"
#include "io/progress.hpp"
#include "vk/scheduler.hpp"

namespace {

// One subcommand: its parser and what runs it once parsed (options live in shared state).
struct Command {
  CLI::App* app;
  std::function<int()> run;
};

int cmd_devices() {
  const auto devices = osop::vk::list_devices();
  osop::vk::Context ctx;
  for (const auto& d : devices)
    std::printf("%s[%u] %s\n", d.index == ctx.device_index() ? "* " : "  ", d.index, d.caps.summary().c_str());
  // The kernel tiles osop uses on the selected device (tuned on its first pipeline run).
  const osop::KernelTiles t = osop::read_tiles(ctx);
  std::printf("kernel tiles (WGxTMxTN) on [%u]: %s (%s)\n", ctx.device_index(), t.summary().c_str(),
              t.tuned ? ("tuned: " + t.path).c_str() : "built-in, not tuned yet");
  return 0;
}

struct OnboardArgs {
  std::string model, out_dir, units = "mm";
  bool force = false, full_bank = false;
  osop::OnboardOptions o;
  osop::cli::ModelArgs m;  // the networks whose features the estimator's cache holds
};

// Without --full-bank: the estimator's cache in DIR (estimate --cache DIR reads it). With:
// every template's maps in DIR/templates.osopbank, for inspection and other tools.
int cmd_onboard(OnboardArgs a) {
  if (!a.full_bank) {
    const osop::OnboardOptions defaults;
    if (a.o.views.size != defaults.views.size || a.o.views.distance_factor != defaults.views.distance_factor)
      throw std::invalid_argument("--size and --distance apply to --full-bank only (the estimator's templates are " +
                                  std::to_string(defaults.views.size) + " px, framed as its crops)");
    osop::cli::OnboardObjectArgs oa{a.m, a.model, a.units, a.out_dir, a.force};
    oa.m.views = a.o.views.views, oa.m.inplane = a.o.views.inplane;
    return osop::cli::cmd_onboard_object(oa);
  }
  a.o.mesh.unit = osop::parse_length_unit(a.units);
  const std::string bank_path = (std::filesystem::path(a.out_dir) / "templates.osopbank").string();
  if (!std::filesystem::exists(a.model)) throw std::runtime_error("model file '" + a.model + "' does not exist");
  if (!a.force && osop::bank_is_current(bank_path, a.model, a.o)) {
    std::printf("%s is up to date (same model and parameters); --force rebuilds it\n", bank_path.c_str());
    return 0;
  }
  osop::vk::Context ctx;
  osop::vk::Scheduler sched(ctx);
  osop::Progress progress("rendering templates");
  const osop::TemplateBank bank = osop::onboard(ctx, sched, a.model, a.o, progress.callback());
  progress.finish();
  const double render_s = progress.seconds();
  bank.save(bank_path);
  std::printf("onboarded %s: %zu templates (%d views x %d in-plane) at %dx%d in %.1f s (%.0f templates/s), "
              "saved %s in %.1f s total\n",
              a.model.c_str(), bank.count(), a.o.views.views, a.o.views.inplane, a.o.views.size, a.o.views.size, render_s,
              bank.count() / render_s, bank_path.c_str(), progress.seconds());
  return 0;
}

struct SynthArgs {
  osop::SynthOptions so;
  std::string units = "mm";
};

int cmd_synth(SynthArgs a) {
  a.so.unit_to_mm = osop::unit_to_mm(osop::parse_length_unit(a.units));
  osop::vk::Context ctx;
  osop::vk::Scheduler sched(ctx);
  osop::Progress progress("synth");
  a.so.progress = progress.callback();
  const osop::SynthStats st = osop::synthesize(ctx, sched, a.so);
  progress.finish();
  std::printf("wrote %d images with %d object instances to %s in %.1f s\n", st.images, st.instances, a.so.out_dir.c_str(), st.seconds);
  return 0;
}

CLI::Validator units_check() { return CLI::IsMember({"mm", "cm", "m"}); }

// run-bop and eval-stages: onboard what `osop synth` rendered from instead of its PLYs.
void add_source_options(CLI::App* c, bool& from_source, std::string& source_units) {
  c->add_flag("--from-source", from_source, "onboard the files osop synth rendered (models_info.json source: textures kept)");
  c->add_option("--source-units", source_units, "units of those files")->check(units_check())->capture_default_str();
}

// The networks' options (which weights, extractor and stage-2 descriptor): onboard and
// the estimator's commands, whose caches must agree on them.
void add_network_options(CLI::App* c, osop::cli::ModelArgs& m) {
  c->add_option("--weights", m.weights, "network weights (default: $OSOP_WEIGHTS, else assets/weights/osop.safetensors)");
  c->add_option("--pretrained", m.pretrained, "pretrained extractor (default: $OSOP_PRETRAINED, else assets/pretrained)");
  c->add_option("--stage2", m.stage2, "stage-2 descriptor: cells (the pretrained MobileNetV2, untrained) or trained (osop's stage 2)")
      ->check(CLI::IsMember({"cells", "trained"}))->capture_default_str();
  c->add_option("--cells-input", m.cells_input, "with --stage2 cells: crop side fed to the pretrained network (a multiple of 8)")
      ->check(CLI::Range(64, 512))->capture_default_str();
}

Command add_devices(CLI::App& app) {
  return {app.add_subcommand("devices", "list Vulkan devices and their limits; * marks the one osop uses"), cmd_devices};
}

Command add_onboard(CLI::App& app) {
  auto a = std::make_shared<OnboardArgs>();
  a->o.views.views = a->m.views, a->o.views.inplane = a->m.inplane;  // the estimator's bank unless told otherwise
  CLI::App* c = app.add_subcommand("onboard", "onboard a model into DIR: the estimator's cache (estimate --cache DIR), or with "
                                   "--full-bank every template's maps in DIR/templates.osopbank");
  c->add_option("model", a->model, "textured model: .ply, .obj, .gltf or .glb")->required();
  c->add_option("--out", a->out_dir, "output folder")->required();
  c->add_option("--views", a->o.views.views, "viewpoints on the sphere (an icosphere count such as 2562, else a Fibonacci sphere)")
      ->capture_default_str()->check(CLI::Range(1, 1000000));
  c->add_option("--inplane", a->o.views.inplane, "in-plane rotations per viewpoint")->capture_default_str()->check(CLI::Range(1, 360));
  c->add_option("--size", a->o.views.size, "template side in pixels")->capture_default_str()->check(CLI::Range(8, 1024));
  c->add_option("--distance", a->o.views.distance_factor, "camera distance in model diameters")->capture_default_str();
  c->add_option("--units", a->units, "units of the model file: mm, cm or m (YCB and glTF models are in m)")
      ->capture_default_str()->check(units_check());
  c->add_flag("--force", a->force, "rebuild even when the bank is up to date");
  c->add_flag("--full-bank", a->full_bank, "write every template's rgb, mask and object coordinates (DIR/templates.osopbank) instead");
  add_network_options(c, a->m);
  return {c, [a] { return cmd_onboard(*a); }};
}

Command add_synth(CLI::App& app) {
  auto a = std::make_shared<SynthArgs>();
  osop::SynthOptions& so = a->so;
  CLI::App* c = app.add_subcommand("synth", "render synthetic scenes in BOP format from a folder of meshes");
  c->add_option("--models", so.models_dir, "folder of .ply/.obj/.gltf/.glb models (searched recursively)")->required();
  c->add_option("--out", so.out_dir, "dataset folder to write")->required();
  c->add_option("--split", so.split, "split folder name")->capture_default_str();
  c->add_option("--backgrounds", so.backgrounds_dir, "folder of photos (default: procedural textures)");
  c->add_flag("--camera-effects", so.camera_effects, "a camera's look: colour cast, exposure, defocus blur, sensor noise (same scenes)");
  c->add_option_function<std::vector<double>>(
       "--object-px",
       [&so](const std::vector<double>& v) {
         if (v.size() != 2 || !(v[0] >= 4 && v[0] <= v[1])) throw CLI::ValidationError("--object-px", "needs MIN,MAX with 4 <= MIN <= MAX");
         so.object_px_min = v[0], so.object_px_max = v[1];
       },
       "each object moved along its viewing ray to a projected diameter drawn log-uniformly in MIN,MAX pixels (default: as placed)")
      ->delimiter(',')->expected(2);
  c->add_option("--scenes", so.scenes, "scenes")->capture_default_str()->check(CLI::Range(1, 100000));
  c->add_option("--images", so.images, "images per scene")->capture_default_str()->check(CLI::Range(1, 100000));
  c->add_option("--objects", so.objects, "objects per image")->capture_default_str()->check(CLI::Range(1, 255));
  c->add_option("--width", so.width, "image width")->capture_default_str()->check(CLI::Range(16, 8192));
  c->add_option("--height", so.height, "image height")->capture_default_str()->check(CLI::Range(16, 8192));
  c->add_option("--seed", so.seed, "random seed")->capture_default_str();
  c->add_option("--units", a->units, "units of the model files: mm, cm or m")->capture_default_str()->check(units_check());
  return {c, [a] { return cmd_synth(*a); }};
}

Command add_eval(CLI::App& app) {
  auto a = std::make_shared<osop::cli::EvalArgs>();
  osop::eval::EvalOptions& eo = a->options;
  CLI::App* c = app.add_subcommand("eval", "score a BOP results CSV on a BOP dataset split, as the BOP toolkit does");
  c->add_option("--dataset", a->dataset, "BOP dataset folder (with models_eval/ or models/)")->required();
  c->add_option("--results", a->results, "results CSV: scene_id,im_id,obj_id,score,R,t,time")->required();
  c->add_option("--split", eo.split, "split folder")->capture_default_str();
  c->add_option("--targets", eo.targets_file, "targets JSON (default: DATASET/test_targets_bop19.json)");
  c->add_option("--visib-gt-min", eo.visib_gt_min, "minimum visible fraction of a valid GT; -1 (the default) keeps the inst_count most visible")
      ->capture_default_str();
  c->add_option("--detections", eo.detections_file,
                "2D detections (COCO-style JSON: scene_id, image_id, category_id, score, bbox) to score as well");
  c->add_flag("--json", a->json, "print the scores as JSON");
  return {c, [a] { return osop::cli::cmd_eval(*a); }};
}

// The estimator's commands share the network / template options.
void add_model_options(CLI::App* c, osop::cli::ModelArgs& m) {
  add_network_options(c, m);
  c->add_option("--views", m.views, "stage-2 template viewpoints (2562 for the paper's 92K templates)")->capture_default_str()
      ->check(CLI::Range(1, 100000));
  c->add_option("--inplane", m.inplane, "in-plane rotations per viewpoint")->capture_default_str()->check(CLI::Range(1, 360));
  c->add_option("--hypotheses", m.hypotheses, "templates verified in stages 3-4 (paper: 25; 0: auto, 5 for RGB with the aligned pose, else 1)")
      ->capture_default_str()->check(CLI::Range(0, 100));
  c->add_flag("--icp", m.icp, "refine with point-to-plane ICP (needs depth)");
  c->add_flag("--profile", m.profile, "print per-layer GPU times of stage 1");
  c->add_flag("--cells-unmasked", m.cells_unmasked, "with --stage2 cells: keep the crop's background instead of the stage-1 mask");
  c->add_option("--cells-weight", m.cells_weight, "with --stage2 cells: template (each template's cells weighted by its own mask), none, "
                "or auto (template for RGB, none with depth)")
      ->check(CLI::IsMember({"auto", "none", "template"}))->capture_default_str();
  c->add_option("--stage1-grid", m.stage1_grid, "stage 1's descriptor templates framed by each one's bounding box (box, as the pretrained "
                "stage 1 was trained) or by the bounding sphere (sphere); auto: box for RGB, sphere with depth")
      ->capture_default_str()->check(CLI::IsMember({"auto", "box", "sphere"}));
  c->add_option("--cells-head", m.cells_head, "with --stage2 cells: trained (the weights' head on the cells, osop-train stage2m) or none")
      ->check(CLI::IsMember({"none", "trained"}))->capture_default_str();
  c->add_option("--stage1", m.stage1, "stage-1 features: auto (pretrained where the weights have that stage 1), pretrained or scratch")
      ->check(CLI::IsMember({"auto", "pretrained", "scratch"}))->capture_default_str();
  c->add_option("--mask-threshold", m.mask_threshold, "instance seeds: stage-1 pixels above this")
      ->check(CLI::Range(0.01, 0.99))->capture_default_str();
  c->add_option("--mask-grow", m.mask_grow, "instance extent: connected stage-1 pixels above this around those above --mask-threshold")
      ->check(CLI::Range(0.0, 1.0))->capture_default_str();
  c->add_option("--rgb-verify", m.rgb_verify, "RGB hypotheses ranked by their fit (PnP inliers; a template pose: its similarity) "
                "alone (inliers), x the silhouette's fit to stage 1's mask (silhouette), or, with the aligned template pose, x the "
                "alignment's mean cosine (alignment), or that x how well the model's outline at the pose lies on the image's edges (edge), or, the default, the alignment's ranking "
                "times how well each hypothesis's finished (contour-refined) pose splits the image's colours at its silhouette (region)")
      ->check(CLI::IsMember({"silhouette", "inliers", "alignment", "edge", "region"}))->capture_default_str();
  c->add_option("--refine-view", m.refine_view, "RGB template poses: rounds of refining stage 2's template off the bank's grid "
                "(six views rendered a round, the steps halved; 0: off)")
      ->capture_default_str()->check(CLI::Range(0, 8));
  c->add_option("--contour-refine", m.contour_refine, "RGB: each final pose refined on the image (its outline moved to where the colours "
                "change from the object's to the background's, 6-DoF Gauss-Newton), kept where it explains the pixels no worse: search radii, each half the last (0: off)")
      ->capture_default_str()->check(CLI::Range(0, 8));
  c->add_option("--reframe", m.reframe, "rounds of cropping each instance again where its pose puts the model (as the templates "
                "are framed) and estimating again, kept while the fit improves (-1: auto, one round but none where depth verifies several hypotheses or ICP; 0: off)")
      ->capture_default_str()->check(CLI::Range(-1, 4));
  c->add_option("--colour-weight", m.colour_weight, "instances scored x their colour agreement with the object (hue histograms of its "
                "templates and of the image under the stage-1 component) to this power (0: measured, not used)")
      ->capture_default_str()->check(CLI::Range(0.0, 8.0));
  c->add_option("--complete-by-colour", m.complete_window, "each stage-1 component completed by colour: the cells within this x its box's "
                "larger side whose colours its own pixels explain better than the background around them join it (stage 1 finds pieces of "
                "some objects; -1: auto, 1 with depth, off for RGB, where it lost on real photos; 0: off)")
      ->capture_default_str()->check(CLI::Range(-1.0, osop::pipeline::EstimatorOptions::kCompleteWindowMax));
  c->add_option("--merge-gap", m.merge_gap, "each instance also solved as the union of its stage-1 component and the smaller "
                "components within this x its box's larger side, the union kept where it fits better (stage 1 splits some objects "
                "into fragments; -1: auto, 1 with depth, off for RGB; 0: off)")
      ->capture_default_str()->check(CLI::Range(-1.0, osop::pipeline::EstimatorOptions::kMergeGapMax));
  c->add_option("--rgb-rank-exponent", m.rgb_rank_exponent, "RGB: each instance's score divided by (1 + its stage-1 component's "
                "rank, largest first)^this, so that smaller components (fragments, clutter) rank below other images' first ones (0: off, the default; an option that "
                "raised held-out detection F1 and lost on real LM-O, docs/results.md session 28)")
      ->capture_default_str()->check(CLI::Range(0.0, osop::pipeline::EstimatorOptions::kRgbRankExponentMax));
  c->add_option("--rgb-distance-scale", m.rgb_distance_scale, "RGB template poses (aligned, template): the translation times this, "
                "the object moved along its viewing ray (corrects the aligned pose's bias towards the camera; 1: as placed)")
      ->capture_default_str()->check(CLI::Range(osop::pipeline::EstimatorOptions::kRgbDistanceScaleMin, osop::pipeline::EstimatorOptions::kRgbDistanceScaleMax));
  c->add_option("--query-rotations", m.query_rotations, "stage 2 also matches the crop turned by 1 .. N-1 N-ths of the bank's "
                "in-plane step, the best kept: --inplane 6 --query-rotations 6 answers as 36 in-plane templates for the onboarding "
                "cost of 6; 0: auto, as many as make the step 10 deg (6 for --inplane 6, 1 for 36)")
      ->capture_default_str()->check(CLI::Range(0, 12));
  c->add_option("--rgb-pose", m.rgb_pose, "RGB pose from stage 3's matches + PnP (matches), stage 2's template carried into the crop "
                "(template), that template placed by the untrained matcher's alignment (aligned), or the matches near where the template pose "
                "puts them (guided)")
      ->check(CLI::IsMember({"matches", "template", "guided", "aligned"}))->capture_default_str();
  c->add_option("--align", m.align, "the untrained matcher's alignment (the aligned pose, --stage3 pretrained) scores plain cosines, "
                "centred ones (each crop cell's less its mean over the template's object; hypotheses still ranked by the plain score), "
                "or plain ones with the chosen pose's template placed again by centred ones (final)")
      ->check(CLI::IsMember({"plain", "centred", "final"}))->capture_default_str();
  c->add_option("--stage3", m.stage3, "stage 3's matcher (with --rgb-pose matches or guided, and with depth): trained (the head on "
                "osop's backbone) or pretrained (the pretrained extractor's features compared in a local window, untrained)")
      ->check(CLI::IsMember({"trained", "pretrained"}))->capture_default_str();
  c->add_option("--crop-scales", m.crop_scales, "stage-2 crop sizes tried (x bbox / 0.8), the best-matching kept: e.g. 1,1.3")
      ->delimiter(',')->check(CLI::Range(0.5, 3.0))->capture_default_str();
  c->add_option("--stage1-scale", m.stage1_scale, "stage-1 input size relative to the image, at most 640 px a side "
                "(0: auto, 1 for RGB and 0.5 with depth)")
      ->check(CLI::Range(0.0, 1.0))->capture_default_str();
  c->add_option("--stage1-second-scale", m.stage1_second_scale, "a second stage-1 pass at this input size, its map fused with the "
                "first's (-1: auto, 0.5 for RGB when the first pass is larger, none with depth; 0: none)")
      ->check(CLI::Range(-1.0, 1.0))->capture_default_str();
  c->add_option("--stage1-third-scale", m.stage1_third_scale, "a third stage-1 pass at this input size (with a second pass), fused "
                "in as the second is or growing the large components (--stage1-third-grows-from) (-1: auto, half the second's for RGB, none "
                "with depth; 0: none; an option that gained on held-out renders and lost on real LM-O photos, docs/results.md sessions 22, 34)")
      ->check(CLI::Range(-1.0, 1.0))->capture_default_str();
  c->add_option("--stage1-third-grows-from", m.stage1_third_grows_from, "with a third pass: it only grows the stage-1 components of "
                "the first two passes whose box's larger side is at least this many pixels of the first pass's input, into the three "
                "passes' map (0: off, the third fused in as the second; needs --stage1-fuse max; 0.75 and 80: held-out renders gained, "
                "real LM-O photos lost, docs/results.md session 34)")
      ->check(CLI::Range(0.0, osop::pipeline::EstimatorOptions::kStage1ThirdGrowsFromMax))->capture_default_str();
  c->add_option("--stage1-fuse", m.stage1_fuse, "how the two stage-1 passes' maps are fused: max, mean, grow (max, instances "
                "started by the first pass only) or frame (max, instances framed by the first pass)")
      ->check(CLI::IsMember({"max", "mean", "grow", "frame"}))->capture_default_str();
  c->add_option("--max-instances", m.max_instances, "stage-1 components tried per object and image, largest first")
      ->check(CLI::Range(1, 100))->capture_default_str();
}

Command add_estimate(CLI::App& app) {
  auto a = std::make_shared<osop::cli::EstimateArgs>();
  CLI::App* c = app.add_subcommand("estimate", "estimate the poses of a model's instances in one image");
  add_model_options(c, a->m);
  c->add_option("--model", a->model, "textured model (.ply, .obj, .gltf, .glb)")->required();
  c->add_option("--units", a->units, "units of the model file: mm, cm or m")->capture_default_str()->check(units_check());
  c->add_option("--cache", a->cache, "onboarding cache folder (default: MODEL's folder / STEM.osop)");
  c->add_option("--rgb", a->rgb, "image (PNG, JPEG, ...)")->required();
  c->add_option("--depth", a->depth, "16-bit depth PNG of the same size");
  c->add_option("--depth-scale", a->depth_scale, "mm per depth unit")->capture_default_str();
  c->add_option("--camera", a->camera, "intrinsics JSON: {fx, fy, cx, cy} or {cam_K: [...]}");
  c->add_option("--K", a->K, "intrinsics fx,fy,cx,cy");
  c->add_option("--out", a->out, "result JSON");
  c->add_option("--vis", a->vis, "overlay PNG (mask, cuboids, matches, template)");
  return {c, [a] { return osop::cli::cmd_estimate(*a); }};
}

Command add_demo(CLI::App& app) {
  auto a = std::make_shared<osop::cli::DemoArgs>();
  CLI::App* c = app.add_subcommand("demo", "render a scene of the bundled demo object, estimate its pose, print the error");
  a->m.views = 162;  // the defaults otherwise (162 x 6 templates, 6 turned crops): onboarded in seconds
  add_model_options(c, a->m);
  c->add_option("--out", a->out, "output folder (overlays, scene, cache)")->capture_default_str();
  c->add_option("--seed", a->seed, "scene seed")->capture_default_str();
  return {c, [a] { return osop::cli::cmd_demo(*a); }};
}

Command add_run_bop(CLI::App& app) {
  auto a = std::make_shared<osop::cli::RunBopArgs>();
  CLI::App* c = app.add_subcommand("run-bop", "estimate every target of a BOP split into a results CSV (resumable)");
  add_model_options(c, a->m);
  osop::cli::add_split_options(c, a->split);
  c->add_option("--cache", a->cache, "onboarding cache (default: OUT's folder / osop-cache)");
  c->add_flag("--depth", a->split.depth, "use depth maps where the split has them (Kabsch instead of PnP)");
  add_source_options(c, a->from_source, a->source_units);
  c->add_option("--detection-box", a->detection_box, "the 2D detections' boxes (OUT.detections.json): stage 1's component (stage1) "
                "or the model projected at the estimated pose, occluded parts included (pose; better on held-out renders, worse on real LM-O: "
                "docs/results.md session 28; where a pose projects to nothing in the image, its stage-1 box; each entry's pose_box says which), "
                "or the part of the pose's silhouette whose colours are the object's (visible; where too few pixels are, stage 1's box; visible_box says which)")
      ->capture_default_str()->check(CLI::IsMember({"pose", "stage1", "visible"}));
  return {c, [a] { return osop::cli::cmd_run_bop(*a); }};
}

Command add_eval_stages(CLI::App& app) {
  auto a = std::make_shared<osop::cli::EvalStagesArgs>();
  CLI::App* c = app.add_subcommand("eval-stages", "held-out metrics of each network stage on a BOP split (GT-fed)");
  c->add_option("--dataset", a->dataset, "BOP dataset folder")->required();
  c->add_option("--split", a->split, "split folder")->capture_default_str();
  c->add_option("--targets", a->targets, "targets JSON (default: DATASET/test_targets_bop19.json)");
  c->add_option("--weights", a->weights, "network weights (default: the shipped ones)");
  c->add_option("--cache", a->cache, "onboarding cache folder")->capture_default_str();
  c->add_option("--objects", a->objects, "only these object ids (the others are loaded as occluders only, not onboarded)");
  c->add_option("--views", a->views, "template viewpoints")->capture_default_str()->check(CLI::Range(1, 100000));
  c->add_option("--inplane", a->inplane, "in-plane rotations")->capture_default_str()->check(CLI::Range(1, 360));
  c->add_option("--max-targets", a->max_targets, "stop after this many instances");
  c->add_option("--stage1", a->stage1, "stage-1 features: auto, pretrained or scratch (as estimate's --stage1)")
      ->check(CLI::IsMember({"auto", "pretrained", "scratch"}))->capture_default_str();
  c->add_flag("--cells-unmasked", a->cells_unmasked, "as estimate's --cells-unmasked");
  c->add_option("--cells-weight", a->cells_weight, "as estimate's --cells-weight")->check(CLI::IsMember({"auto", "none", "template"}))->capture_default_str();
  c->add_option("--cells-head", a->cells_head, "as estimate's --cells-head")->check(CLI::IsMember({"none", "trained"}))->capture_default_str();
  c->add_option("--mask-grow", a->mask_grow, "as estimate's --mask-grow")->check(CLI::Range(0.0, 1.0))->capture_default_str();
  c->add_option("--stage1-scale", a->stage1_scale, "as estimate's --stage1-scale")->check(CLI::Range(0.0, 1.0))->capture_default_str();
  c->add_option("--stage1-second-scale", a->stage1_second_scale, "as estimate's --stage1-second-scale")->check(CLI::Range(-1.0, 1.0))->capture_default_str();
  c->add_option("--stage1-third-scale", a->stage1_third_scale, "as estimate's --stage1-third-scale")->check(CLI::Range(-1.0, 1.0))->capture_default_str();
  c->add_option("--stage1-third-grows-from", a->stage1_third_grows_from, "as estimate's --stage1-third-grows-from")
      ->check(CLI::Range(0.0, osop::pipeline::EstimatorOptions::kStage1ThirdGrowsFromMax))->capture_default_str();
  c->add_option("--stage1-fuse", a->stage1_fuse, "as estimate's --stage1-fuse")->check(CLI::IsMember({"max", "mean", "grow", "frame"}))->capture_default_str();
  c->add_option("--framing", a->framing, "template framing: bbox (as the estimator crops) or sphere")
      ->check(CLI::IsMember({"bbox", "sphere"}))->capture_default_str();
  c->add_option("--pretrained", a->pretrained, "TFLite MobileNetV2 for the untrained-cells floor (default: ../shared/data/pretrained)");
  c->add_option("--cells-input", a->cells_input, "crop side fed to the pretrained network")->capture_default_str();
  c->add_option("--stage3-blocks", a->stage3_blocks, "the untrained stage 3's MobileNetV2 blocks (nets::PretrainedMatchOptions)")
      ->delimiter(',')->check(CLI::Range(0, 16))->capture_default_str();
  c->add_option("--stage3-radius", a->stage3_radius, "the untrained stage 3's search radius, in 2-px steps of the 64-px template")
      ->check(CLI::Range(1, 31))->capture_default_str();
  c->add_flag("--stage3-align-centred", a->stage3_align_centred, "the untrained stage 3's alignment on cosines less each cell's mean (as the estimator "
              "places its chosen RGB pose by default, --align final; without the flag: plain cosines, as it chooses)");
  c->add_flag("--stage3-no-align", a->stage3_no_align, "the untrained stage 3 without its alignment: each pixel searches --stage3-radius");
  c->add_option("--refine-view", a->refine_view, "stage 2's view refinement (the estimator's --refine-view), rounds; 0: off")
      ->capture_default_str()->check(CLI::Range(0, 8));
  c->add_option("--reframe", a->reframe, "the estimator's --reframe (each instance cropped again where its pose puts the model), rounds (-1: auto, one round for RGB; 0: off)")
      ->capture_default_str()->check(CLI::Range(-1, 4));
  c->add_option("--query-rotations", a->query_rotations, "stage 2's turned crops per bank in-plane step (the estimator's --query-rotations; 0: auto)")
      ->capture_default_str()->check(CLI::Range(0, 12));
  c->add_flag("--no-floors", a->no_floors, "skip the stage-2 floor rows (raw pixels, HOG, untrained cells: each describes every template again)");
  c->add_option("--stage3-local-radius", a->stage3_local_radius, "the untrained stage 3's search radius around its alignment")
      ->check(CLI::Range(0, 31))->capture_default_str();
  add_source_options(c, a->from_source, a->source_units);
  return {c, [a] { return osop::cli::cmd_eval_stages(*a); }};
}

Command add_classify(CLI::App& app) {
  auto a = std::make_shared<osop::cli::ClassifyArgs>();
  CLI::App* c = app.add_subcommand("classify", "top-5 ImageNet classes of images by a TFLite classifier (an imported network's check)");
  c->add_option("--tflite", a->tflite, "TFLite classifier (e.g. ../shared/data/pretrained/mobilenet_v2_1.0_224_quant.tflite)")
      ->required()->check(CLI::ExistingFile);
  c->add_option("--labels", a->labels, "one label per line (default: a *labels.txt beside the model with as many lines as classes)");
  c->add_option("--top", a->top, "classes to print")->capture_default_str();
  c->add_flag("--json", a->json, "print JSON instead of text");
  c->add_flag("--profile", a->profile, "per-layer GPU times of the first image (on stderr)");
  c->add_option("images", a->images, "images (any size; resized to the network input)")->required()->check(CLI::ExistingFile);
  return {c, [a] { return osop::cli::cmd_classify(*a); }};
}

Command add_tflite_info(CLI::App& app) {
  auto path = std::make_shared<std::string>();
  CLI::App* c = app.add_subcommand("tflite", "print a TFLite model's graph (operators, tensors, quantization)");
  c->add_option("file", *path, "the .tflite file")->required()->check(CLI::ExistingFile);
  return {c, [path] { return osop::cli::cmd_tflite_info(*path); }};
}

Command add_import_tflite(CLI::App& app) {
  struct Args {
    std::string in, out;
    int blocks = 17;
    bool f32 = false;
  };
  auto a = std::make_shared<Args>();
  CLI::App* c = app.add_subcommand("import-tflite", "convert a TFLite MobileNetV2 (ImageNet or DeepLab) into osop weights");
  c->add_option("file", a->in, "the .tflite file")->required()->check(CLI::ExistingFile);
  c->add_option("--out", a->out, "safetensors file to write")->required();
  c->add_option("--blocks", a->blocks, "blocks to keep (13: up to stride 16)")->check(CLI::Range(1, 17))->capture_default_str();
  c->add_flag("--f32", a->f32, "store float32 (default float16)");
  return {c, [a] { return osop::cli::cmd_import_tflite(a->in, a->out, a->blocks, !a->f32); }};
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"osop: one-shot 6-DoF object pose estimation on a Vulkan compute engine"};
  app.require_subcommand(1);
  app.footer(
      "environment:\n"
      "  OSOP_DEVICE=<index|name>   choose a Vulkan device (default: a GPU if present, else lavapipe)\n"
      "  OSOP_VALIDATION=1          enable the Vulkan validation layer");
  const std::vector<Command> commands = {add_devices(app),  add_onboard(app),     add_synth(app),     add_eval(app),
                                         add_estimate(app), add_demo(app),        add_run_bop(app),   add_eval_stages(app),
                                         add_classify(app), add_tflite_info(app), add_import_tflite(app)};
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  try {
    for (const Command& c : commands)
      if (*c.app) return c.run();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "osop: %s\n", e.what());
    return 1;
  }
  return 2;
}
