#include "pipeline/edge_fit.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "pipeline/image_ops.hpp"

namespace osop::pipeline {

ImageGradients image_gradients(const Image8& rgb) {
  if (rgb.channels < 1 || rgb.width < 3 || rgb.height < 3) throw std::invalid_argument("image_gradients: need an image of at least 3x3");
  const int W = rgb.width, H = rgb.height;
  const std::vector<float> grey = grey_levels(rgb);
  ImageGradients g;
  g.width = W, g.height = H;
  g.gx.assign(grey.size(), 0.0f), g.gy.assign(grey.size(), 0.0f);
  const auto at = [&](int x, int y) { return grey[size_t(y) * W + x]; };
  for (int y = 1; y + 1 < H; ++y)
    for (int x = 1; x + 1 < W; ++x) {
      const size_t i = size_t(y) * W + x;
      g.gx[i] = (at(x + 1, y - 1) + 2 * at(x + 1, y) + at(x + 1, y + 1) - at(x - 1, y - 1) - 2 * at(x - 1, y) - at(x - 1, y + 1)) / 4;
      g.gy[i] = (at(x - 1, y + 1) + 2 * at(x, y + 1) + at(x + 1, y + 1) - at(x - 1, y - 1) - 2 * at(x, y - 1) - at(x + 1, y - 1)) / 4;
    }
  return g;
}

double edge_fit(const ImageGradients& g, const std::vector<float>& sil, const EdgeFitOptions& o) {
  return edge_fit(g, sil, 0, 0, g.width, g.height, o);  // the window's checks are the image's
}

double edge_fit(const ImageGradients& g, const std::vector<float>& sil, int wx, int wy, int ww, int wh, const EdgeFitOptions& o) {
  const int W = g.width, H = g.height;
  if (ww <= 0 || wh <= 0 || wx < 0 || wy < 0 || wx + ww > W || wy + wh > H)
    throw std::invalid_argument("edge_fit: the window " + std::to_string(ww) + "x" + std::to_string(wh) + " at " + std::to_string(wx) + "," +
                                std::to_string(wy) + " is not inside the " + std::to_string(W) + "x" + std::to_string(H) + " image");
  if (sil.size() != size_t(ww) * wh)
    throw std::invalid_argument("edge_fit: the silhouette has " + std::to_string(sil.size()) + " values for a " + std::to_string(ww) + "x" +
                                std::to_string(wh) + " window");
  // In image pixels; outside the window nothing is inside.
  const auto in = [&](int x, int y) {
    return x >= wx && y >= wy && x < wx + ww && y < wy + wh && sil[size_t(y - wy) * ww + (x - wx)] > 0.5f;
  };
  // The outline: inside pixels with a 4-neighbour outside (the image border is not one).
  std::vector<int> outline;
  int x0 = W, y0 = H, x1 = -1, y1 = -1;
  for (int y = std::max(1, wy); y < std::min(H - 1, wy + wh); ++y)
    for (int x = std::max(1, wx); x < std::min(W - 1, wx + ww); ++x) {
      if (!in(x, y)) continue;
      x0 = std::min(x0, x), y0 = std::min(y0, y), x1 = std::max(x1, x), y1 = std::max(y1, y);
      if (!in(x - 1, y) || !in(x + 1, y) || !in(x, y - 1) || !in(x, y + 1)) outline.push_back(y * W + x);
    }
  if (outline.empty()) return 0.0;
  const double reach = std::max(1.0, o.search_fraction * std::max(x1 - x0 + 1, y1 - y0 + 1));
  const int steps = int(std::ceil(reach));
  const size_t stride = std::max<size_t>(1, outline.size() / size_t(std::max(1, o.max_points)));
  double sum = 0;
  int n = 0;
  for (size_t k = 0; k < outline.size(); k += stride, ++n) {
    const int x = outline[k] % W, y = outline[k] / W;
    double nx, ny;
    if (!outline_normal(in, x, y, nx, ny)) continue;  // a lone pixel: no direction, counts as no edge
    double best = 0;
    for (int s = -steps; s <= steps; ++s) {
      const int u = int(std::lround(x + s * nx)), v = int(std::lround(y + s * ny));
      if (u < 0 || v < 0 || u >= W || v >= H) continue;
      const size_t i = size_t(v) * W + u;
      const double m = std::hypot(g.gx[i], g.gy[i]);
      if (m < o.min_magnitude) continue;
      best = std::max(best, std::abs(g.gx[i] * nx + g.gy[i] * ny) / m);
    }
    sum += best;
  }
  return n ? sum / n : 0.0;
}

bool image_window(const std::array<int, 4>& b, const Intrinsics& K, int W, int H, int margin, ImageWindow& win) {
  if (b[2] <= 0 || b[3] <= 0) return false;
  win.x0 = std::max(0, b[0] - margin), win.y0 = std::max(0, b[1] - margin);
  win.w = std::min(W, b[0] + b[2] + margin) - win.x0, win.h = std::min(H, b[1] + b[3] + margin) - win.y0;
  win.K = K;
  win.K.cx -= win.x0, win.K.cy -= win.y0;
  return true;
}

}  // namespace osop::pipeline
