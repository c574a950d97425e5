#include "render/backgrounds.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <stdexcept>

namespace osop {

namespace fs = std::filesystem;

Image8 procedural_texture(int w, int h, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0, 1);
  Image8 img{w, h, 3, std::vector<uint8_t>(size_t(w) * h * 3)};
  // Random draws in one expression are written out last to first: argument order is
  // unspecified (GCC draws the last argument first, clang the first), and this is the
  // order that made every seed's data so far.
  const double b2 = u(rng), b1 = u(rng), b0 = u(rng), a2 = u(rng), a1 = u(rng), a0 = u(rng);
  const Eigen::Vector3d base(b0, b1, b2), alt(a0, a1, a2);
  const double angle = u(rng) * M_PI, period = 8 + u(rng) * 120, noise_amp = 0.3 * u(rng);
  const int pattern = int(u(rng) * 3);  // 0 stripes, 1 checks, 2 smooth
  const int grid = 16;
  const int gw = w / grid + 2;
  std::vector<double> noise(size_t(gw) * (h / grid + 2));
  for (auto& n : noise) n = u(rng) - 0.5;
  const double c = std::cos(angle), s = std::sin(angle);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const double a = (c * x + s * y) / period, b = (-s * x + c * y) / period;
      const double m = pattern == 0   ? 0.5 + 0.5 * std::sin(2 * M_PI * a)
                       : pattern == 1 ? double((int(std::floor(a)) + int(std::floor(b))) & 1)
                                      : 0.5 + 0.5 * std::sin(a) * std::cos(b);
      const int gx = x / grid, gy = y / grid;
      const double fx = double(x % grid) / grid, fy = double(y % grid) / grid;
      const double nz = (1 - fy) * ((1 - fx) * noise[gy * gw + gx] + fx * noise[gy * gw + gx + 1]) +
                        fy * ((1 - fx) * noise[(gy + 1) * gw + gx] + fx * noise[(gy + 1) * gw + gx + 1]);
      const Eigen::Vector3d col = (base * (1 - m) + alt * m).array() + noise_amp * nz;
      for (int k = 0; k < 3; ++k) img.pixels[(size_t(y) * w + x) * 3 + k] = uint8_t(std::clamp(col[k], 0.0, 1.0) * 255);
    }
  return img;
}

std::vector<std::string> list_images(const std::string& dir) {
  if (!fs::is_directory(dir)) throw std::runtime_error("image folder '" + dir + "' does not exist");
  std::vector<std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    std::string ext = e.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
    if (e.is_regular_file() && (ext == ".png" || ext == ".jpg" || ext == ".jpeg")) out.push_back(e.path().string());
  }
  std::sort(out.begin(), out.end());
  if (out.empty()) throw std::runtime_error("image folder '" + dir + "' holds no .png/.jpg photos");
  return out;
}

Eigen::Matrix3d random_rotation(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0, 1);
  const double z = n(rng), y = n(rng), x = n(rng), w = n(rng);  // last to first (see procedural_texture)
  return Eigen::Quaterniond(w, x, y, z).normalized().toRotationMatrix();
}

namespace {

// Box-filter downscale by an integer factor, then nearest to the exact size.
Image8 downscale(const Image8& p, int max_side) {
  const int f = std::max(1, (std::max(p.width, p.height) + max_side - 1) / max_side);
  if (f == 1) return p;
  Image8 out{p.width / f, p.height / f, 3, {}};
  out.pixels.resize(size_t(out.width) * out.height * 3);
  for (int y = 0; y < out.height; ++y)
    for (int x = 0; x < out.width; ++x)
      for (int c = 0; c < 3; ++c) {
        int sum = 0;
        for (int dy = 0; dy < f; ++dy)
          for (int dx = 0; dx < f; ++dx) sum += p.at(x * f + dx, y * f + dy)[std::min(c, p.channels - 1)];
        out.pixels[(size_t(y) * out.width + x) * 3 + c] = uint8_t(sum / (f * f));
      }
  return out;
}

}  // namespace

BackgroundSource::BackgroundSource(const std::vector<std::string>& photos, int max_side) {
  for (const auto& path : photos) photos_.push_back(downscale(read_image8(path, 3), max_side));
}

Image8 BackgroundSource::draw(int w, int h, std::mt19937_64& rng, double procedural_share) const {
  std::uniform_real_distribution<double> u(0, 1);
  if (photos_.empty() || u(rng) < procedural_share) return procedural_texture(w, h, rng);
  const Image8& p = photos_[size_t(u(rng) * photos_.size()) % photos_.size()];
  const double scale = std::min(double(p.width) / w, double(p.height) / h) * (0.25 + 0.75 * u(rng));
  const double x0 = u(rng) * (p.width - scale * w), y0 = u(rng) * (p.height - scale * h);
  Image8 img{w, h, 3, std::vector<uint8_t>(size_t(w) * h * 3)};
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const int sx = std::clamp(int(x0 + x * scale), 0, p.width - 1), sy = std::clamp(int(y0 + y * scale), 0, p.height - 1);
      for (int k = 0; k < 3; ++k) img.pixels[(size_t(y) * w + x) * 3 + k] = p.at(sx, sy)[std::min(k, p.channels - 1)];
    }
  return img;
}

}  // namespace osop
