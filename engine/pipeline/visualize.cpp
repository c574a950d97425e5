#include "pipeline/visualize.hpp"

#include <algorithm>
#include <cmath>

namespace osop::pipeline {
namespace {

void put(Image8& img, int x, int y, const uint8_t c[3]) {
  if (x < 0 || y < 0 || x >= img.width || y >= img.height) return;
  for (int k = 0; k < 3; ++k) img.pixels[(size_t(y) * img.width + x) * 3 + k] = c[k];
}

void line(Image8& img, Eigen::Vector2d a, Eigen::Vector2d b, const uint8_t c[3], int t) {
  const int steps = int(std::ceil((b - a).norm())) + 1;
  if (steps > 20000) return;  // a vertex behind the camera
  for (int i = 0; i <= steps; ++i) {
    const Eigen::Vector2d p = a + (b - a) * (double(i) / steps);
    for (int dy = -t / 2; dy <= t / 2; ++dy)
      for (int dx = -t / 2; dx <= t / 2; ++dx) put(img, int(std::lround(p.x())) + dx, int(std::lround(p.y())) + dy, c);
  }
}

}  // namespace

void draw_cuboid(Image8& img, const Intrinsics& K, const Pose& pose, const Eigen::Vector3f& lo, const Eigen::Vector3f& hi,
                 const uint8_t rgb[3], int thickness) {
  Eigen::Vector2d q[8];
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector3d p((i & 1 ? hi : lo).x(), (i & 2 ? hi : lo).y(), (i & 4 ? hi : lo).z());
    const Eigen::Vector3d c = pose.apply(p);
    if (c.z() <= 1) return;
    q[i] = K.project(c);
  }
  for (int i = 0; i < 8; ++i)
    for (int b = 0; b < 3; ++b)
      if (!(i & (1 << b))) line(img, q[i], q[i | (1 << b)], rgb, thickness);
}

Image8 overlay(const Image8& rgb, const Intrinsics& K, const EstimateResult& r, const ObjectModel& obj,
               const std::optional<Pose>& gt) {
  const int W = rgb.width, H = rgb.height, P = std::max(128, H / 2);
  Image8 out{W + P, H, 3, std::vector<uint8_t>(size_t(W + P) * H * 3, 32)};
  // Image panel with the mask tinted red.
  Image8 main{W, H, 3, std::vector<uint8_t>(size_t(W) * H * 3)};
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const int mx = std::min(r.mask_width - 1, x * r.mask_width / W), my = std::min(r.mask_height - 1, y * r.mask_height / H);
      const float m = r.mask.empty() ? 0.f : r.mask[size_t(my) * r.mask_width + mx];
      for (int c = 0; c < 3; ++c) {
        const float v = rgb.at(x, y)[c];
        main.pixels[(size_t(y) * W + x) * 3 + c] = uint8_t(std::clamp(c == 0 ? v * (1 - 0.5f * m) + 255 * 0.5f * m : v * (1 - 0.5f * m), 0.f, 255.f));
      }
    }
  const uint8_t green[3] = {40, 220, 40}, blue[3] = {40, 120, 255};
  if (gt) draw_cuboid(main, K, *gt, obj.mesh.bbox_min, obj.mesh.bbox_max, green);
  for (const auto& e : r.estimates) draw_cuboid(main, K, e.pose, obj.mesh.bbox_min, obj.mesh.bbox_max, blue);
  for (int y = 0; y < H; ++y)
    std::copy_n(&main.pixels[size_t(y) * W * 3], size_t(W) * 3, &out.pixels[size_t(y) * (W + P) * 3]);
  if (r.estimates.empty()) return out;
  // Side panel: the crop with its matches coloured by normalised object coordinates
  // (top), and the matched template (bottom), each P x P.
  const Estimate& e = r.estimates.front();
  // The crop as stage 2 saw it (turned, where it turned it), so it looks like its template.
  Crop big = square_crop(e.crop.centre().x(), e.crop.centre().y(), e.crop.size / e.crop.scale, P);
  big.angle = e.crop.angle;
  const Image8 crop = sample_crop(rgb, big);
  for (int y = 0; y < P && y < H; ++y)
    for (int x = 0; x < P; ++x)
      for (int c = 0; c < 3; ++c) out.pixels[(size_t(y) * (W + P) + W + x) * 3 + c] = uint8_t(crop.at(x, y)[c] / 2);
  const Eigen::Vector3f lo = obj.mesh.bbox_min, sz = obj.mesh.bbox_size().cwiseMax(Eigen::Vector3f::Constant(1e-3f));
  for (size_t i = 0; i < e.points2d.size(); ++i) {
    const Eigen::Vector2d p = e.points2d[i];
    const Eigen::Vector2d q = big.from_image(p);
    const int x = int(std::lround(q.x())), y = int(std::lround(q.y()));
    uint8_t c[3];
    for (int k = 0; k < 3; ++k) c[k] = uint8_t(std::clamp((float(e.points3d[i][k]) - lo[k]) / sz[k], 0.f, 1.f) * 255);
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx)
        if (x + dx >= 0 && x + dx < P && y + dy >= 0 && y + dy < std::min(P, H))
          for (int k = 0; k < 3; ++k) out.pixels[(size_t(y + dy) * (W + P) + W + x + dx) * 3 + k] = c[k];
  }
  if (!e.template_rgb.pixels.empty() && 2 * P <= H) {
    const int T = e.template_rgb.width;
    const uint8_t* t = e.template_rgb.pixels.data();
    for (int y = 0; y < P; ++y)
      for (int x = 0; x < P; ++x)
        for (int c = 0; c < 3; ++c)
          out.pixels[(size_t(P + y) * (W + P) + W + x) * 3 + c] = t[(size_t(y * T / P) * T + x * T / P) * 3 + c];
  }
  return out;
}

}  // namespace osop::pipeline
