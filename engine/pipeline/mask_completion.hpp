// Completing a stage-1 component by colour: the missing part of an object that stage 1
// found only a piece of usually has the colours of that piece and not those of the
// background around it (GrabCut's cue, training-free).
//
// Why: stage 1 segments fragments — the demo's dark, nearly textureless object only its
// left half; on real LM-O photos most near-miss boxes (IoU 0.3-0.5) are fragments about
// 0.7 of the object wide (docs/results.md, session 30). A fragment frames the crop on a
// piece of the object, and its box misses the 2D detection.
#pragma once

#include <vector>

#include "io/image.hpp"
#include "pipeline/image_ops.hpp"

namespace osop::pipeline {

struct ColourCompletion {
  // The cells that may join: those in the component's box grown by window x its larger side
  // on each side. 0: off.
  double window = 1.0;
  // The background's colours: the ring of this x the box's larger side around the window.
  double ring = 0.25;
  // A cell joins where its colour is this many times likelier under the component's colour
  // histogram than under the background's.
  double ratio = 2.0;
};

struct Completed {
  Component component;  // the component with the cells that joined it (its mean: the input's)
  int joined = 0;       // cells added
  bool leaked = false;  // the growth reached the window's border: nothing joined
};

// Grows component c (cells of a map_width x map_height map laid over `rgb`, as
// components() makes them) through the 4-connected cells of its window whose map value is
// <= free_below (the grow threshold: no component's, none an earlier completion took) and
// whose mean colour passes the ratio test (colour.hpp's histograms of every pixel under c and
// under the ring, smoothed). Growth that reaches the window's border is taken to have leaked
// into a background of the object's colours, and c is returned as it was. The map is not
// changed: the estimator writes the joined cells into it, above free_below.
Completed complete_by_colour(const Component& c, const Image8& rgb, const std::vector<float>& map, int map_width, int map_height,
                             float free_below, const ColourCompletion& opts = {});

}  // namespace osop::pipeline
