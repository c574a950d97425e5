// Host-side image helpers of the estimator: resampling the input for stage 1, square
// crops for stages 2-3 (with the crop's intrinsics), and instances from the stage-1 mask.
#pragma once

#include <cmath>
#include <vector>

#include "io/image.hpp"
#include "geometry/camera.hpp"

namespace osop::pipeline {

// Area-averaged resize of an RGB(A) image to w x h RGB (any scale factor).
Image8 resize_area(const Image8& img, int w, int h);

// Each pixel's grey level (Rec. 601 luma of R, G, B; the first channel of a 1- or
// 2-channel image), width x height.
std::vector<float> grey_levels(const Image8& img);

// A square crop: image pixel x = x0 + (u + 0.5) / scale - 0.5 for crop pixel u. Turned by
// `angle` (radians), its axes are those of the image rotated by angle about the crop's
// centre, so the object shows in it spun by -angle: stage 2 matches turned crops against a
// bank with few in-plane rotations (EstimatorOptions::query_rotations).
struct Crop {
  double x0 = 0, y0 = 0, scale = 1;  // crop pixels per image pixel
  int size = 64;
  double angle = 0;
  Eigen::Vector2d to_image(double u, double v) const {
    if (angle == 0) return {x0 + (u + 0.5) / scale - 0.5, y0 + (v + 0.5) / scale - 0.5};
    const double c = (size - 1) / 2.0, du = u - c, dv = v - c, cs = std::cos(angle), sn = std::sin(angle);
    return {x0 + (c + 0.5 + cs * du - sn * dv) / scale - 0.5, y0 + (c + 0.5 + sn * du + cs * dv) / scale - 0.5};
  }
  Eigen::Vector2d centre() const { return to_image((size - 1) / 2.0, (size - 1) / 2.0); }  // image pixels
  Eigen::Vector2d from_image(const Eigen::Vector2d& p) const {  // the crop pixel at image point p (to_image's inverse)
    const double c = (size - 1) / 2.0, cs = std::cos(angle), sn = std::sin(angle);
    const Eigen::Vector2d d = (p - centre()) * scale;
    return {c + cs * d.x() + sn * d.y(), c - sn * d.x() + cs * d.y()};
  }
  Intrinsics camera(const Intrinsics& K) const {  // the crop's own pinhole camera (not turned crops)
    return {K.fx * scale, K.fy * scale, (K.cx - x0 + 0.5) * scale - 0.5, (K.cy - y0 + 0.5) * scale - 0.5};
  }
};
// The square crop of side `side` image pixels centred on (cx, cy), `size` pixels wide.
Crop square_crop(double cx, double cy, double side, int size);
// The crop turned by `angle` that frames `corners` (image points, pixel centres at integers:
// the corners of the object's pixels) as square_crop frames a box: their bounding box in the
// turned axes, its larger side / fill (at least min_side) and its centre. Angle 0 gives the
// axis-aligned crop of their box.
Crop turned_crop(const std::vector<Eigen::Vector2d>& corners, double angle, double fill, double min_side, int size);
// The corners of pixels `indices` (y * w + x) of a map w wide whose pixels span sx x sy image
// pixels, in image coordinates (pixel centres at integers), for turned_crop.
std::vector<Eigen::Vector2d> pixel_corners(const std::vector<int>& indices, int w, double sx, double sy);
// Samples the crop from an RGB image (area-averaged sub-samples; black outside).
Image8 sample_crop(const Image8& img, const Crop& c);
// Samples a float map (w x h) into the crop, bilinear; 0 outside.
std::vector<float> sample_crop(const std::vector<float>& map, int w, int h, const Crop& c);

// Bilinear resize of a float map (w x h) to W x H, pixel centres aligned, edges clamped.
std::vector<float> resize_bilinear(const std::vector<float>& map, int w, int h, int W, int H);

// Connected components (8-neighbourhood) of map > threshold, largest first; with `grow`
// (< threshold), each grows through the connected pixels above `grow` (hysteresis: the
// extent of an object whose confident part is only a piece of it).
struct Component {
  int pixels = 0;
  double mean = 0;             // mean map value inside
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;  // inclusive bounding box
  std::vector<int> indices;    // pixel indices y * w + x
};
// The image pixels [x0, x1) x [y0, y1) whose centres lie in cell `i` (y * map_width + x) of a
// map_width x map_height map laid over a width x height image (the stage-1 mask over the
// image): an instance's pixels (instance_mask) and its colours (region_colours) alike.
struct PixelBlock {
  int x0 = 0, x1 = 0, y0 = 0, y1 = 0;
};
PixelBlock cell_pixels(int i, int map_width, int map_height, int width, int height);

// With `seeds` (w x h), a component starts only at a pixel where seeds > threshold too, and
// grows through `map` as above.
std::vector<Component> components(const std::vector<float>& map, int w, int h, float threshold, float grow = -1,
                                  const std::vector<float>* seeds = nullptr);

// comps: the components of `map` (components() at threshold / grow), largest first. Each
// whose box's larger side is at least min_side cells is replaced by the component of `wider`
// (map with one more stage-1 pass fused in, >= map everywhere) that holds it, seeded where
// map is above threshold and grown as components() grows: a large object that map splits
// into fragments, whole. A grown component keeps its seed's mean (map's score), its cells
// take wider's values in map, and the components its growth takes in are dropped. Smaller
// components are kept as they are: growing them joins a small object to its neighbours.
// Returns them largest first.
std::vector<Component> grow_large_components(const std::vector<Component>& comps, std::vector<float>& map, const std::vector<float>& wider,
                                             int w, int h, float threshold, float grow, int min_side);

// The pixels between the boxes of a and b along the axis where they lie farthest apart (0
// where the boxes touch or overlap): how far apart two fragments of one object are.
int box_gap(const Component& a, const Component& b);
// One component of a's and parts' pixels: their box, their pixel-weighted mean (stage 1 split
// an object into fragments, which are one instance).
Component merge_components(const Component& a, const std::vector<const Component*>& parts);

}  // namespace osop::pipeline
