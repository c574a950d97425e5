// The OSOP estimator: every instance of an onboarded object in one image.
//   stage 1  the whole image for RGB, half of it with depth (at most 640 px a side, sides
//            multiples of 16)
//            -> mask; instances = connected components above 0.5, each grown through
//            connected pixels above 0.25 (hysteresis), largest first; each also solved
//            joined with the smaller components near it (merge_gap), kept where it fits better
//   stage 2  a square crop per instance (64 x 64, side = bbox / 0.8; optionally larger ones
//            too, the best-matching kept), its masked cell
//            descriptors against every template's (one GEMM), top-N templates after
//            suppressing those within `suppression_deg` of a better one (optionally the
//            chosen one refined off the grid: view_refinement.hpp)
//   stage 3  per hypothesis, dense matches patch -> template pixel -> model point (the
//            trained head, or the pretrained features untrained: nets/pretrained_matches.hpp)
//   stage 4  PnP + RANSAC (RGB) or Kabsch + RANSAC on the depth map (RGB-D); RGB by
//            default the template's own pose carried into the crop through the untrained
//            matcher's alignment of crop to template (RgbPose::Aligned); then, by default,
//            the final RGB pose refined on the image's colours along its outline
//            (contour_refinement.hpp)
//   verify   (hypotheses > 1) RGB: PnP's inliers (rgb_silhouette: times the fit of the
//            model's silhouette to stage 1's mask); RGB-D: the best depth fit of
//            the model rendered at the pose; optional point-to-plane ICP with depth from
//            the best `icp_hypotheses`, verified again after ICP.
//
//   Networks nets(ctx, sched, "assets/weights/osop.safetensors");
//   ObjectModel obj = load_object(nets, "model.ply", {...});
//   Estimator est(nets);
//   for (const Estimate& e : est.estimate(rgb, K, nullptr, obj)) use(e.pose, e.score);
#pragma once

#include <algorithm>
#include <array>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "nets/pretrained_matches.hpp"
#include "nets/stage3.hpp"
#include "pipeline/contour_refinement.hpp"
#include "pipeline/edge_fit.hpp"
#include "pipeline/image_ops.hpp"
#include "pipeline/mask_completion.hpp"
#include "pipeline/object_model.hpp"
#include "pose/solvers.hpp"

