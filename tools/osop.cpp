// osop: the command-line tool.
//   osop devices                         list Vulkan devices and their limits
//   osop onboard MODEL --out DIR [...]   render all templates of a model into a TemplateBank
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

#include "estimate_commands.hpp"
#include "split_options.hpp"
#include "eval_stages.hpp"
#include "tflite_commands.hpp"
#include "render/onboarding.hpp"
#include "render/synth.hpp"
#include "eval/bop_eval.hpp"
#include "render/rasterizer.hpp"
#include <memory>
#include <nlohmann/json.hpp>
#include "vk/capabilities.hpp"
#include "vk/context.hpp"
#include "io/progress.hpp"
#include "vk/scheduler.hpp"

namespace {

int cmd_devices() {
  const auto devices = osop::vk::list_devices();
  osop::vk::Context ctx;
  for (const auto& d : devices)
    std::printf("%s[%u] %s\n", d.index == ctx.device_index() ? "* " : "  ", d.index, d.caps.summary().c_str());
  return 0;
}

int cmd_onboard(const std::string& model, const std::string& out_dir, osop::OnboardOptions o, const std::string& units,
                bool force) {
  o.mesh.unit = osop::parse_length_unit(units);
  const std::string bank_path = (std::filesystem::path(out_dir) / "templates.osopbank").string();
  if (!std::filesystem::exists(model)) throw std::runtime_error("model file '" + model + "' does not exist");
  if (!force && osop::bank_is_current(bank_path, model, o)) {
    std::printf("%s is up to date (same model and parameters); --force rebuilds it\n", bank_path.c_str());
    return 0;
  }
  osop::vk::Context ctx;
  osop::vk::Scheduler sched(ctx);
  osop::Progress progress("rendering templates");
  const osop::TemplateBank bank = osop::onboard(ctx, sched, model, o, progress.callback());
  progress.finish();
  const double render_s = progress.seconds();
  bank.save(bank_path);
  std::printf("onboarded %s: %zu templates (%d views x %d in-plane) at %dx%d in %.1f s (%.0f templates/s), "
              "saved %s in %.1f s total\n",
              model.c_str(), bank.count(), o.views.views, o.views.inplane, o.views.size, o.views.size, render_s,
              bank.count() / render_s, bank_path.c_str(), progress.seconds());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"osop: one-shot 6-DoF object pose estimation on a Vulkan compute engine"};
  app.require_subcommand(1);
  app.footer(
      "environment:\n"
      "  OSOP_DEVICE=<index|name>   choose a Vulkan device (default: a GPU if present, else lavapipe)\n"
      "  OSOP_VALIDATION=1          enable the Vulkan validation layer");
  CLI::App* devices = app.add_subcommand("devices", "list Vulkan devices and their limits; * marks the one osop uses");

  CLI::App* onboard = app.add_subcommand("onboard", "render every template of a model into DIR/templates.osopbank");
  std::string model, out_dir, units = "mm";
  bool force = false;
  osop::OnboardOptions o;
  onboard->add_option("model", model, "textured model: .ply, .obj, .gltf or .glb")->required();
  onboard->add_option("--out", out_dir, "output folder")->required();
  onboard->add_option("--views", o.views.views, "viewpoints on the sphere (an icosphere count such as 2562, else a Fibonacci sphere)")
      ->capture_default_str()->check(CLI::Range(1, 1000000));
  onboard->add_option("--inplane", o.views.inplane, "in-plane rotations per viewpoint")->capture_default_str()->check(CLI::Range(1, 360));
  onboard->add_option("--size", o.views.size, "template side in pixels")->capture_default_str()->check(CLI::Range(8, 1024));
  onboard->add_option("--distance", o.views.distance_factor, "camera distance in model diameters")->capture_default_str();
  onboard->add_option("--units", units, "units of the model file: mm, cm or m (YCB and glTF models are in m)")
      ->capture_default_str()->check(CLI::IsMember({"mm", "cm", "m"}));
  onboard->add_flag("--force", force, "rebuild even when the bank is up to date");

