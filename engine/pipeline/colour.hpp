// The object's colours against an instance's: a soft hue x saturation histogram (with three
// brightness bins for the unsaturated pixels) of the object's templates, rendered from its
// textured model, compared by the Bhattacharyya coefficient with the histogram of the image
// pixels under an instance's stage-1 component.
//
// Why: stage 1's components on a cluttered photo are often other objects, and stages 1-2
// rank them by pretrained features that ImageNet training made largely colour-invariant
// (a yellow duck and a brown ape look alike to them). Colour is the cue they discard, and
// it is training-free: the model's texture gives it. Hue is kept apart from brightness so
// that the templates' lighting and a photo's need not agree.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "io/image.hpp"

namespace osop::pipeline {

// 12 hues x 2 saturation bands (pixels with saturation >= kColourMinSaturation and value
// >= kColourMinValue), then dark, grey and light for the rest.
inline constexpr int kColourHues = 12, kColourBins = kColourHues * 2 + 3;
inline constexpr double kColourMinSaturation = 0.25, kColourMinValue = 40;

struct ColourHistogram {
  std::array<double, kColourBins> bins{};
  double total = 0;
  // Adds one pixel with weight w, spread between neighbouring hue (or brightness) bins.
  void add(uint8_t r, uint8_t g, uint8_t b, double w = 1.0);
};

// The pixels of `rgb` (3+ channels) whose mask entry is >= 128 (mask: width x height).
void add_masked(ColourHistogram& h, const Image8& rgb, const std::vector<uint8_t>& mask);

// The image pixels under the cells `indices` (y * mask_width + x) of a map that covers
// `rgb` at mask_width x mask_height: every pixel whose centre lies in one of them (cell_pixels,
// as instance_mask takes them).
ColourHistogram region_colours(const Image8& rgb, const std::vector<int>& indices, int mask_width, int mask_height);

// Bhattacharyya coefficient of the two normalised histograms: 1 alike, 0 disjoint; 0 where
// either is empty.
double colour_agreement(const ColourHistogram& a, const ColourHistogram& b);

}  // namespace osop::pipeline