namespace osop::pipeline {

struct EstimatorOptions {
  // Stage-1 input size relative to the image, at most stage1_max_side pixels a side (a
  // 12 MP photo is segmented at 640 x 480; the crops of stages 2-3 still come from the
  // full image). 0: auto — the whole image for RGB (chosen on held-out renders; LM-O real
  // RGB AR 0.114 -> 0.165, docs/results.md), half with depth (what the RGB-D figures and
  // the end-to-end test were measured at).
  double stage1_scale = 0;
  double stage1_max_side = 640;
  double stage1_scale_for(bool depth) const { return stage1_scale > 0 ? stage1_scale : depth ? 0.5 : 1.0; }
  // A second stage-1 pass at this scale (0: none), its map resampled to the first's size and
  // fused with it: at the whole image stage 1 finds small objects but splits large ones into
  // fragments, at half it keeps large ones whole; the fused map has both.
  // Max: the pixelwise maximum; Mean: the average; Grow: the maximum, but instances start
  // only where the first pass is confident (the second grows them, never adds one); Frame:
  // the maximum finds the instances, each framed and masked by the first pass's pixels in
  // it (those above the grow threshold; the fused ones where fewer than min_instance_pixels):
  // on real photos the resampled half-size map widens small objects' crops into the clutter
  // beside them (docs/results.md, session 15).
  // -1: auto — half the image for RGB (chosen on held-out renders, docs/results.md), none
  // with depth or where the first pass is at half or less already; 0: none.
  double stage1_second_scale = -1;
  double stage1_second_scale_for(bool depth) const {
    return stage1_second_scale >= 0 ? stage1_second_scale : depth || stage1_scale_for(depth) <= 0.5 ? 0.0 : 0.5;
  }
  // A third pass at this scale (only with a second pass), fused in as the second is (Mean:
  // the mean of the three) or only growing the large components (below): the whole image and
  // half of it still split objects over ~160 px across (held-out AR 0.09 at that size) and
  // real ones such as a 190-px bottle into its cap and body; a quarter keeps them whole. -1:
  // auto — half the second pass's scale for RGB (0.25), none with depth; 0: none (the
  // default: held-out renders gained, real LM-O photos lost at every object size,
  // docs/results.md, session 22). At 0.75 (a denser pyramid, not a smaller scale) fused in,
  // held-out detection recall at best F1 rose 238 -> 263 of 841 but the crowded set's AR
  // fell 0.0756 -> 0.0711 (session 33); growing only, see stage1_third_grows_from.
  double stage1_third_scale = 0;
  double stage1_third_scale_for(bool depth) const {
    const double second = stage1_second_scale_for(depth);
    return second <= 0 ? 0.0 : stage1_third_scale >= 0 ? stage1_third_scale : depth ? 0.0 : 0.5 * second;
  }
  // With a third pass and max fusion, > 0: the third pass neither starts nor adds instances;
  // it only grows the components of the first two passes' map whose box's larger side is at
  // least this many pixels of the first pass's input (its map's cells; the image's up to 640
  // a side: grow_large_components in image_ops.hpp). The whole-image pass splits objects
  // larger than stage 1's training targets (at most 80 px) into fragments the 0.75 pass
  // joins, while growing every component joins small objects to their neighbours (held-out
  // crowded renders: a 19-px dice placed too near; session 33). 0: off (the default), the
  // third pass fused in as the second. At 0.75 and 80 (80: the largest training target,
  // fixed before any run) held-out renders gained (pooled AR 0.1352 -> 0.1366, recall at
  // best F1 390 -> 418 of 1,317) but real LM-O photos lost a little on both (AR 0.1596 ->
  // 0.1592, recall at best F1 163 -> 160 of 365; docs/results.md, session 34).
  double stage1_third_grows_from = 0;
  static constexpr double kStage1ThirdGrowsFromMax = 4096;  // accepted: [0, this]
  enum class Stage1Fuse { Max, Mean, Grow, Frame } stage1_fuse = Stage1Fuse::Max;
  float mask_threshold = 0.5f;
  // An instance's extent: the connected pixels above this around its pixels above
  // mask_threshold (hysteresis). A mask confident on only part of an object would
  // otherwise frame the crop on that part. mask_threshold: off.
  float mask_grow_threshold = 0.25f;  // chosen on held-out YCB scenes (docs/results.md)
  // The threshold components() grows through: mask_grow_threshold, at most mask_threshold
  // (mask_threshold itself where growing is off).
  float grow_threshold() const { return mask_grow_threshold >= 0 ? std::min(mask_grow_threshold, mask_threshold) : mask_threshold; }
  int min_instance_pixels = 12;  // at stage-1 resolution
  int max_instances = 3;
  // Each stage-1 component completed by colour before stages 2-4 (pipeline/mask_completion.hpp):
  // the cells within complete_window x its box's larger side that its colours explain better
  // than the background's around them join it, so that a fragment's crop frames the whole
  // object. -1: auto — 1 with depth (held-out YCB RGB-D renders, 25 hypotheses + ICP: AR
  // 0.202 -> 0.219, crowded ones 0.098 -> 0.135), off for RGB: held-out RGB renders gained
  // (pooled AR 0.126 -> 0.135, recall at best F1 240 -> 276 of 841) but real LM-O photos lost
  // (AR 0.160 -> 0.136, detection recall at best F1 0.449 -> 0.296): the grey and dark
  // objects of a photo share their colours with the table and the clutter around them, and
  // with depth a leaked mask costs less (the points, not the box, place the object;
  // docs/results.md, session 31). 0: off.
  double complete_window = -1;
  double complete_window_for(bool depth) const { return complete_window >= 0 ? complete_window : depth ? 1.0 : 0.0; }
  static constexpr double kCompleteWindowMax = 2;  // accepted: -1 or [0, this]
  ColourCompletion colour_completion;  // its ring and ratio (the window is complete_window's)
  // Stage 1 splits some objects into fragments (the end-to-end test's driller into its grip
  // and its head): each instance is also solved as the union of its component and the later
  // (smaller), unused components (of at least min_instance_pixels) whose boxes lie within
  // merge_gap x its box's larger side, and the union kept where its final fit beats the
  // component's own (measured alike); the fragments it took make no instances of their own.
  // -1: auto — 1 with depth (held-out YCB RGB-D renders, 25 hypotheses + ICP: AR 0.184 ->
  // 0.202, 0.5 ties it, 0.25: 0.193; crowded ones 0.086 -> 0.098), off for RGB: on held-out renders 0.5 won (80 / fx /
  // crowded AR 0.1259 -> 0.1366 pooled, recall at best F1 240 -> 281 of 841), but on real
  // LM-O detection recall at best F1 fell 0.449 -> 0.427 (AR 0.160 -> 0.161): unions of a
  // cluttered photo's components swallow the clutter beside the object (docs/results.md,
  // session 29). 0: off.
  double merge_gap = -1;
  double merge_gap_for(bool depth) const { return merge_gap >= 0 ? merge_gap : depth ? 1.0 : 0.0; }
  static constexpr double kMergeGapMax = 2;  // accepted: -1 or [0, this]
  double crop_fill = 0.8;      // instance bbox side / crop side (the bank's templates are framed alike)
  // Stage 2 tries the crop at each of these sizes (x the side above, same centre) and keeps
  // the one whose best template matches best: a mask that covers only part of the object
  // frames it too tight, and a larger crop frames it as the templates do.
  std::vector<double> crop_scales{1.0};  // {1, 1.3}: no measurable gain on held-out scenes (docs/results.md)
  // Stage 2's descriptor: the pretrained extractor's cells, untrained (nets/pretrained_cells.hpp;
  // needs the Networks' pretrained extractor), or the trained projection of osop's own
  // backbone (nets/stage2.hpp). Cells by default: on held-out renders of training objects
  // (textured YCB) the cells' median best-template error was 72.6 deg against the trained
  // stage 2's 108.9 deg, and the end-to-end RGB-D case needs them (docs/results.md).
  enum class Stage2 { PretrainedCells, Trained } stage2 = Stage2::PretrainedCells;
  bool cells_masked = true;    // PretrainedCells: black out the crop outside the stage-1 mask
  // Templates tried in stages 3-4 (paper: 25 with verification). 0: auto — 5 for RGB with
  // the aligned template pose (ranked by similarity x the alignment's mean cosine: pooled
  // held-out AR 0.1119 -> 0.1175, docs/results.md, session 17), else 1.
  int hypotheses = 0;
  int hypotheses_for(bool depth) const { return hypotheses > 0 ? hypotheses : !depth && rgb_pose == RgbPose::Aligned ? 5 : 1; }
  double suppression_deg = 15;
  // Stage 2 also matches the crop turned by k / query_rotations of the bank's in-plane step
  // (k = 1 .. query_rotations - 1; each turned crop framed by the instance's box in its own
  // axes, as the templates are), the best-matching kept: a bank of V views x I in-plane
  // rotations then answers as one of V x I x query_rotations templates, for the backbone
  // cost of V x I at onboarding and query_rotations crops per instance (the paper's 2,562 x
  // 36 as 2,562 x 6 x 6). 1: the crop as it is. 0: auto, as many as bring the bank's in-plane
  // step to the paper's 10 deg (query_rotations_for).
  int query_rotations = 1;
  // The turned crops for a bank of `inplane` rotations per view: query_rotations, or with 0
  // round(360 / inplane / 10) within [1, 12] (6 for 6 in-plane, 3 for 12, 1 for 36).
  int query_rotations_for(int inplane) const;
  // RGB template poses (Template, Aligned): the chosen hypothesis's template refined off the
  // bank's grid by this many rounds of local search over views rendered on demand
  // (view_refinement.hpp: six views a round, steps halved each round), then placed again.
  // 0: the bank's template as matched.
  int view_refine_rounds = 0;
  // Rounds of framing each instance again where its pose puts the model (the box of the
  // projected vertices / crop_fill, as the bank frames its templates) and running stages
  // 2-4 on that crop, the new pose kept while its fit beats the last. Stage 1's mask frames
  // the first crop on the part of the object it covers (the demo's dark object: its left
  // half); a pose near enough frames the whole object as the templates show it.
  // -1: auto — one round for RGB and for depth with one unverified hypothesis (held-out
  // renders: RGB pooled AR 0.1186 -> 0.1235, RGB-D 0.140 -> 0.183; LM-O real RGB 0.124 ->
  // 0.128; the demo's RGB-D pose 0.50 d -> 0.08 d), none where depth verifies hypotheses
  // (several, or ICP): there a pose whose model overhangs pixels without depth fits as well,
  // and the end-to-end test lost one of its eight scenes (docs/results.md, session 23). 0: off.
  int reframe_rounds = -1;
  int reframe_rounds_for(bool depth) const {  // throws std::invalid_argument below -1
    if (reframe_rounds < -1) throw std::invalid_argument("reframe_rounds must be -1 (auto) or >= 0, not " + std::to_string(reframe_rounds));
    return reframe_rounds >= 0 ? reframe_rounds : depth && (hypotheses_for(depth) > 1 || icp) ? 0 : 1;
  }
  int reframe_model_points = 2000;  // about this many model vertices projected to frame the crop (every n-th)
  // An instance's score times its colour agreement (pipeline/colour.hpp: the object's
  // templates' hue histogram against the image under its stage-1 component) to this power:
  // ranks the components of a cluttered image, which stages 1-2's colour-blind features
  // confuse, by the cue they discard. 0: the agreement is measured (Estimate::colour) but
  // not used.
  double colour_weight = 0;
  // RGB: an instance's score divided by (1 + its stage-1 rank)^this, the rank being its
  // component's place among the image's components, largest first: a prior that the smaller
  // components are fragments or clutter, which the fit alone ranks too high against other
  // images' first components. An option, off by default (session 28, docs/results.md): at
  // 0.5 held-out best F1 rose on every set (80 / fx / crowded / 160: 0.533 / 0.283 / 0.228 /
  // 0.418 -> 0.583 / 0.293 / 0.236 / 0.439) at equal AR (0.1259 -> 0.1258 pooled), but on
  // real LM-O AR fell 0.160 -> 0.151 and detection recall at best F1 0.449 -> 0.395 (F1 0.396
  // -> 0.415): within a real cluttered image the fit picks the right component better than
  // its size does. Never applied with depth. 0: off.
  double rgb_rank_exponent = 0;
  static constexpr double kRgbRankExponentMax = 4;  // accepted: [0, this]
  // RGB template poses (Template, Aligned): the pose's translation times this, moving the
  // object along its viewing ray (its image and its rotation stay as they are). The aligned
  // pose places the object too near: the alignment scores the crop's mask cells on the
  // template's object and 0 off it, a one-sided containment that a mask reaching past the
  // object, or a template a little smaller than the crop's object, satisfies better than the
  // true scale. 1.018: the held-out 160 set's median for objects of >= 40 px, signed depth
  // error -1.7 % (all sizes -3.9 %: the 19-px dice's -5.3 % dominate); held-out 80 / fx /
  // crowded AR 0.1089 -> 0.1110 pooled (docs/results.md, session 25). 1: as placed.
  double rgb_distance_scale = 1.018;
  static constexpr double kRgbDistanceScaleMin = 0.5, kRgbDistanceScaleMax = 2;  // the range accepted
  // RGB, aligned template pose: once the instance's pose is chosen (hypotheses ranked,
  // reframed), its template placed again through the alignment on centred cosines
  // (nets::PretrainedMatchOptions::align_centred), which the containment pull does not
  // shrink; rotation, score and every choice before stay the plain alignment's. Centred
  // cosines for every placement placed better but, through reframing, reshuffled which
  // estimates reach the top and lost on the camera-effects renders; placing once, last,
  // keeps the plain choices: held-out 80 / fx / crowded AR 0.1110 -> 0.1133 pooled
  // (docs/results.md, session 26). false: the plain alignment's placement.
  bool rgb_final_centred = true;
  // The reframed crop's object mask: stage 1's pixels, or those and the model's silhouette
  // at the pose (a mask on part of the object would hide the rest in the new crop too).
  enum class ReframeMask { Stage1, Silhouette } reframe_mask = ReframeMask::Silhouette;
  // RGB with hypotheses: rank them by PnP's inliers times how well the model's silhouette
  // at the pose covers stage 1's mask (Verifier::silhouette_fit); off: inliers alone.
  bool rgb_silhouette = false;  // no measurable gain on held-out scenes (docs/results.md)
  // RGB, aligned template pose with hypotheses: rank them by their similarity times the
  // alignment's mean cosine (how well the template explains the crop's object cells, cell
  // by cell) instead of the similarity alone.
  bool rgb_alignment_verify = true;
  // RGB with hypotheses: their fit also times how well the model's outline at the pose lies
  // on the image's edges (Estimate::edge_fit, pipeline/edge_fit.hpp), so the pose whose
  // outline the image shows is chosen. It chooses among an instance's hypotheses only: the
  // instance's score carries the fit without it (Fit::edge_free), for as a factor of the
  // score it raised held-out precision but lowered recall at best F1. An option: held-out
  // 80 / fx / crowded AR 0.2043 / 0.1042 / 0.0756 -> 0.2154 / 0.1080 / 0.0826 (recall at best
  // F1 240 -> 259 of 841), but real LM-O AR 0.1596 -> 0.1585 and recall at best F1 0.449 ->
  // 0.384 (docs/results.md, session 30).
  bool rgb_edge_verify = false;
  // RGB template poses with several verified hypotheses (the aligned pose's default is 5):
  // once the instance's hypotheses are ranked (and reframed), each is finished as the chosen
  // one would be (centred placement, view refinement where asked, distance scale, contour
  // refinement). The one kept is the one whose rank score times its region fit is highest.
  // The region fit (region_fits, contour_refinement.hpp) is how well the silhouette splits
  // the image's colours into the object's and the background's: the mutual information in
  // one window for all. A wrong view's silhouette cuts across the object's colours. The
  // instance's score and stage-1 box stay the top hypothesis's, so detections scored on
  // stage 1's boxes are unchanged. The default since session 38 (rule written before any
  // run): held-out 80 / fx / crowded / 160 AR 0.2223 / 0.1197 / 0.0855 / 0.1682 -> 0.2285 /
  // 0.1300 / 0.0911 / 0.1787 (pooled 0.1506 -> 0.1596); LM-O real RGB 0.1666 -> 0.1762
  // (docs/results.md). Costs a placement and a contour refinement per hypothesis (LM-O: 13.6
  // -> 18.7 s per image). false: the top hypothesis, finished alone.
  bool rgb_region_verify = true;
  // RGB: the pose from stage 3's dense matches and PnP (the paper); or stage 2's template
  // pose carried into the crop (template_pose: the pose under which the object looks in the
  // crop as it does in its template; no stage 3); or Guided: stage 3's matches that land
  // within guided_window_px template pixels of where the template pose puts their model
  // points, solved by PnP — the template pose where fewer than 6 remain or PnP fails.
  // Template was the default from session 8 (716 held-out YCB render instances: AR 0.044
  // against 0.033 for Matches; on real LM-O the other way round, 0.062 against 0.075).
  // Aligned: the template pose with the template placed in the crop through the untrained
  // matcher's alignment (nets::GridAlignment: the scale and shift under which the crop's
  // object pixels meet the most similar template pixels), so that a crop framed too wide
  // or too tight by stage 1, or around an occluded object's visible part, no longer puts
  // the object too far or too near. Needs the pretrained extractor. The default since
  // session 17: pooled held-out AR 0.1029 -> 0.1119, every set up; LM-O real RGB 0.127 ->
  // 0.119 (docs/results.md).
  enum class RgbPose { Matches, Template, Guided, Aligned } rgb_pose = RgbPose::Aligned;
  double guided_window_px = 8;  // template pixels (of 64): about a template step of rotation at the crop's rim
  // RGB: each instance's final pose refined on the image (contour_refinement.hpp: its
  // outline moved along its normals to where the colours change from the object's to the
  // background's, Gauss-Newton on the 6-DoF pose), kept where it explains the pixels no
  // worse. Scores and detections are unchanged. 3 search radii (fixed before any run):
  // held-out 80 / fx / crowded / 160 AR 0.2043 / 0.1042 / 0.0756 / 0.1518 -> 0.2223 /
  // 0.1197 / 0.0855 / 0.1682 (pooled 0.1352 -> 0.1506); LM-O real RGB 0.1596 -> 0.1666
  // (ADD@0.1d 18 -> 20 of 365; docs/results.md, session 37). contour.levels 0: off.
  ContourRefineOptions contour{.levels = 3};
  // Stage 3's matcher: the head trained on osop's renders over its own backbone
  // (nets/stage3.hpp; templates framed by the bounding sphere, as it was trained), or
  // Pretrained: the pretrained extractor's features compared in a local window
  // (nets/pretrained_matches.hpp; the bank's templates, framed as the crops are), the
  // query restricted to stage 1's mask in the crop. Needs the Networks' pretrained extractor.
  enum class Stage3 { Trained, Pretrained } stage3 = Stage3::Trained;
  bool icp = false;            // with depth only
  int icp_hypotheses = 5;      // ICP from the best this many verified hypotheses, then re-verify
  pose::PnpOptions pnp;        // reprojection threshold: at least pnp_template_px template pixels
  bool profile = false;        // per-layer GPU times of stage 1 (timestamp queries)