  CLI::App* synth = app.add_subcommand("synth", "render synthetic scenes in BOP format from a folder of meshes");
  osop::SynthOptions so;
  std::string synth_units = "mm";
  synth->add_option("--models", so.models_dir, "folder of .ply/.obj/.gltf/.glb models (searched recursively)")->required();
  synth->add_option("--out", so.out_dir, "dataset folder to write")->required();
  synth->add_option("--split", so.split, "split folder name")->capture_default_str();
  synth->add_option("--backgrounds", so.backgrounds_dir, "folder of photos (default: procedural textures)");
  synth->add_flag("--camera-effects", so.camera_effects, "a camera's look: colour cast, exposure, defocus blur, sensor noise (same scenes)");
  synth->add_option("--scenes", so.scenes, "scenes")->capture_default_str()->check(CLI::Range(1, 100000));
  synth->add_option("--images", so.images, "images per scene")->capture_default_str()->check(CLI::Range(1, 100000));
  synth->add_option("--objects", so.objects, "objects per image")->capture_default_str()->check(CLI::Range(1, 255));
  synth->add_option("--width", so.width, "image width")->capture_default_str()->check(CLI::Range(16, 8192));
  synth->add_option("--height", so.height, "image height")->capture_default_str()->check(CLI::Range(16, 8192));
  synth->add_option("--seed", so.seed, "random seed")->capture_default_str();
  synth->add_option("--units", synth_units, "units of the model files: mm, cm or m")
      ->capture_default_str()->check(CLI::IsMember({"mm", "cm", "m"}));

  CLI::App* eval = app.add_subcommand("eval", "score a BOP results CSV on a BOP dataset split, as the BOP toolkit does");
  std::string dataset, results;
  bool as_json = false;
  osop::eval::EvalOptions eo;
  eval->add_option("--dataset", dataset, "BOP dataset folder (with models_eval/ or models/)")->required();
  eval->add_option("--results", results, "results CSV: scene_id,im_id,obj_id,score,R,t,time")->required();
  eval->add_option("--split", eo.split, "split folder")->capture_default_str();
  eval->add_option("--targets", eo.targets_file, "targets JSON (default: DATASET/test_targets_bop19.json)");
  eval->add_option("--visib-gt-min", eo.visib_gt_min,
                   "minimum visible fraction of a valid GT; -1 (the default) keeps the inst_count most visible")
      ->capture_default_str();
  eval->add_option("--detections", eo.detections_file,
                   "2D detections (COCO-style JSON: scene_id, image_id, category_id, score, bbox) to score as well");
  eval->add_flag("--json", as_json, "print the scores as JSON");

