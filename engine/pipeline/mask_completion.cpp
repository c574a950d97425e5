#include "pipeline/mask_completion.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <stdexcept>
#include <string>

#include "pipeline/colour.hpp"

namespace osop::pipeline {

namespace {
struct Rect {
  int x0, y0, x1, y1;  // inclusive, in map cells
  bool contains(int x, int y) const { return x >= x0 && x <= x1 && y >= y0 && y <= y1; }
};

Rect grown(const Component& c, double by, int w, int h) {
  const int d = int(std::min<double>(std::max(w, h), std::ceil(by * std::max(c.x1 - c.x0 + 1, c.y1 - c.y0 + 1))));
  return {std::max(0, c.x0 - d), std::max(0, c.y0 - d), std::min(w - 1, c.x1 + d), std::min(h - 1, c.y1 + d)};
}

// The mean colour of the image pixels under map cell i; none where no pixel's centre lies in
// it (a map a little larger than the image: its cells past the image's edge).
std::optional<std::array<uint8_t, 3>> cell_colour(const Image8& rgb, int i, int mw, int mh) {
  const PixelBlock b = cell_pixels(i, mw, mh, rgb.width, rgb.height);
  double s[3] = {0, 0, 0};
  int n = 0;
  for (int y = b.y0; y < b.y1; ++y)
    for (int x = b.x0; x < b.x1; ++x, ++n)
      for (int k = 0; k < 3; ++k) s[k] += rgb.at(x, y)[k];
  if (n == 0) return std::nullopt;
  std::array<uint8_t, 3> c{0, 0, 0};
  for (int k = 0; k < 3; ++k) c[size_t(k)] = uint8_t(std::lround(s[k] / n));
  return c;
}
}  // namespace

Completed complete_by_colour(const Component& c, const Image8& rgb, const std::vector<float>& map, int mw, int mh, float free_below,
                             const ColourCompletion& o) {
  if (rgb.channels < 3 || mw <= 0 || mh <= 0 || map.size() != size_t(mw) * mh)
    throw std::invalid_argument("complete_by_colour: need an RGB image and a map of map_width x map_height = " + std::to_string(mw) + " x " +
                                std::to_string(mh) + " values");
  if (!(o.window >= 0 && std::isfinite(o.window)) || !(o.ring > 0 && std::isfinite(o.ring)) || !(o.ratio > 0 && std::isfinite(o.ratio)))
    throw std::invalid_argument("complete_by_colour: window must be finite and >= 0, ring and ratio finite and > 0");
  for (int i : c.indices)
    if (i < 0 || i >= mw * mh || i % mw < c.x0 || i % mw > c.x1 || i / mw < c.y0 || i / mw > c.y1)
      throw std::invalid_argument("complete_by_colour: the component's cell " + std::to_string(i) + " lies outside its box or the map");
  Completed out{c, 0, false};
  if (o.window == 0 || c.indices.empty()) return out;
  const Rect win = grown(c, o.window, mw, mh), outer = grown(c, o.window + o.ring, mw, mh);
  std::vector<int> ring;
  for (int y = outer.y0; y <= outer.y1; ++y)
    for (int x = outer.x0; x <= outer.x1; ++x)
      if (!win.contains(x, y)) ring.push_back(y * mw + x);
  if (ring.empty()) return out;  // the window is the whole map: no background to tell apart
  const ColourHistogram obj = region_colours(rgb, c.indices, mw, mh), bg = region_colours(rgb, ring, mw, mh);
  // No pixel under the component or under the ring (a map finer than the image leaves cells
  // without one): no colour evidence on one side, and density() would divide by zero (a NaN
  // fails every ratio test's `<=`, so the cell would join). The guard colour_agreement has.
  if (!(obj.total > 0) || !(bg.total > 0)) return out;
  // Each histogram's density at a colour: the bins it falls into (as add() spreads a pixel),
  // the normalised histogram mixed with a uniform one at kUniformShare, so that an empty bin
  // is not impossible. The share, not a pixel count, smooths: a colour neither histogram has
  // seen is then equally likely under both and does not join (with a count, the larger
  // histogram — the ring — would make every unseen colour the object's).
  constexpr double kUniformShare = 0.05;
  const auto density = [&](const ColourHistogram& h, const ColourHistogram& at) {
    double p = 0;
    for (size_t k = 0; k < h.bins.size(); ++k) p += at.bins[k] * ((1 - kUniformShare) * h.bins[k] / h.total + kUniformShare / kColourBins);
    return p;
  };
  const int ww = win.x1 - win.x0 + 1;
  std::vector<uint8_t> state(size_t(ww) * (win.y1 - win.y0 + 1), 0);  // 1: in the component, 2: tested
  const auto local = [&](int x, int y) { return size_t(y - win.y0) * ww + size_t(x - win.x0); };
  std::vector<int> queue;
  for (int i : c.indices) {
    state[local(i % mw, i / mw)] = 1;
    queue.push_back(i);
  }
  const int dx[4] = {1, -1, 0, 0}, dy[4] = {0, 0, 1, -1};
  std::vector<int> joined;
  for (size_t q = 0; q < queue.size(); ++q) {
    const int x = queue[q] % mw, y = queue[q] / mw;
    for (int k = 0; k < 4; ++k) {
      const int nx = x + dx[k], ny = y + dy[k];
      if (!win.contains(nx, ny) || state[local(nx, ny)]) continue;
      state[local(nx, ny)] = 2;
      const int n = ny * mw + nx;
      if (map[size_t(n)] > free_below) continue;  // another component's (or c's own, already in)
      const std::optional<std::array<uint8_t, 3>> col = cell_colour(rgb, n, mw, mh);
      if (!col) continue;
      ColourHistogram one;
      one.add((*col)[0], (*col)[1], (*col)[2]);
      if (density(obj, one) <= o.ratio * density(bg, one)) continue;
      // Reaching the window's border (where the map does not end) means the object's colours
      // go on into the background: the growth has leaked.
      const bool border = (nx == win.x0 && win.x0 > 0) || (nx == win.x1 && win.x1 < mw - 1) || (ny == win.y0 && win.y0 > 0) ||
                          (ny == win.y1 && win.y1 < mh - 1);
      if (border) {
        out.leaked = true;
        return out;
      }
      joined.push_back(n);
      queue.push_back(n);
    }
  }
  Component& g = out.component;
  for (int n : joined) {
    const int x = n % mw, y = n / mw;
    g.x0 = std::min(g.x0, x), g.y0 = std::min(g.y0, y), g.x1 = std::max(g.x1, x), g.y1 = std::max(g.y1, y);
    g.indices.push_back(n);
  }
  g.pixels = int(g.indices.size());
  out.joined = int(joined.size());
  return out;
}

}  // namespace osop::pipeline