  // Tolerances. Lengths are shares of the object's diameter d, so one setting serves
  // objects of every size.
  double min_crop_side = 16;          // image px: a smaller instance is cropped at 16 px (less would upsample noise only)
  double pnp_template_px = 1.5;       // PnP inlier: reprojection within ~1.5 template pixels (stage 3 predicts at 2-px bins)
  double kabsch_inlier_d = 0.05;      // Kabsch inlier: 3D distance < 0.05 d (half of ADD's 0.1 d threshold)
  double depth_fit_d = 0.05;          // verification: a rendered pixel agrees with the depth map within 0.05 d
  double icp_max_distance_d = 0.1;    // ICP correspondences beyond 0.1 d are outliers (a pose within ADD 0.1 d converges)
  int icp_model_points = 2000;        // model vertices ICP aligns (its cost is linear in them)
  double icp_region_grow = 0.25;      // ICP's observed points: the instance's bbox grown by this share per side
};

struct StageTimes {
  double stage1 = 0, stage2 = 0, stage3 = 0, stage4 = 0, total = 0;  // wall-clock seconds
  // GPU time of each stage's command buffers, from timestamp queries (ms); stage 4 runs
  // on the CPU (PnP, Kabsch, ICP) apart from the verification renders.
  double gpu_stage1_ms = 0, gpu_stage2_ms = 0, gpu_stage3_ms = 0;
};

struct Estimate {
  Pose pose;
  double score = 0;          // instance_score(): stage-1 instance score x fit x colour^colour_weight (/ (1 + stage1_rank)^rgb_rank_exponent for RGB, where set)
  int template_index = -1;   // the matched template (stage 2, or the verified hypothesis)
  // Model -> camera rotation of the template the pose came from: the bank's template
  // `template_index`, or the view it was refined to (EstimatorOptions::view_refine_rounds).
  Eigen::Matrix3d template_rotation = Eigen::Matrix3d::Identity();
  double similarity = 0;     // its stage-2 similarity
  double stage1_score = 0;   // its stage-1 component's mean probability
  int stage1_rank = 0;       // that component's place among the image's, largest first
  int stage1_parts = 1;      // the components its stage-1 pixels join: more than one where fragments were merged (merge_gap)
  int stage1_completed = 0;  // the stage-1 cells the colour completion joined to its component (colour_completion)
  double colour = 0;         // its colour agreement with the object (pipeline/colour.hpp), [0, 1]
  double edge_fit = 0;       // how well the model's outline at `pose` lies on the image's edges (pipeline/edge_fit.hpp), [0, 1]
  bool contour_refined = false;  // `pose` is the RGB pose refined on the image (EstimatorOptions::contour), not as placed
  // rgb_region_verify: how well the silhouette at `pose` splits the image's colours (nats,
  // region_fits); 0 where the hypotheses were not compared by it.
  double region_fit = 0;
  Image8 template_rgb;       // that template's RGB (the bank keeps none; overlays show it)
  int matches = 0, inliers = 0;
  int bbox[4] = {0, 0, 0, 0};  // x, y, w, h in the image (from the stage-1 mask)
  // x, y, w, h of the model projected at `pose`, clipped to the image (pose_box): the whole
  // object's box as the pose states it, occluded parts included (`run-bop --detection-box
  // pose`; an option: on held-out renders a better 2D detection than stage 1's box, which
  // frames only a fragment where stage 1 found part of the object; on real LM-O, whose
  // objects are occluded more and whose poses are worse, not: docs/results.md, session 28).
  int pose_bbox[4] = {0, 0, 0, 0};
  // x, y, w, h of the pose's silhouette where the image's colours are the object's
  // (visible_box, contour_refinement.hpp): the box of the part the image shows, occluders of
  // other colours left out (`run-bop --detection-box visible`). 0, 0, 0, 0 where too few
  // pixels. Computed for every estimate: one window render.
  int visible_bbox[4] = {0, 0, 0, 0};
  Crop crop;                 // the stage-2/3 crop
  std::vector<float> crop_mask;  // this instance's stage-1 probabilities in the crop (crop.size^2, row-major)
  std::vector<int> stage1_pixels;  // its stage-1 component: indices into EstimateResult::mask (instance_mask)
  std::vector<Eigen::Vector2d> points2d;  // the stage-3 matches (image pixels) ...
  std::vector<Eigen::Vector3d> points3d;  // ... and their model points (mm)
};

struct EstimateResult {
  std::vector<Estimate> estimates;  // best score first
  std::vector<float> mask;          // stage-1 probabilities at mask_width x mask_height
  int mask_width = 0, mask_height = 0;
  StageTimes times;
  // The first pass's map where the fusion uses it (Grow: instances start there; Frame: it
  // frames them), else empty.
  std::vector<float> first_pass_mask;
  // With stage1_third_grows_from: the first two passes' map with the third's fused in (max),
  // which the large components grew through (mask holds the two passes' map and the grown
  // cells), else empty.
  std::vector<float> grow_mask;
  std::vector<std::pair<std::string, double>> stage1_layers_ms;  // with options.profile
};

class Estimator {
 public:
  explicit Estimator(Networks& nets, EstimatorOptions options = {});
  // rgb: any size; K: its intrinsics; depth_mm: width*height (0 = missing) or null.
  EstimateResult estimate(const Image8& rgb, const Intrinsics& K, const std::vector<float>* depth_mm, const ObjectModel& obj);
  const EstimatorOptions& options() const { return o_; }
  // The crop angles stage 2 tries for obj (radians, 0 first): query_rotations of them within
  // one in-plane step of obj's bank. A crop turned by a that matches template R shows the
  // object as Rz(a) R (in_plane_turn).
  std::vector<double> query_angles(const ObjectModel& obj) const;

