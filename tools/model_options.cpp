#include "model_options.hpp"

#include <cstdlib>
#include <filesystem>
#include <stdexcept>

namespace osop::cli {

namespace {
void check_member(const char* name, const std::string& v, std::initializer_list<const char*> choices) {
  std::string list;
  for (const char* c : choices) {
    if (v == c) return;
    list += list.empty() ? c : std::string(", ") + c;
  }
  throw std::invalid_argument(std::string(name) + " must be one of " + list + ", not '" + v + "'");
}
}  // namespace

void check_model_args(const ModelArgs& m, bool with_depth) {
  if (m.views < 1 || m.views > 100000) throw std::invalid_argument("views must be in [1, 100000], not " + std::to_string(m.views));
  if (m.inplane < 1 || m.inplane > 360) throw std::invalid_argument("inplane must be in [1, 360], not " + std::to_string(m.inplane));
  if (m.contour_refine < 0 || m.contour_refine > 8)
    throw std::invalid_argument("contour_refine must be in [0, 8] (0: off), not " + std::to_string(m.contour_refine));
  if (m.hypotheses < 0 || m.hypotheses > 100)
    throw std::invalid_argument("hypotheses must be 0 (auto) or in [1, 100], not " + std::to_string(m.hypotheses));
  check_member("stage2", m.stage2, {"cells", "trained"});
  check_member("cells_weight", m.cells_weight, {"auto", "none", "template"});
  check_member("stage1_grid", m.stage1_grid, {"auto", "box", "sphere"});
  check_member("cells_head", m.cells_head, {"none", "trained"});
  check_member("stage1", m.stage1, {"auto", "pretrained", "scratch"});
  check_member("rgb_pose", m.rgb_pose, {"matches", "template", "guided", "aligned"});
  check_member("stage3", m.stage3, {"trained", "pretrained"});
  check_member("align", m.align, {"plain", "centred", "final"});
  check_member("rgb_verify", m.rgb_verify, {"inliers", "silhouette", "alignment", "edge", "region"});
  if (m.query_rotations < 0 || m.query_rotations > 12)
    throw std::invalid_argument("query_rotations must be in [0, 12] (0: auto), not " + std::to_string(m.query_rotations));
  if (m.refine_view < 0 || m.refine_view > 8) throw std::invalid_argument("refine_view must be in [0, 8] rounds, not " + std::to_string(m.refine_view));
  if (m.reframe < -1 || m.reframe > 4)
    throw std::invalid_argument("reframe must be -1 (auto) or in [0, 4] rounds, not " + std::to_string(m.reframe));
  if (!(m.colour_weight >= 0 && m.colour_weight <= 8))
    throw std::invalid_argument("colour_weight must be in [0, 8], not " + std::to_string(m.colour_weight));
  pipeline::check_rgb_distance_scale(m.rgb_distance_scale);
  pipeline::check_rgb_rank_exponent(m.rgb_rank_exponent);
  pipeline::check_merge_gap(m.merge_gap);
  pipeline::check_complete_window(m.complete_window);
  if (!(m.mask_grow >= 0 && m.mask_grow <= 1)) throw std::invalid_argument("mask_grow must be in [0, 1], not " + std::to_string(m.mask_grow));
  if (!(m.stage1_scale == 0 || (m.stage1_scale >= 0.05 && m.stage1_scale <= 1)))
    throw std::invalid_argument("stage1_scale must be 0 (auto) or in [0.05, 1], not " + std::to_string(m.stage1_scale));
  if (!(m.stage1_second_scale == -1 || m.stage1_second_scale == 0 || (m.stage1_second_scale >= 0.05 && m.stage1_second_scale <= 1)))
    throw std::invalid_argument("stage1_second_scale must be -1 (auto), 0 (none) or in [0.05, 1], not " + std::to_string(m.stage1_second_scale));
  if (!(m.stage1_third_scale == -1 || m.stage1_third_scale == 0 || (m.stage1_third_scale >= 0.05 && m.stage1_third_scale <= 1)))
    throw std::invalid_argument("stage1_third_scale must be -1 (auto), 0 (none) or in [0.05, 1], not " + std::to_string(m.stage1_third_scale));
  if (m.stage1_third_scale > 0 && estimator_options(m).stage1_second_scale_for(with_depth) <= 0)
    throw std::invalid_argument("stage1_third_scale " + std::to_string(m.stage1_third_scale) + " needs a second stage-1 pass, and " +
                                std::string(with_depth ? "with depth " : "") + "there is none (give stage1_second_scale; by default " +
                                "only RGB with a first pass over half the image has one)");
  stage1_fuse(m.stage1_fuse);  // throws on a name outside its choices
  const pipeline::EstimatorOptions eo = estimator_options(m);
  pipeline::check_stage1_third_grows_from(eo);
  if (m.stage1_third_grows_from > 0 && eo.stage1_third_scale_for(with_depth) <= 0)
    throw std::invalid_argument("stage1_third_grows_from " + std::to_string(m.stage1_third_grows_from) + " needs a third stage-1 pass, and " +
                                std::string(with_depth ? "with depth " : "") + "there is none (give stage1_third_scale)");
  if (m.cells_input < 64 || m.cells_input > 512 || m.cells_input % 8)
    throw std::invalid_argument("cells_input must be a multiple of 8 in [64, 512] (8 x 8 cells of a stride-8 map), not " +
                                std::to_string(m.cells_input));
  if (!(m.mask_threshold > 0 && m.mask_threshold < 1))
    throw std::invalid_argument("mask_threshold must be in (0, 1), not " + std::to_string(m.mask_threshold));
  if (m.max_instances < 1) throw std::invalid_argument("max_instances must be at least 1, not " + std::to_string(m.max_instances));
  if (m.crop_scales.empty()) throw std::invalid_argument("crop_scales must name at least one scale");
  for (double s : m.crop_scales)
    if (!(s >= 0.5 && s <= 3)) throw std::invalid_argument("crop_scales must lie in [0.5, 3], not " + std::to_string(s));
}

std::string assets_dir() {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::is_directory(OSOP_ASSETS, ec)) return OSOP_ASSETS;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  const fs::path installed = exe.parent_path().parent_path() / "share" / "osop" / "assets";
  if (!ec && fs::is_directory(installed, ec)) return installed.string();
  return OSOP_ASSETS;  // missing: the caller's error names this path
}

