#include "pipeline/image_ops.hpp"

#include <algorithm>
#include <Eigen/Geometry>
#include <cmath>
#include <stdexcept>
#include <string>

namespace osop::pipeline {

PixelBlock cell_pixels(int i, int mw, int mh, int W, int H) {
  const double sx = double(W) / mw, sy = double(H) / mh;
  // Image pixel x has its centre in map cell floor((x + 0.5) / sx): the first such x is ceil(xm * sx - 0.5).
  auto first = [](int k, double s, int n) { return std::clamp(int(std::ceil(k * s - 0.5)), 0, n); };
  const int xm = i % mw, ym = i / mw;
  return {first(xm, sx, W), first(xm + 1, sx, W), first(ym, sy, H), first(ym + 1, sy, H)};
}

std::vector<float> grey_levels(const Image8& img) {
  const int C = img.channels;
  std::vector<float> g(size_t(img.width) * img.height);
  for (size_t i = 0; i < g.size(); ++i) {
    const uint8_t* p = &img.pixels[i * C];
    g[i] = C >= 3 ? 0.299f * p[0] + 0.587f * p[1] + 0.114f * p[2] : float(p[0]);
  }
  return g;
}

Image8 resize_area(const Image8& img, int w, int h) {
  if (img.channels < 3 || w <= 0 || h <= 0) throw std::invalid_argument("resize_area: need an RGB image and a positive size");
  Image8 out{w, h, 3, std::vector<uint8_t>(size_t(w) * h * 3)};
  const double sx = double(img.width) / w, sy = double(img.height) / h;
  for (int y = 0; y < h; ++y) {
    const int ya = int(std::floor(y * sy)), yb = std::max(ya + 1, int(std::ceil((y + 1) * sy)));
    for (int x = 0; x < w; ++x) {
      const int xa = int(std::floor(x * sx)), xb = std::max(xa + 1, int(std::ceil((x + 1) * sx)));
      int acc[3] = {0, 0, 0}, n = 0;
      for (int yy = ya; yy < std::min(yb, img.height); ++yy)
        for (int xx = xa; xx < std::min(xb, img.width); ++xx, ++n)
          for (int c = 0; c < 3; ++c) acc[c] += img.at(xx, yy)[c];
      for (int c = 0; c < 3; ++c) out.pixels[(size_t(y) * w + x) * 3 + c] = uint8_t(n ? (acc[c] + n / 2) / n : 0);
    }
  }
  return out;
}

Crop square_crop(double cx, double cy, double side, int size) {
  Crop c;
  c.size = size;
  c.scale = size / std::max(side, 1.0);
  c.x0 = cx - side / 2.0 + 0.5;  // the crop centre (size - 1) / 2 maps to (cx, cy)
  c.y0 = cy - side / 2.0 + 0.5;
  return c;
}

Crop turned_crop(const std::vector<Eigen::Vector2d>& corners, double angle, double fill, double min_side, int size) {
  if (corners.empty() || !(fill > 0 && fill <= 1)) throw std::invalid_argument("turned_crop: need points and 0 < fill <= 1");
  const Eigen::Matrix2d R = Eigen::Rotation2Dd(angle).toRotationMatrix();  // turned axes -> image
  Eigen::Vector2d lo(1e300, 1e300), hi(-1e300, -1e300);
  for (const auto& p : corners) {
    const Eigen::Vector2d q = R.transpose() * p;
    lo = lo.cwiseMin(q), hi = hi.cwiseMax(q);
  }
  const Eigen::Vector2d mid = R * ((lo + hi) / 2.0);
  Crop c = square_crop(mid.x(), mid.y(), std::max(min_side, std::max(hi.x() - lo.x(), hi.y() - lo.y()) / fill), size);
  c.angle = angle;
  return c;
}

std::vector<Eigen::Vector2d> pixel_corners(const std::vector<int>& indices, int w, double sx, double sy) {
  std::vector<Eigen::Vector2d> out;
  out.reserve(indices.size() * 4);
  for (int i : indices) {
    const double x = (i % w) * sx - 0.5, y = (i / w) * sy - 0.5;  // the pixel's top-left corner, image pixel centres at integers
    out.insert(out.end(), {{x, y}, {x + sx, y}, {x, y + sy}, {x + sx, y + sy}});
  }
  return out;
}

Image8 sample_crop(const Image8& img, const Crop& c) {
  Image8 out{c.size, c.size, 3, std::vector<uint8_t>(size_t(c.size) * c.size * 3, 0)};
  const int sub = std::clamp(int(std::ceil(1.0 / c.scale)), 1, 4);  // sub-samples per axis
  for (int v = 0; v < c.size; ++v)
    for (int u = 0; u < c.size; ++u) {
      double acc[3] = {0, 0, 0};
      int n = 0;
      for (int j = 0; j < sub; ++j)
        for (int i = 0; i < sub; ++i) {
          const Eigen::Vector2d p = c.to_image(u - 0.5 + (i + 0.5) / sub, v - 0.5 + (j + 0.5) / sub);
          const int x = int(std::lround(p.x())), y = int(std::lround(p.y()));
          ++n;
          if (x < 0 || y < 0 || x >= img.width || y >= img.height) continue;
          for (int k = 0; k < 3; ++k) acc[k] += img.at(x, y)[k];
        }
      for (int k = 0; k < 3; ++k) out.pixels[(size_t(v) * c.size + u) * 3 + k] = uint8_t(std::lround(acc[k] / n));
    }
  return out;
}

std::vector<float> sample_crop(const std::vector<float>& map, int w, int h, const Crop& c) {
  std::vector<float> out(size_t(c.size) * c.size, 0.0f);
  for (int v = 0; v < c.size; ++v)
    for (int u = 0; u < c.size; ++u) {
      const Eigen::Vector2d p = c.to_image(u, v);
      const int x0 = int(std::floor(p.x())), y0 = int(std::floor(p.y()));
      const double fx = p.x() - x0, fy = p.y() - y0;
      double acc = 0;
      for (int j = 0; j < 2; ++j)
        for (int i = 0; i < 2; ++i) {
          const int x = x0 + i, y = y0 + j;
          if (x < 0 || y < 0 || x >= w || y >= h) continue;
          acc += (i ? fx : 1 - fx) * (j ? fy : 1 - fy) * map[size_t(y) * w + x];
        }
      out[size_t(v) * c.size + u] = float(acc);
    }
  return out;
}

std::vector<float> resize_bilinear(const std::vector<float>& map, int w, int h, int W, int H) {
  if (w <= 0 || h <= 0 || W <= 0 || H <= 0 || map.size() != size_t(w) * h)
    throw std::invalid_argument("resize_bilinear: the map must have w x h = " + std::to_string(w) + " x " + std::to_string(h) + " values and both sizes be positive");
  std::vector<float> out(size_t(W) * H);
  const double sx = double(w) / W, sy = double(h) / H;
  for (int Y = 0; Y < H; ++Y) {
    const double y = std::clamp((Y + 0.5) * sy - 0.5, 0.0, double(h - 1));
    const int y0 = std::min(int(y), h - 1), y1 = std::min(y0 + 1, h - 1);
    const double fy = y - y0;
    for (int X = 0; X < W; ++X) {
      const double x = std::clamp((X + 0.5) * sx - 0.5, 0.0, double(w - 1));
      const int x0 = std::min(int(x), w - 1), x1 = std::min(x0 + 1, w - 1);
      const double fx = x - x0;
      const auto at = [&](int xx, int yy) { return double(map[size_t(yy) * w + xx]); };
      out[size_t(Y) * W + X] = float((1 - fy) * ((1 - fx) * at(x0, y0) + fx * at(x1, y0)) + fy * ((1 - fx) * at(x0, y1) + fx * at(x1, y1)));
    }
  }
  return out;
}

std::vector<Component> components(const std::vector<float>& map, int w, int h, float threshold, float grow, const std::vector<float>* seeds) {
  if (map.size() != size_t(w) * h || (seeds && seeds->size() != map.size()))
    throw std::invalid_argument("components: the map (and seeds) must have w x h = " + std::to_string(w) + " x " + std::to_string(h) + " values");
  grow = std::min(grow < 0 ? threshold : grow, threshold);
  std::vector<int> label(map.size(), -1);
  std::vector<Component> out;
  std::vector<int> stack;
  for (int start = 0; start < w * h; ++start) {
    if (label[size_t(start)] >= 0 || !(map[size_t(start)] > threshold) || (seeds && !((*seeds)[size_t(start)] > threshold))) continue;
    Component comp;
    comp.x0 = comp.x1 = start % w, comp.y0 = comp.y1 = start / w;
    stack.push_back(start);
    label[size_t(start)] = int(out.size());
    while (!stack.empty()) {
      const int p = stack.back();
      stack.pop_back();
      const int x = p % w, y = p / w;
      comp.indices.push_back(p);
      comp.mean += map[size_t(p)];
      comp.x0 = std::min(comp.x0, x), comp.x1 = std::max(comp.x1, x), comp.y0 = std::min(comp.y0, y), comp.y1 = std::max(comp.y1, y);
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int nx = x + dx, ny = y + dy;
          if (nx < 0 || ny < 0 || nx >= w || ny >= h) continue;
          const int q = ny * w + nx;
          if (label[size_t(q)] >= 0 || !(map[size_t(q)] > grow)) continue;
          label[size_t(q)] = int(out.size());
          stack.push_back(q);
        }
    }
    comp.pixels = int(comp.indices.size());
    comp.mean /= comp.pixels;
    out.push_back(std::move(comp));
  }
  std::sort(out.begin(), out.end(), [](const Component& a, const Component& b) { return a.pixels > b.pixels; });
  return out;
}