  // The stages on their own (the estimator chains them; eval-stages feeds them ground truth).
  // Stage 2: the 64 x 64 patch's features (valid until the next call) and its similarity
  // to every template of obj, over the cells that `mask` (64 x 64, [0, 1]) covers.
  struct PatchMatch {
    nets::Levels levels;
    std::vector<float> similarities;  // one per template
    std::vector<float> query;         // the crop's pretrained cells as compared (PretrainedCells; empty for Trained)
  };
  PatchMatch match_templates(const Image8& patch, const std::vector<float>& mask, const ObjectModel& obj, double* gpu_ms = nullptr);
  // Stage 2 from pretrained cells for several patches at once (one batch through the
  // network, one GEMM): each patch's similarity to every template, as match_templates gives
  // them (masks: 64 x 64 each, or empty).
  std::vector<std::vector<float>> cell_similarities(const std::vector<Image8>& patches, const std::vector<std::vector<float>>& masks,
                                                    const ObjectModel& obj, double* gpu_ms = nullptr);
  // Stage 3: dense matches of the patch (the 64 x 64 crop, and its levels from
  // match_templates) to template `index`, by options().stage3's matcher, with the template
  // maps they index (valid until the next call). mask (64 x 64, [0, 1]; empty: none): the
  // patch's object, which the untrained matcher aligns and matches (the trained head
  // predicts its own).
  struct PixelMatch {
    nets::Matches matches;
    const TemplateMaps* templ = nullptr;
  };
  // The crop, patch and stage-1 mask stage 2 cuts for estimate e's stage-1 component
  // (res: the result e belongs to), turned by `angle` (one of query_angles).
  struct InstanceCrop {
    Crop crop;
    Image8 patch;
    std::vector<float> mask;
  };
  InstanceCrop instance_crop(const Image8& rgb, const EstimateResult& res, const Estimate& e, double angle) const;
  PixelMatch match_pixels(const Image8& patch, const std::vector<float>& mask, const nets::Levels& levels, const ObjectModel& obj, int index,
                          double* gpu_ms = nullptr);