  // The estimator's commands share the network / template options.
  auto model_options = [](CLI::App* c, osop::cli::ModelArgs& m) {
    c->add_option("--weights", m.weights, "network weights (default: $OSOP_WEIGHTS, else assets/weights/osop.safetensors)");
    c->add_option("--views", m.views, "stage-2 template viewpoints (2562 for the paper's 92K templates)")->capture_default_str()
        ->check(CLI::Range(1, 100000));
    c->add_option("--inplane", m.inplane, "in-plane rotations per viewpoint")->capture_default_str()->check(CLI::Range(1, 360));
    c->add_option("--hypotheses", m.hypotheses, "templates verified in stages 3-4 (paper: 25)")->capture_default_str()
        ->check(CLI::Range(1, 100));
    c->add_flag("--icp", m.icp, "refine with point-to-plane ICP (needs depth)");
    c->add_flag("--profile", m.profile, "print per-layer GPU times of stage 1");
    c->add_option("--stage2", m.stage2, "stage-2 descriptor: cells (the pretrained MobileNetV2, untrained) or trained (osop's stage 2)")
        ->check(CLI::IsMember({"cells", "trained"}))->capture_default_str();
    c->add_flag("--cells-unmasked", m.cells_unmasked, "with --stage2 cells: keep the crop's background instead of the stage-1 mask");
    c->add_option("--cells-weight", m.cells_weight, "with --stage2 cells: template (each template's cells weighted by its own mask), none, "
                  "or auto (template for RGB, none with depth)")
        ->check(CLI::IsMember({"auto", "none", "template"}))->capture_default_str();
    c->add_option("--pretrained", m.pretrained, "pretrained extractor (default: $OSOP_PRETRAINED, else assets/pretrained)");
    c->add_option("--stage1", m.stage1, "stage-1 features: auto (pretrained where the weights have that stage 1), pretrained or scratch")
        ->check(CLI::IsMember({"auto", "pretrained", "scratch"}))->capture_default_str();
    c->add_option("--mask-grow", m.mask_grow, "instance extent: connected stage-1 pixels above this around those above 0.5")
        ->check(CLI::Range(0.0, 1.0))->capture_default_str();
    c->add_option("--rgb-verify", m.rgb_verify, "RGB hypotheses ranked by PnP inliers x the silhouette's fit to stage 1's mask, or by inliers")
        ->check(CLI::IsMember({"silhouette", "inliers"}))->capture_default_str();
    c->add_option("--rgb-pose", m.rgb_pose, "RGB pose from stage 3's matches + PnP (matches), stage 2's template carried into the crop "
                  "(template), or the matches near where that template pose puts them (guided)")
        ->check(CLI::IsMember({"matches", "template", "guided"}))->capture_default_str();
    c->add_option("--crop-scales", m.crop_scales, "stage-2 crop sizes tried (x bbox / 0.8), the best-matching kept: e.g. 1,1.3")
        ->delimiter(',')->check(CLI::Range(0.5, 3.0))->capture_default_str();
    c->add_option("--stage1-scale", m.stage1_scale, "stage-1 input size relative to the image (at most 640 px a side)")
        ->check(CLI::Range(0.05, 1.0))->capture_default_str();
  };
  CLI::App* estimate = app.add_subcommand("estimate", "estimate the poses of a model's instances in one image");
  osop::cli::EstimateArgs ea;
  model_options(estimate, ea.m);
  estimate->add_option("--model", ea.model, "textured model (.ply, .obj, .gltf, .glb)")->required();
  estimate->add_option("--units", ea.units, "units of the model file: mm, cm or m")->capture_default_str()
      ->check(CLI::IsMember({"mm", "cm", "m"}));
  estimate->add_option("--cache", ea.cache, "onboarding cache folder (default: MODEL's folder / STEM.osop)");
  estimate->add_option("--rgb", ea.rgb, "image (PNG, JPEG, ...)")->required();
  estimate->add_option("--depth", ea.depth, "16-bit depth PNG of the same size");
  estimate->add_option("--depth-scale", ea.depth_scale, "mm per depth unit")->capture_default_str();
  estimate->add_option("--camera", ea.camera, "intrinsics JSON: {fx, fy, cx, cy} or {cam_K: [...]}");
  estimate->add_option("--K", ea.K, "intrinsics fx,fy,cx,cy");
  estimate->add_option("--out", ea.out, "result JSON");
  estimate->add_option("--vis", ea.vis, "overlay PNG (mask, cuboids, matches, template)");

  CLI::App* demo = app.add_subcommand("demo", "render a scene of the bundled demo object, estimate its pose, print the error");
  osop::cli::DemoArgs da;
  da.m.views = 162;
  model_options(demo, da.m);
  demo->add_option("--out", da.out, "output folder (overlays, scene, cache)")->capture_default_str();
  demo->add_option("--seed", da.seed, "scene seed")->capture_default_str();

  CLI::App* run_bop = app.add_subcommand("run-bop", "estimate every target of a BOP split into a results CSV (resumable)");
  osop::cli::RunBopArgs ra;
  model_options(run_bop, ra.m);
  osop::cli::add_split_options(run_bop, ra.split);
  run_bop->add_option("--cache", ra.cache, "onboarding cache (default: OUT's folder / osop-cache)");
  run_bop->add_flag("--depth", ra.split.depth, "use depth maps where the split has them (Kabsch instead of PnP)");
  run_bop->add_flag("--from-source", ra.from_source, "onboard the files osop synth rendered (models_info.json source: textures kept)");
  run_bop->add_option("--source-units", ra.source_units, "units of those files")->check(CLI::IsMember({"mm", "cm", "m"}))->capture_default_str();