bool cells_template_masked(const std::string& w, bool with_depth) { return w == "template" || (w == "auto" && !with_depth); }

std::string default_weights() {
  const char* e = std::getenv("OSOP_WEIGHTS");
  return e && *e ? e : assets_dir() + "/weights/osop.safetensors";
}

std::string default_pretrained() {
  const char* e = std::getenv("OSOP_PRETRAINED");
  return e && *e ? e : assets_dir() + "/pretrained/mobilenet_v2_imagenet.safetensors";
}

pipeline::Networks::Stage1Choice stage1_choice(const std::string& s) {
  if (s == "auto") return pipeline::Networks::Stage1Choice::Auto;
  if (s == "pretrained") return pipeline::Networks::Stage1Choice::Pretrained;
  if (s == "scratch") return pipeline::Networks::Stage1Choice::Scratch;
  throw std::invalid_argument("--stage1 must be auto, pretrained or scratch, not '" + s + "'");
}

std::unique_ptr<pipeline::Networks> make_networks(vk::Context& ctx, vk::Scheduler& sched, const ModelArgs& m) {
  // The pretrained extractor: stage 2's cells, stage 1's features, the untrained stage 3
  // and the aligned template pose (RGB) read it.
  const bool needs = m.stage2 == "cells" || m.stage1 != "scratch" || m.stage3 == "pretrained" || m.rgb_pose == "aligned";
  const std::string pre = needs ? (m.pretrained.empty() ? default_pretrained() : m.pretrained) : "";
  nets::PretrainedCellsOptions co;
  co.input = m.cells_input;
  auto n = std::make_unique<pipeline::Networks>(ctx, sched, m.weights.empty() ? default_weights() : m.weights, pre, stage1_choice(m.stage1), co);
  if (n->cells && m.align == "centred") {
    nets::PretrainedMatchOptions mo;
    mo.align_centred = true;
    n->matcher = std::make_unique<nets::PretrainedMatcher>(ctx, sched, n->cells->network(), mo);
  }
  return n;
}

