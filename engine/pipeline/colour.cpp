#include "pipeline/colour.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "pipeline/image_ops.hpp"

namespace osop::pipeline {

void ColourHistogram::add(uint8_t r8, uint8_t g8, uint8_t b8, double w) {
  const double r = r8, g = g8, b = b8;
  const double v = std::max({r, g, b}), mn = std::min({r, g, b});
  const double s = v > 0 ? (v - mn) / v : 0;
  total += w;
  if (s >= kColourMinSaturation && v >= kColourMinValue) {
    double h;  // hue in [0, 6)
    if (v == r) h = std::fmod((g - b) / (v - mn) + 6.0, 6.0);
    else if (v == g) h = (b - r) / (v - mn) + 2.0;
    else h = (r - g) / (v - mn) + 4.0;
    // Bin k's centre is at hue (k + 0.5) / 12 of the circle; a pixel is shared linearly
    // between the two nearest centres, so a slight cast moves weight, not whole pixels.
    const double f = h * (kColourHues / 6.0) - 0.5;
    const int k0 = int(std::floor(f));
    const double a = f - k0;
    const int band = s < 0.55 ? 0 : 1;
    bins[size_t(band * kColourHues + (k0 + kColourHues) % kColourHues)] += w * (1 - a);
    bins[size_t(band * kColourHues + (k0 + 1) % kColourHues)] += w * a;
    return;
  }
  // Unsaturated: dark / grey / light, centres at 20, 100 and 200 of 255, shared linearly.
  const double c[3] = {20, 100, 200};
  const size_t base = 2 * kColourHues;
  if (v <= c[0]) bins[base] += w;
  else if (v >= c[2]) bins[base + 2] += w;
  else {
    const int k = v < c[1] ? 0 : 1;
    const double a = (v - c[k]) / (c[k + 1] - c[k]);
    bins[base + size_t(k)] += w * (1 - a), bins[base + size_t(k) + 1] += w * a;
  }
}

void add_masked(ColourHistogram& h, const Image8& rgb, const std::vector<uint8_t>& mask) {
  if (rgb.channels < 3 || mask.size() != size_t(rgb.width) * rgb.height)
    throw std::invalid_argument("add_masked: need an RGB image and a mask of its size");
  for (size_t i = 0; i < mask.size(); ++i)
    if (mask[i] >= 128) {
      const uint8_t* p = &rgb.pixels[i * size_t(rgb.channels)];
      h.add(p[0], p[1], p[2]);
    }
}

ColourHistogram region_colours(const Image8& rgb, const std::vector<int>& indices, int mw, int mh) {
  if (rgb.channels < 3 || mw <= 0 || mh <= 0) throw std::invalid_argument("region_colours: need an RGB image and a map size");
  ColourHistogram h;
  for (int i : indices) {
    if (i < 0 || i >= mw * mh) throw std::out_of_range("region_colours: cell " + std::to_string(i) + " of " + std::to_string(mw * mh));
    const PixelBlock b = cell_pixels(i, mw, mh, rgb.width, rgb.height);
    for (int y = b.y0; y < b.y1; ++y)
      for (int x = b.x0; x < b.x1; ++x) {
        const uint8_t* p = rgb.at(x, y);
        h.add(p[0], p[1], p[2]);
      }
  }
  return h;
}

double colour_agreement(const ColourHistogram& a, const ColourHistogram& b) {
  if (!(a.total > 0) || !(b.total > 0)) return 0;
  double bc = 0;
  for (size_t k = 0; k < a.bins.size(); ++k) bc += std::sqrt(a.bins[k] / a.total * (b.bins[k] / b.total));
  return std::min(1.0, bc);
}

}  // namespace osop::pipeline