  CLI::App* stages = app.add_subcommand("eval-stages", "held-out metrics of each network stage on a BOP split (GT-fed)");
  osop::cli::EvalStagesArgs sa;
  stages->add_option("--dataset", sa.dataset, "BOP dataset folder")->required();
  stages->add_option("--split", sa.split, "split folder")->capture_default_str();
  stages->add_option("--targets", sa.targets, "targets JSON (default: DATASET/test_targets_bop19.json)");
  stages->add_option("--weights", sa.weights, "network weights (default: the shipped ones)");
  stages->add_option("--cache", sa.cache, "onboarding cache folder")->capture_default_str();
  stages->add_option("--objects", sa.objects, "only these object ids");
  stages->add_option("--views", sa.views, "template viewpoints")->capture_default_str();
  stages->add_option("--inplane", sa.inplane, "in-plane rotations")->capture_default_str();
  stages->add_option("--max-targets", sa.max_targets, "stop after this many instances");
  stages->add_option("--stage1", sa.stage1, "stage-1 features: auto, pretrained or scratch (as estimate's --stage1)")
      ->check(CLI::IsMember({"auto", "pretrained", "scratch"}))->capture_default_str();
  stages->add_flag("--cells-unmasked", sa.cells_unmasked, "as estimate's --cells-unmasked");
  stages->add_option("--cells-weight", sa.cells_weight, "as estimate's --cells-weight")->check(CLI::IsMember({"auto", "none", "template"}))->capture_default_str();
  stages->add_option("--mask-grow", sa.mask_grow, "as estimate's --mask-grow")->check(CLI::Range(0.0, 1.0))->capture_default_str();
  stages->add_option("--stage1-scale", sa.stage1_scale, "as estimate's --stage1-scale")->check(CLI::Range(0.05, 1.0))->capture_default_str();
  stages->add_option("--framing", sa.framing, "template framing: bbox (as the estimator crops) or sphere")
      ->check(CLI::IsMember({"bbox", "sphere"}))->capture_default_str();
  stages->add_option("--pretrained", sa.pretrained, "TFLite MobileNetV2 for the untrained-cells floor (default: ../shared/data/pretrained)");
  stages->add_option("--cells-input", sa.cells_input, "crop side fed to the pretrained network")->capture_default_str();
  stages->add_flag("--from-source", sa.from_source, "onboard the files osop synth rendered (models_info.json source: textures kept)");
  stages->add_option("--source-units", sa.source_units, "units of those files")->check(CLI::IsMember({"mm", "cm", "m"}))->capture_default_str();

  CLI::App* classify = app.add_subcommand("classify", "top-5 ImageNet classes of images by a TFLite classifier (an imported network's check)");
  osop::cli::ClassifyArgs ca;
  classify->add_option("--tflite", ca.tflite, "TFLite classifier (e.g. ../shared/data/pretrained/mobilenet_v2_1.0_224_quant.tflite)")
      ->required()->check(CLI::ExistingFile);
  classify->add_option("--labels", ca.labels, "one label per line (default: a *labels.txt beside the model with as many lines as classes)");
  classify->add_option("--top", ca.top, "classes to print")->capture_default_str();
  classify->add_flag("--json", ca.json, "print JSON instead of text");
  classify->add_flag("--profile", ca.profile, "per-layer GPU times of the first image (on stderr)");
  classify->add_option("images", ca.images, "images (any size; resized to the network input)")->required()->check(CLI::ExistingFile);
  CLI::App* tflite_info = app.add_subcommand("tflite", "print a TFLite model's graph (operators, tensors, quantization)");
  std::string tflite_path;
  tflite_info->add_option("file", tflite_path, "the .tflite file")->required()->check(CLI::ExistingFile);

