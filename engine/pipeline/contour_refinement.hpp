// An RGB pose refined on the image: the model's outline at the pose moved along its normals
// to where the image's colours change from the object's to the background's, by
// Gauss-Newton on the 6-DoF pose. The region-based trackers' idea (PWP3D; SRT3D's sparse
// correspondence lines): the rendered silhouette gives the outline, its normals and the
// model point under each outline pixel; colour histograms of the pixels inside and around it
// give each pixel's probability of being the object's; along each normal line the boundary
// that best splits object from background pixels is the outline's target.
//
// Why: stage 4 places an RGB pose from a 64-px crop (the template's scale and shift in it),
// so its distance is off by a few percent: the demo's object 35-52 mm too far, beyond ADD's
// 0.1 d where the view is right (docs/results.md, sessions 31-36). The outline in the full
// image fixes the scale to about a pixel of the object's size. Colours, not gradients: a
// textured background (the demo's stripes) has strong edges everywhere near the outline,
// but not the object's colours.
#pragma once

#include <array>
#include <functional>
#include <vector>

#include "geometry/camera.hpp"
#include "io/image.hpp"
#include "pipeline/edge_fit.hpp"
#include "render/rasterizer.hpp"

namespace osop::pipeline {

struct ContourRefineOptions {
  int levels = 0;                 // search radii, each half the last (0: off)
  int iterations = 3;             // Gauss-Newton steps per radius
  double search_fraction = 0.08;  // the first radius: this x the silhouette box's larger side ...
  double first_min_px = 3;        // ... at least this many pixels
  double min_px = 2;              // no radius below this
  int max_points = 400;           // outline pixels used per step (every n-th)
  int colour_bins = 8;            // histogram bins per RGB channel (8: 512 colours)
  double min_contrast = 1.0;      // a line whose best split beats its worst by less (nats) carries no boundary
  int min_points = 12;            // fewer outline points with a boundary found: the step is not taken
  double damping = 0.1;           // Levenberg: the normal matrix's diagonal x (1 + this)
  // The refined pose is kept only where it explains the window's pixels (object inside its
  // silhouette, background outside, by the start's colour histograms) no worse than the
  // start, and it moved less than these from the start: a pose dragged onto clutter moves
  // far or explains worse.
  double max_move_d = 0.25;       // translation, x the object's diameter
  double max_turn_deg = 20;       // rotation
};

// What the refinement needs of the model: its projected box at a pose (x, y, w, h, clipped to
// the image; w or h 0 where it is not in view) and a render of a window of the image (K
// already shifted to the window; depth > 0 and xyz, the model-frame point, on the object).
struct ContourModel {
  std::function<std::array<int, 4>(const Pose&)> box;
  std::function<RenderOutput(const Pose&, const Intrinsics&, int w, int h)> render;
  double diameter = 0;  // mm
};

struct ContourRefinement {
  Pose pose;                 // the refined pose where kept, else the start
  bool kept = false;
  // Mean log-probability of the window's pixels under the start's and the refined pose's
  // segmentation (the start's histograms; the window both poses' boxes): higher is better.
  double fit_before = 0, fit_after = 0;
  int steps = 0;             // Gauss-Newton steps taken
};

// Throws std::invalid_argument naming the option out of its range.
void check_contour_refine_options(const ContourRefineOptions& o);

// Refines `start` (model -> camera of the image, intrinsics K).
// o.levels == 0 returns the start untouched. Throws std::invalid_argument for options out
// of range.
ContourRefinement refine_on_contour(const Image8& rgb, const Intrinsics& K, const Pose& start, const ContourModel& model,
                                    const ContourRefineOptions& o);

// How well each pose's silhouette splits the image's colours into the object's and the
// background's: the mutual information (nats, in [0, ln 2]) between a pixel's side of the
// silhouette and its colour (o.colour_bins a channel), over one window holding every pose's
// box with a margin of max(o.first_min_px, o.search_fraction x the largest box side), so that
// the poses compare alike (EstimatorOptions::rgb_region_verify). Not normalised: its ceiling,
// the side's entropy, is highest for a silhouette covering half the window, so among
// hypotheses of one instance (silhouettes of about one size) it compares alike, across sizes
// less so. A pose out of view fits 0; all are 0 where no pose is in view.
std::vector<double> region_fits(const Image8& rgb, const Intrinsics& K, const std::vector<Pose>& poses, const ContourModel& model,
                                const ContourRefineOptions& o);

// The part of the pose's silhouette that the image shows as the object's: the silhouette's
// pixels whose colour is likelier the object's than the background's, the object's colours
// those of `object` (an image-sized mask of the pixels known to be the object's: stage 1's
// component) and the background's those of the window outside both the silhouette and
// `object` (the pose's box with region_fits' margin). An occluder whose colours the
// background shows drops out; the object's parts that the mask missed join. (A colour seen in
// neither counts as the object's where the background's pixels outnumber the object's: the
// pseudo-counts' posterior; an occluder of such colours inside the silhouette is kept.) Their
// box (x, y, w, h in the image; within the pose's box, so a stray object-coloured pixel can
// widen it at most to that); {0, 0, 0, 0} where fewer than `min_pixels` remain, the window
// holds none of `object`, or the pose is out of view.
std::array<int, 4> visible_box(const Image8& rgb, const Intrinsics& K, const Pose& pose, const ContourModel& model,
                               const std::vector<uint8_t>& object, const ContourRefineOptions& o, int min_pixels = 20);

}  // namespace osop::pipeline