 private:
  struct Instance;  // one stage-1 component: its crop, patch and mask
  class Verifier;   // renders the model at a pose against the depth map (made on first use)
  struct Fit {      // one hypothesis with a pose and its verification score
    double score;
    Estimate estimate;
    // rgb_edge_verify: the score without the edge factor, which the instance's score carries
    // (the factor chooses among an instance's hypotheses, not between instances).
    std::optional<double> edge_free;
  };
  void run_stage1(const Image8& rgb, bool depth, const ObjectModel& obj, EstimateResult& res);
  std::vector<std::vector<float>> cell_similarities(const std::vector<Image8>& patches, const std::vector<std::vector<float>>& masks,
                                                    const ObjectModel& obj, double* gpu_ms, std::vector<float>* query);
  nets::Levels patch_levels(const Image8& patch, double* gpu_ms);  // the patch's backbone features (stage 3's), as match_templates records them
  Instance crop_instance(const Component& c, const Image8& rgb, const EstimateResult& res, double enlarge = 1.0, double angle = 0.0) const;
  Component first_pass_part(const Component& c, const EstimateResult& res) const;
  // Stage 1's instances: the components of res.mask, largest first (seeded by the first
  // pass's map for Stage1Fuse::Grow; the large ones grown through res.grow_mask with
  // stage1_third_grows_from, their cells marked in res.mask).
  std::vector<Component> stage1_components(EstimateResult& res) const;
  // complete_window (auto by depth): c completed by colour, the joined cells marked in
  // res.mask; returns how many joined (0 where completion is off).
  int complete_component(Component& c, const Image8& rgb, bool depth, EstimateResult& res) const;
  // Stages 3-4 for template `ti`: the matches, then PnP (RGB) or Kabsch (RGB-D) and the
  // score hypotheses are ranked by; nothing when no pose is found.
  std::optional<Fit> solve(const Estimate& base, const Image8& patch, const nets::Levels& levels, int ti, const std::vector<float>& sim, bool verify,
                           const Intrinsics& K, int width, int height, const std::vector<float>* depth, const ObjectModel& obj,
                           Verifier& verifier, EstimateResult& res);
  // RGB template poses: template `bt` carried into the crop (through the matcher's
  // alignment for RgbPose::Aligned, its score in *align_score; centred: that alignment on
  // centred cosines).
  pose::PoseResult place_template(const BankTemplate& bt, const Estimate& base, const Image8& patch, const Intrinsics& K,
                                  double* align_score, bool centred = false) const;
  // view_refine_rounds: the chosen fit's template refined off the grid and placed again.
  void refine_view_of(Estimate& best, const std::vector<float>& query, const Image8& patch, const Intrinsics& K, const ObjectModel& obj,
                      EstimateResult& res);
  // Stages 2-4 for one instance from its candidate crops (the stage-2 winner's).
  struct Solved;
  std::optional<Solved> solve_instance(std::vector<Instance> candidates, const Intrinsics& K, int width, int height,
                                       const std::vector<float>* depth, const ObjectModel& obj, Verifier& verifier, EstimateResult& res);
  // The instance's estimate from its chosen fit (the top one, or with rgb_region_verify the
  // one its region fit chooses): its colour agreement, its score (from `fit`, the fit its
  // pose was chosen by), its template for overlays, its pose finished (finish_pose), then
  // its outline fit and pose box.
  Estimate finish_estimate(Solved& s, double fit, bool template_fit, const Intrinsics& K, const Image8& rgb, bool depth, const ObjectModel& obj,
                           Verifier& verifier, EstimateResult& res);
  // The contour refinement's view of the object: its box and renders at a pose.
  static ContourModel contour_model(const ObjectModel& obj, const Intrinsics& K, const Image8& rgb, Verifier& verifier);
  // A chosen hypothesis's last placements, after every choice: the centred alignment, view
  // refinement, the distance scale and the contour refinement (each where it applies).
  void finish_pose(Estimate& e, const Solved& s, bool template_fit, const Intrinsics& K, const Image8& rgb, bool depth, const ObjectModel& obj,
                   Verifier& verifier, EstimateResult& res);
  // reframe_rounds: instance `in`'s crops (each query angle) framed where `pose` puts the
  // model, as the bank frames its templates; empty where there is no such frame in the image.
  std::vector<Instance> reframed_instances(const Instance& in, const Pose& pose, const Intrinsics& K, const Image8& rgb,
                                           const EstimateResult& res, const ObjectModel& obj, Verifier& verifier) const;
  // RGB-D: point-to-plane ICP from the best few fits, each verified again; best first.
  void refine_icp(std::vector<Fit>& fits, const Estimate& base, const Intrinsics& K, int width, int height,
                  const std::vector<float>& depth, const ObjectModel& obj, Verifier& verifier) const;
  Networks& n_;
  EstimatorOptions o_;
  ImageGradients grads_;    // the image's, made at the start of each estimate() (edge_fit)
  TemplateMaps bank_maps_;  // Stage3::Pretrained: the last bank template matched, as TemplateMaps
};

// Stage 3's matches as 2D-3D correspondences: every output pixel the head calls object
// whose matched template pixel is on the template, mapped to the image (through the
// crop) and to the model (through the template's coordinates).
struct Correspondences {
  std::vector<Eigen::Vector2d> image;  // image pixels
  std::vector<Eigen::Vector3d> model;  // model points (mm)
  std::vector<int> output_pixel;       // stage-3 output pixel index (row-major, 32 x 32)
};
Correspondences decode_correspondences(const nets::Matches& m, const TemplateMaps& t, const Crop& crop);

// Stage 2's template carried into an image crop: the pose under which the object appears
// in `crop` (of an image with intrinsics K) as it does in template ti — its object
// coordinates at every other template pixel placed at the same crop pixel, solved by PnP.
// Exact when the crop's camera is the template's; otherwise the template's look, moved.
// al (optional): the template placed in the crop through this alignment of its 32 x 32
// grid to the crop's (PretrainedMatcher::match) instead of at the same place; needs a
// 64-px template.
pose::PoseResult template_pose(const BankTemplate& t, const Crop& crop, const Intrinsics& K, const nets::GridAlignment* al = nullptr);
// The same for template ti of a bank that keeps its maps (onboard's; not a slim one).
pose::PoseResult template_pose(const TemplateBank& bank, int ti, const Crop& crop, const Intrinsics& K, const nets::GridAlignment* al = nullptr);

// The soft IoU, inside the window [x0, x1) x [y0, y1) (clipped to the map), of a rendered
// silhouette (depth > 0; w x h) and a probability map (w x h, [0, 1]): sum min / sum max,
// 0 where both are empty. RGB verification scores a pose by it against stage 1's mask.
double soft_iou(const std::vector<float>& rendered_depth, const std::vector<float>& map, int w, int h, int x0, int y0, int x1, int y1);

// The instance's stage-1 component as an image-size mask (width x height of the image
// estimated, row-major, 1 on the instance): each stage-1 pixel covers the image pixels
// whose centres fall in it.
std::vector<uint8_t> instance_mask(const EstimateResult& r, const Estimate& e, int width, int height);

// The crop turned by `angle` that frames the mesh where `pose` puts it (camera K) as the
// bank frames its templates: the box, in the crop's axes, of its vertices projected (every
// n-th, n = count / max_points, so up to twice max_points), its larger side / fill (at least min_side px). Nothing where a vertex
// lies behind the camera. EstimatorOptions::reframe_rounds crops instances again by it.
std::optional<Crop> pose_crop(const Mesh& mesh, const Pose& pose, const Intrinsics& K, double angle, double fill, double min_side, int size,
                              int max_points = 2000);

// The box (x, y, w, h in whole pixels, as stage 1's boxes and BOP's bbox_visib count them:
// from the first pixel to the last, pixel centres at integer coordinates) of the mesh's
// vertices projected where `pose` puts them, clipped to a W x H image: the instance's 2D
// detection as its pose states it (Estimate::pose_bbox). {0, 0, 0, 0} where any vertex lies
// behind the camera or nothing falls in the image.
std::array<int, 4> pose_box(const Mesh& mesh, const Pose& pose, const Intrinsics& K, int W, int H);

// The rotation under which an object shows in the image when a crop turned by `angle`
// (Crop::angle) shows it under R: R spun by angle about the camera's optical axis.
Eigen::Matrix3d in_plane_turn(double angle, const Eigen::Matrix3d& R);

// Checks intrinsics against an image of w x h: positive focal lengths and a principal
// point inside the image; throws std::invalid_argument saying what is wrong.
void check_intrinsics(const Intrinsics& K, int w, int h);
// Throws std::invalid_argument unless k lies in EstimatorOptions' accepted range (NaN does not).
void check_rgb_distance_scale(double k);
// Throws std::invalid_argument unless e lies in [0, EstimatorOptions::kRgbRankExponentMax].
void check_rgb_rank_exponent(double e);
// Throws std::invalid_argument unless g is -1 (auto) or lies in [0, EstimatorOptions::kMergeGapMax].
void check_merge_gap(double g);
// Throws std::invalid_argument unless w is -1 (auto) or lies in [0, EstimatorOptions::kCompleteWindowMax].
void check_complete_window(double w);
// Throws std::invalid_argument unless o.stage1_third_grows_from lies in [0,
// EstimatorOptions::kStage1ThirdGrowsFromMax], and is 0 unless stage1_fuse is Max.
void check_stage1_third_grows_from(const EstimatorOptions& o);

// An instance's score: its stage-1 component's mean probability times its fit (the
// verification's, the template pose's similarity, or the inlier share), times its colour
// agreement to the power colour_weight, and for RGB divided by (1 + its stage-1 rank) to
// the power rgb_rank_exponent.
double instance_score(const EstimatorOptions& o, double stage1_score, double fit, double colour, int stage1_rank, bool depth);

}  // namespace osop::pipeline