  CLI::App* import_tflite = app.add_subcommand("import-tflite", "convert a TFLite MobileNetV2 (ImageNet or DeepLab) into osop weights");
  std::string import_in, import_out;
  int import_blocks = 17;
  bool import_f32 = false;
  import_tflite->add_option("file", import_in, "the .tflite file")->required()->check(CLI::ExistingFile);
  import_tflite->add_option("--out", import_out, "safetensors file to write")->required();
  import_tflite->add_option("--blocks", import_blocks, "blocks to keep (13: up to stride 16)")->check(CLI::Range(1, 17))->capture_default_str();
  import_tflite->add_flag("--f32", import_f32, "store float32 (default float16)");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  try {
    if (*devices) return cmd_devices();
    if (*onboard) return cmd_onboard(model, out_dir, o, units, force);
    if (*estimate) return osop::cli::cmd_estimate(ea);
    if (*demo) return osop::cli::cmd_demo(da);
    if (*run_bop) return osop::cli::cmd_run_bop(ra);
    if (*stages) return osop::cli::cmd_eval_stages(sa);
    if (*classify) return osop::cli::cmd_classify(ca);
    if (*tflite_info) return osop::cli::cmd_tflite_info(tflite_path);
    if (*import_tflite) return osop::cli::cmd_import_tflite(import_in, import_out, import_blocks, !import_f32);
    if (*eval) {
      const auto ests = osop::bop::read_results(results);
      // The rasterizer renders model depth for VSD; without a Vulkan device VSD is skipped.
      std::unique_ptr<osop::vk::Context> ctx;
      std::unique_ptr<osop::vk::Scheduler> sched;
      std::unique_ptr<osop::Rasterizer> raster;
      try {
        ctx = std::make_unique<osop::vk::Context>();
        sched = std::make_unique<osop::vk::Scheduler>(*ctx);
        raster = std::make_unique<osop::Rasterizer>(*ctx, *sched);
      } catch (const std::exception& e) {
        std::fprintf(stderr, "osop: warning: %s; VSD will be skipped\n", e.what());
      }
      const osop::eval::EvalResult r = osop::eval::evaluate(dataset, ests, eo, raster.get());
      if (as_json) {
        nlohmann::json j;
        j["targets"] = r.targets;
        j["estimates_considered"] = r.estimates_considered;
        for (const auto& m : r.metrics) {
          j["AR_" + m.name] = m.ar;
          j["recalls_" + m.name] = m.recalls;
          for (const auto& [obj, a] : m.ar_per_object) j["per_object"][std::to_string(obj)]["AR_" + m.name] = a;
        }
        j["AR"] = r.ar;
        j["AR_note"] = r.vsd_note.empty() ? "mean of AR_VSD, AR_MSSD and AR_MSPD" : "mean of AR_MSSD and AR_MSPD; " + r.vsd_note;
        j["add_s_correct"] = r.add_correct;
        for (const auto& [obj, c] : r.add_per_object) j["per_object"][std::to_string(obj)]["add_s_correct"] = {c.first, c.second};
        j["mean_time_s"] = r.mean_time_s;
        if (r.has_detection)
          j["detection"] = {{"precision", r.detection.precision}, {"recall", r.detection.recall},
                            {"f1", r.detection.best_f1}, {"threshold", r.detection.threshold},
                            {"max_recall", r.detection.max_recall}, {"gt", r.detection.gt_count},
                            {"detections", r.detection.detection_count}};
        std::printf("%s\n", j.dump(2).c_str());
        return 0;
      }
      std::printf("targets %d, estimates considered %d (visib_gt_min %g)\n", r.targets, r.estimates_considered,
                  eo.visib_gt_min);
      for (const auto& m : r.metrics) std::printf("AR_%s  %.6f\n", m.name.c_str(), m.ar);
      if (r.vsd_note.empty())
        std::printf("AR      %.6f  (mean of AR_VSD, AR_MSSD and AR_MSPD)\n", r.ar);
      else
        std::printf("AR      %.6f  (mean of AR_MSSD and AR_MSPD)\n%s\n", r.ar, r.vsd_note.c_str());
      std::printf("ADD(-S)@0.1d  %d / %d correct (%.4f)\n", r.add_correct, r.targets,
                  r.targets ? double(r.add_correct) / r.targets : 0.0);
      std::printf("%6s", "obj");
      for (const auto& m : r.metrics) std::printf(" %9s", ("AR_" + m.name).c_str());
      std::printf(" %14s\n", "ADD(-S)@0.1d");
      for (const auto& [obj, c] : r.add_per_object) {
        std::printf("%6d", obj);
        for (const auto& m : r.metrics) std::printf(" %9.4f", m.ar_per_object.at(obj));
        std::printf(" %7d / %-5d\n", c.first, c.second);
      }
      if (r.mean_time_s >= 0) std::printf("mean time per image %.3f s\n", r.mean_time_s);
      if (r.has_detection)
        std::printf("2D detection (IoU >= 0.5, %d GT boxes, %d detections): precision %.4f, recall %.4f, "
                    "F1 %.4f at score >= %.4f; best recall %.4f\n",
                    r.detection.gt_count, r.detection.detection_count, r.detection.precision, r.detection.recall,
                    r.detection.best_f1, r.detection.threshold, r.detection.max_recall);
      return 0;
    }
    if (*synth) {
      so.unit_to_mm = osop::unit_to_mm(osop::parse_length_unit(synth_units));
      osop::vk::Context ctx;
      osop::vk::Scheduler sched(ctx);
      osop::Progress progress("synth");
      so.progress = progress.callback();
      const osop::SynthStats st = osop::synthesize(ctx, sched, so);
      progress.finish();
      std::printf("wrote %d images with %d object instances to %s in %.1f s\n", st.images, st.instances,
                  so.out_dir.c_str(), st.seconds);
      return 0;
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "osop: %s\n", e.what());
    return 1;
  }
  return 2;
}