pipeline::ObjectOptions object_options(const ModelArgs& m, const std::string& units, const std::string& cache, bool with_depth) {
  pipeline::ObjectOptions o;
  o.onboard.views.views = m.views;
  o.onboard.views.inplane = m.inplane;
  o.onboard.views.size = nets::kTemplateSize;
  o.onboard.mesh.unit = parse_length_unit(units);
  o.cache_dir = cache;
  o.cells_template_masked = cells_template_masked(m.cells_weight, with_depth);
  o.cells_head = m.cells_head == "trained";
  // Auto: the box for RGB only, for now (with depth the end-to-end test lost a scene with it).
  o.stage1_grid_box = m.stage1_grid == "auto" ? !with_depth : m.stage1_grid == "box";
  o.trained_stage2 = m.stage2 == "trained";  // the pretrained cells need no trained vectors
  return o;
}

pipeline::EstimatorOptions::Stage1Fuse stage1_fuse(const std::string& s) {
  using F = pipeline::EstimatorOptions::Stage1Fuse;
  check_member("stage1_fuse", s, {"max", "mean", "grow", "frame"});
  return s == "mean" ? F::Mean : s == "grow" ? F::Grow : s == "frame" ? F::Frame : F::Max;
}

pipeline::EstimatorOptions estimator_options(const ModelArgs& m) {
  pipeline::EstimatorOptions o;
  o.hypotheses = m.hypotheses;
  o.icp = m.icp;
  o.profile = m.profile;
  if (m.stage2 != "trained" && m.stage2 != "cells") throw std::invalid_argument("--stage2 must be trained or cells, not '" + m.stage2 + "'");
  o.stage2 = m.stage2 == "cells" ? pipeline::EstimatorOptions::Stage2::PretrainedCells : pipeline::EstimatorOptions::Stage2::Trained;
  o.cells_masked = !m.cells_unmasked;
  o.mask_grow_threshold = m.mask_grow;
  o.mask_threshold = m.mask_threshold;
  o.max_instances = m.max_instances;
  o.stage1_scale = m.stage1_scale;
  o.stage1_second_scale = m.stage1_second_scale;
  o.stage1_third_scale = m.stage1_third_scale;
  o.stage1_third_grows_from = m.stage1_third_grows_from;
  o.stage1_fuse = stage1_fuse(m.stage1_fuse);
  o.crop_scales = m.crop_scales;
  o.rgb_silhouette = m.rgb_verify == "silhouette";
  o.rgb_alignment_verify = m.rgb_verify == "alignment" || m.rgb_verify == "edge" || m.rgb_verify == "region";
  o.rgb_edge_verify = m.rgb_verify == "edge";
  o.rgb_region_verify = m.rgb_verify == "region";
  o.view_refine_rounds = m.refine_view;
  o.reframe_rounds = m.reframe;
  o.contour.levels = m.contour_refine;
  o.colour_weight = m.colour_weight;
  o.rgb_rank_exponent = m.rgb_rank_exponent;
  o.merge_gap = m.merge_gap;
  o.complete_window = m.complete_window;
  o.rgb_distance_scale = m.rgb_distance_scale;
  o.rgb_final_centred = m.align == "final";
  o.query_rotations = m.query_rotations;
  using RgbPose = pipeline::EstimatorOptions::RgbPose;
  o.rgb_pose = m.rgb_pose == "template" ? RgbPose::Template
               : m.rgb_pose == "guided"  ? RgbPose::Guided
               : m.rgb_pose == "aligned" ? RgbPose::Aligned
                                         : RgbPose::Matches;
  o.stage3 = m.stage3 == "pretrained" ? pipeline::EstimatorOptions::Stage3::Pretrained : pipeline::EstimatorOptions::Stage3::Trained;
  return o;
}

std::string default_cache_dir(const std::string& model) {
  namespace fs = std::filesystem;
  return (fs::path(model).parent_path() / (fs::path(model).stem().string() + ".osop")).string();
}

}  // namespace osop::cli