std::vector<Component> grow_large_components(const std::vector<Component>& comps, std::vector<float>& map, const std::vector<float>& wider,
                                             int w, int h, float threshold, float grow, int min_side) {
  if (wider.size() != map.size()) throw std::invalid_argument("grow_large_components: the wider map must have as many values as the map");
  const std::vector<Component> whole = components(wider, w, h, threshold, grow, &map);
  std::vector<int> owner(map.size(), -1);  // the component of `whole` each cell belongs to
  for (size_t j = 0; j < whole.size(); ++j)
    for (int i : whole[j].indices) owner[size_t(i)] = int(j);
  // owner_of(c): the component of `whole` holding c (all of it: wider >= map keeps c's cells
  // connected), found by its first cell (a seed, above threshold in map).
  const auto owner_of = [&](const Component& c) { return c.indices.empty() ? -1 : owner[size_t(c.indices.front())]; };
  std::vector<int> grower(whole.size(), -1);  // the component of comps grown into each, largest first
  for (size_t k = 0; k < comps.size(); ++k) {
    const Component& c = comps[k];
    const int j = owner_of(c);
    if (j >= 0 && grower[size_t(j)] < 0 && std::max(c.x1 - c.x0, c.y1 - c.y0) + 1 >= min_side) grower[size_t(j)] = int(k);
  }
  std::vector<Component> out;
  for (size_t k = 0; k < comps.size(); ++k) {
    const int j = owner_of(comps[k]);
    if (j < 0 || grower[size_t(j)] < 0) {
      out.push_back(comps[k]);  // small, and in no large component's growth
    } else if (grower[size_t(j)] == int(k)) {
      Component g = whole[size_t(j)];
      g.mean = comps[k].mean;
      for (int i : g.indices) map[size_t(i)] = std::max(map[size_t(i)], wider[size_t(i)]);
      out.push_back(std::move(g));
    }  // else taken in by a larger component's growth
  }
  std::stable_sort(out.begin(), out.end(), [](const Component& a, const Component& b) { return a.pixels > b.pixels; });
  return out;
}

int box_gap(const Component& a, const Component& b) {
  const int dx = std::max({0, b.x0 - a.x1 - 1, a.x0 - b.x1 - 1}), dy = std::max({0, b.y0 - a.y1 - 1, a.y0 - b.y1 - 1});
  return std::max(dx, dy);
}

Component merge_components(const Component& a, const std::vector<const Component*>& parts) {
  Component m = a;
  double sum = a.mean * a.pixels;
  for (const Component* p : parts) {
    m.indices.insert(m.indices.end(), p->indices.begin(), p->indices.end());
    m.pixels += p->pixels, sum += p->mean * p->pixels;
    m.x0 = std::min(m.x0, p->x0), m.y0 = std::min(m.y0, p->y0), m.x1 = std::max(m.x1, p->x1), m.y1 = std::max(m.y1, p->y1);
  }
  m.mean = m.pixels ? sum / m.pixels : 0;
  return m;
}

}  // namespace osop::pipeline
