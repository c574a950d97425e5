// How well a pose's outline lies on the image's edges: the model's silhouette at the pose,
// its outline pixels, and at each the image gradient's agreement in direction with the
// outline's normal (|cos|, the sign dropped: the object may be lighter or darker than what
// lies behind it), the best within a few pixels along the normal. LINE-MOD's cue.
//
// Why: stages 1-2 compare pretrained features that rank a cluttered photo's other objects
// close to the object; its outline against the photo's gradients is a training-free check
// of the pose itself, which clutter that merely looks alike rarely passes.
#pragma once

#include <array>
#include <cmath>
#include <vector>

#include "geometry/camera.hpp"
#include "io/image.hpp"

namespace osop::pipeline {

// An image's gradients (Sobel of its grey), made once per image.
struct ImageGradients {
  int width = 0, height = 0;
  std::vector<float> gx, gy;  // width x height
};
ImageGradients image_gradients(const Image8& rgb);

struct EdgeFitOptions {
  int max_points = 400;           // outline pixels sampled (every n-th)
  double search_fraction = 0.02;  // search +- this x the silhouette's larger box side along the normal (at least 1 px)
  double min_magnitude = 20;      // image gradients weaker than this (Sobel, grey levels) count as no edge
};

// Mean over the silhouette's outline of the best |cos(normal, image gradient)| found within
// the search distance along the normal (0 where no gradient passes min_magnitude); 0 for an
// empty silhouette or one with no outline in the image. silhouette: g.width x g.height, > 0.5
// inside. Throws std::invalid_argument where the sizes differ.
double edge_fit(const ImageGradients& g, const std::vector<float>& silhouette, const EdgeFitOptions& o = {});
// The same with a silhouette of only the image's window (x0, y0, width, height), which must
// lie inside the image: what rendering just the pose's box costs (the whole image's answer
// where the window holds the whole silhouette and a pixel more a side).
double edge_fit(const ImageGradients& g, const std::vector<float>& silhouette, int x0, int y0, int width, int height,
                const EdgeFitOptions& o = {});

// A window of a W x H image around a box (x, y, w, h), `margin` pixels a side, clipped to the
// image, and the image's intrinsics shifted to it: where a pose's outline is rendered. false
// for an empty box.
struct ImageWindow {
  int x0 = 0, y0 = 0, w = 0, h = 0;
  Intrinsics K;
};
bool image_window(const std::array<int, 4>& box, const Intrinsics& K, int W, int H, int margin, ImageWindow& win);

// The outward normal of a silhouette's outline at pixel (x, y): away from the silhouette's
// pixels among its 8 neighbours (inside(x, y): whether a pixel is the silhouette's). false
// where they cancel (a lone pixel): no direction.
template <class Inside>
bool outline_normal(const Inside& inside, int x, int y, double& nx, double& ny) {
  nx = 0, ny = 0;
  for (int dy = -1; dy <= 1; ++dy)
    for (int dx = -1; dx <= 1; ++dx)
      if (inside(x + dx, y + dy)) nx -= dx, ny -= dy;
  const double n = std::hypot(nx, ny);
  if (n == 0) return false;
  nx /= n, ny /= n;
  return true;
}

}  // namespace osop::pipeline
