#include "pipeline/contour_refinement.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Dense>

namespace osop::pipeline {

void check_contour_refine_options(const ContourRefineOptions& o) {
  const auto bad = [](const std::string& what) { throw std::invalid_argument("contour refinement: " + what); };
  if (o.levels < 0 || o.levels > 8) bad("levels must be in [0, 8], not " + std::to_string(o.levels));
  if (o.iterations < 1 || o.iterations > 20) bad("iterations must be in [1, 20], not " + std::to_string(o.iterations));
  if (!(o.search_fraction > 0 && o.search_fraction <= 0.5)) bad("search_fraction must be in (0, 0.5]");
  if (!(o.min_px >= 1 && o.first_min_px >= o.min_px)) bad("radii: need 1 <= min_px <= first_min_px");
  if (o.max_points < o.min_points || o.min_points < 6) bad("need 6 <= min_points <= max_points");
  if (o.colour_bins < 2 || o.colour_bins > 32) bad("colour_bins must be in [2, 32], not " + std::to_string(o.colour_bins));
  if (!(o.min_contrast >= 0) || !(o.damping >= 0) || !(o.max_move_d > 0) || !(o.max_turn_deg > 0))
    bad("min_contrast and damping must be >= 0, the move limits > 0");
}

namespace {

using Window = ImageWindow;
// image_window, refused where it is narrower than 3 pixels (no outline inside it).
bool window_of(const std::array<int, 4>& b, const Intrinsics& K, int W, int H, int margin, Window& win) {
  return image_window(b, K, W, H, margin, win) && win.w >= 3 && win.h >= 3;
}

// The RGB colour bin of pixel (x, y), bins a channel: in [0, bins^3).
size_t colour_bin(const Image8& rgb, int x, int y, int bins) {
  const uint8_t* c = rgb.at(x, y);
  const auto q = [&](uint8_t v) { return size_t(v) * size_t(bins) / 256; };  // [0, bins)
  return (q(c[0]) * size_t(bins) + q(c[1])) * size_t(bins) + q(c[2]);
}

// The object's and the background's colours: histograms of the pixels inside and outside a
// silhouette (values > 0 and 0; pixels below 0 are neither's), and from them each colour's
// probability of being the object's.
class ColourModel {
 public:
  // side: the window's pixels, > 0 the object's (a silhouette's depth), 0 the background's.
  ColourModel(const Image8& rgb, const Window& win, const std::vector<float>& side, int bins)
      : rgb_(rgb), bins_(bins), fg_(size_t(bins) * bins * bins, 0.0), bg_(fg_) {
    double nf = 0, nb = 0;
    for (int y = 0; y < win.h; ++y)
      for (int x = 0; x < win.w; ++x) {
        const float v = side[size_t(y) * win.w + x];
        if (v < 0) continue;  // neither's (visible_box: the silhouette beyond the known object)
        const bool on = v > 0;
        (on ? fg_ : bg_)[bin(x + win.x0, y + win.y0)] += 1;
        (on ? nf : nb) += 1;
      }
    // Densities with a pseudo-count, so an unseen colour is neither's.
    for (size_t i = 0; i < fg_.size(); ++i) fg_[i] = (fg_[i] + 0.5) / (nf + 0.5 * fg_.size()), bg_[i] = (bg_[i] + 0.5) / (nb + 0.5 * bg_.size());
  }
  // log P(object | colour at x, y) and log P(background | ...), the posterior clamped to
  // [0.02, 0.98] so one pixel cannot decide a line.
  void log_posteriors(int x, int y, double& lf, double& lb) const {
    const size_t i = bin(x, y);
    const double pf = std::clamp(fg_[i] / (fg_[i] + bg_[i]), 0.02, 0.98);
    lf = std::log(pf), lb = std::log(1 - pf);
  }

 private:
  size_t bin(int x, int y) const { return colour_bin(rgb_, x, y, bins_); }
  const Image8& rgb_;
  int bins_;
  std::vector<double> fg_, bg_;
};

// Mean log-probability of the window's pixels under the pose's silhouette (inside: the
// object's, outside: the background's) by the colour model.
double explained(const Image8& rgb, const Window& win, const std::vector<float>& depth, const ColourModel& cm) {
  double sum = 0;
  for (int y = 0; y < win.h; ++y)
    for (int x = 0; x < win.w; ++x) {
      double lf, lb;
      cm.log_posteriors(x + win.x0, y + win.y0, lf, lb);
      sum += depth[size_t(y) * win.w + x] > 0 ? lf : lb;
    }
  return sum / (double(win.w) * win.h);
}

// One Gauss-Newton step at the given search radius; false where too few outline points
// found a boundary.
bool step(const Image8& rgb, const Intrinsics& K, Pose& p, const ContourModel& m, double r, const ContourRefineOptions& o) {
  const int R = int(std::ceil(r)), C = std::max(2, R / 2);  // search, and context pixels beyond it on each side
  Window win;
  if (!window_of(m.box(p), K, rgb.width, rgb.height, R + C + 2, win)) return false;
  const RenderOutput out = m.render(p, win.K, win.w, win.h);
  const ColourModel cm(rgb, win, out.depth, o.colour_bins);
  const auto in = [&](int x, int y) { return x >= 0 && y >= 0 && x < win.w && y < win.h && out.depth[size_t(y) * win.w + x] > 0; };
  std::vector<int> outline;  // window pixels; the window's own edge is the image's border (clipped), not an outline
  for (int y = 1; y + 1 < win.h; ++y)
    for (int x = 1; x + 1 < win.w; ++x)
      if (in(x, y) && (!in(x - 1, y) || !in(x + 1, y) || !in(x, y - 1) || !in(x, y + 1))) outline.push_back(y * win.w + x);
  if (int(outline.size()) < o.min_points) return false;
  const size_t stride = std::max<size_t>(1, outline.size() / size_t(o.max_points));

  std::vector<Eigen::Matrix<double, 6, 1>> J;
  std::vector<double> d;
  const int L = R + C;  // the line's pixels: offsets -L .. L along the outward normal
  std::vector<double> lf(size_t(2 * L + 1)), lb(lf.size()), energy(size_t(2 * R + 1));
  for (size_t k = 0; k < outline.size(); k += stride) {
    const int x = outline[k] % win.w, y = outline[k] / win.w;
    double nx, ny;
    if (!outline_normal(in, x, y, nx, ny)) continue;
    const float* q = &out.xyz[4 * (size_t(y) * win.w + x)];
    const Eigen::Vector3d P = p.apply(Eigen::Vector3d(q[0], q[1], q[2]));
    if (P.z() <= 0) continue;
    // The line's pixels' log-probabilities; a line leaving the image is not used.
    const double u = x + win.x0, v = y + win.y0;
    bool inside = true;
    for (int s = -L; s <= L && inside; ++s) {
      const int px = int(std::lround(u + s * nx)), py = int(std::lround(v + s * ny));
      if (px < 0 || py < 0 || px >= rgb.width || py >= rgb.height) inside = false;
      else cm.log_posteriors(px, py, lf[size_t(s + L)], lb[size_t(s + L)]);
    }
    if (!inside) continue;
    // The boundary after pixel b (b in -R .. R): the object's pixels up to b, the
    // background's beyond. Its energy by running sums.
    double e = 0;
    for (int s = -L; s <= L; ++s) e += lb[size_t(s + L)];  // everything background ...
    for (int s = -L; s < -R; ++s) e += lf[size_t(s + L)] - lb[size_t(s + L)];  // ... but the context inside
    int best = -R;
    for (int b = -R; b <= R; ++b) {
      e += lf[size_t(b + L)] - lb[size_t(b + L)];
      energy[size_t(b + R)] = e;
      if (e > energy[size_t(best + R)]) best = b;
    }
    const auto [lo, hi] = std::minmax_element(energy.begin(), energy.end());
    if (*hi - *lo < o.min_contrast) continue;  // the colours do not change along this line
    double sub = 0;
    if (best > -R && best < R) {
      const double em = energy[size_t(best - 1 + R)], ep = energy[size_t(best + 1 + R)], den = em - 2 * energy[size_t(best + R)] + ep;
      if (den < 0) sub = std::clamp(0.5 * (em - ep) / den, -0.5, 0.5);
    }
    // The outline pixel (offset 0) is the silhouette's last: its boundary lies after it, so
    // a boundary found after pixel b asks the outline to move by b.
    const double target = best + sub;
    // d(n . u) / d(omega, v) for the camera point moved as P + omega x P + v.
    Eigen::Matrix<double, 2, 3> du;
    du << K.fx / P.z(), 0, -K.fx * P.x() / (P.z() * P.z()), 0, K.fy / P.z(), -K.fy * P.y() / (P.z() * P.z());
    const Eigen::RowVector3d nd = Eigen::RowVector2d(nx, ny) * du;
    Eigen::Matrix3d minus_skew;
    minus_skew << 0, P.z(), -P.y(), -P.z(), 0, P.x(), P.y(), -P.x(), 0;
    Eigen::Matrix<double, 6, 1> row;
    row.head<3>() = (nd * minus_skew).transpose();
    row.tail<3>() = nd.transpose();
    J.push_back(row), d.push_back(target);
  }
  if (int(J.size()) < o.min_points) return false;

  // Iteratively reweighted least squares (Tukey), Levenberg-damped.
  std::vector<double> w(J.size(), 1.0);
  Eigen::Matrix<double, 6, 1> xi = Eigen::Matrix<double, 6, 1>::Zero();
  for (int pass = 0; pass < 3; ++pass) {
    Eigen::Matrix<double, 6, 6> A = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> b = Eigen::Matrix<double, 6, 1>::Zero();
    for (size_t i = 0; i < J.size(); ++i) A += w[i] * J[i] * J[i].transpose(), b += w[i] * d[i] * J[i];
    A.diagonal() *= 1 + o.damping;
    A.diagonal().array() += 1e-9 * std::max(1.0, A.diagonal().maxCoeff());
    xi = A.ldlt().solve(b);
    if (!xi.allFinite()) return false;
    std::vector<double> e(J.size());
    for (size_t i = 0; i < J.size(); ++i) e[i] = std::abs(J[i].dot(xi) - d[i]);
    std::vector<double> sorted = e;
    std::nth_element(sorted.begin(), sorted.begin() + long(sorted.size() / 2), sorted.end());
    const double c = std::max(1.0, 4.685 * 1.4826 * sorted[sorted.size() / 2]);
    for (size_t i = 0; i < J.size(); ++i) w[i] = e[i] < c ? std::pow(1 - (e[i] / c) * (e[i] / c), 2) : 0.0;
  }
  const Eigen::Vector3d omega = xi.head<3>();
  const double angle = omega.norm();
  const Eigen::Matrix3d Rw = angle > 0 ? Eigen::AngleAxisd(angle, omega / angle).toRotationMatrix() : Eigen::Matrix3d::Identity();
  p.R = Rw * p.R;
  p.t = Rw * p.t + xi.tail<3>();
  return true;
}

}  // namespace

ContourRefinement refine_on_contour(const Image8& rgb, const Intrinsics& K, const Pose& start, const ContourModel& model,
                                    const ContourRefineOptions& o) {
  check_contour_refine_options(o);
  ContourRefinement r;
  r.pose = start;
  if (o.levels == 0) return r;
  if (!model.box || !model.render || !(model.diameter > 0)) throw std::invalid_argument("contour refinement: the model needs a box, a render and a diameter");
  if (rgb.channels < 3) throw std::invalid_argument("contour refinement: needs an RGB image");
  const std::array<int, 4> b0 = model.box(start);
  const double r0 = std::max(o.first_min_px, o.search_fraction * std::max(b0[2], b0[3]));
  Pose p = start;
  for (int level = 0; level < o.levels; ++level)
    for (int it = 0; it < o.iterations; ++it) {
      if (!step(rgb, K, p, model, std::max(o.min_px, r0 / double(1 << level)), o)) break;
      ++r.steps;
    }
  if (r.steps == 0) return r;
  const double moved = (p.t - start.t).norm(), turned = rotation_angle_deg(p.R, start.R);
  if (!(moved < o.max_move_d * model.diameter && turned < o.max_turn_deg)) return r;
  // Both poses judged on one window (both boxes and a margin) by the start's colours.
  const std::array<int, 4> b1 = model.box(p);
  if (b1[2] <= 0 || b1[3] <= 0) return r;
  const int x0 = std::min(b0[0], b1[0]), y0 = std::min(b0[1], b1[1]);
  const std::array<int, 4> both{x0, y0, std::max(b0[0] + b0[2], b1[0] + b1[2]) - x0, std::max(b0[1] + b0[3], b1[1] + b1[3]) - y0};
  Window win;
  if (!window_of(both, K, rgb.width, rgb.height, int(std::ceil(r0)) + 2, win)) return r;
  const std::vector<float> at_start = model.render(start, win.K, win.w, win.h).depth;
  const ColourModel cm(rgb, win, at_start, o.colour_bins);
  r.fit_before = explained(rgb, win, at_start, cm);
  r.fit_after = explained(rgb, win, model.render(p, win.K, win.w, win.h).depth, cm);
  if (r.fit_after >= r.fit_before) r.pose = p, r.kept = true;
  return r;
}

std::array<int, 4> visible_box(const Image8& rgb, const Intrinsics& K, const Pose& pose, const ContourModel& model,
                               const std::vector<uint8_t>& object, const ContourRefineOptions& o, int min_pixels) {
  check_contour_refine_options(o);
  if (!model.box || !model.render) throw std::invalid_argument("visible box: the model needs a box and a render");
  if (rgb.channels < 3) throw std::invalid_argument("visible box: needs an RGB image");
  if (object.size() != size_t(rgb.width) * rgb.height) throw std::invalid_argument("visible box: the object mask is not the image's size");
  const std::array<int, 4> b = model.box(pose);
  Window win;
  if (b[2] <= 0 || b[3] <= 0 ||
      !window_of(b, K, rgb.width, rgb.height, int(std::ceil(std::max(o.first_min_px, o.search_fraction * std::max(b[2], b[3])))), win))
    return {0, 0, 0, 0};
  const std::vector<float> depth = model.render(pose, win.K, win.w, win.h).depth;
  // The object's colours from `object`'s pixels in the window, the background's from the
  // window's pixels outside both the silhouette and `object`.
  std::vector<float> side(depth.size(), 0.0f);  // > 0: the object's; 0: the background's; < 0: neither
  size_t known = 0;
  for (int y = 0; y < win.h; ++y)
    for (int x = 0; x < win.w; ++x) {
      const size_t i = size_t(y) * win.w + x;
      const bool obj = object[size_t(y + win.y0) * rgb.width + x + win.x0] != 0;
      side[i] = obj ? 1.0f : depth[i] > 0 ? -1.0f : 0.0f;
      known += obj;
    }
  if (known == 0) return {0, 0, 0, 0};
  const ColourModel cm(rgb, win, side, o.colour_bins);
  std::vector<int> xs, ys;
  for (int y = 0; y < win.h; ++y)
    for (int x = 0; x < win.w; ++x) {
      if (depth[size_t(y) * win.w + x] <= 0) continue;
      double lf, lb;
      cm.log_posteriors(x + win.x0, y + win.y0, lf, lb);
      if (lf > lb) xs.push_back(x + win.x0), ys.push_back(y + win.y0);
    }
  if (int(xs.size()) < std::max(1, min_pixels)) return {0, 0, 0, 0};
  const auto [x0, x1] = std::minmax_element(xs.begin(), xs.end());
  const auto [y0, y1] = std::minmax_element(ys.begin(), ys.end());
  return {*x0, *y0, *x1 - *x0 + 1, *y1 - *y0 + 1};
}

std::vector<double> region_fits(const Image8& rgb, const Intrinsics& K, const std::vector<Pose>& poses, const ContourModel& model,
                                const ContourRefineOptions& o) {
  check_contour_refine_options(o);
  if (!model.box || !model.render) throw std::invalid_argument("region fits: the model needs a box and a render");
  if (rgb.channels < 3) throw std::invalid_argument("region fits: needs an RGB image");
  std::vector<double> fits(poses.size(), 0.0);
  std::vector<std::array<int, 4>> boxes;
  int x0 = rgb.width, y0 = rgb.height, x1 = 0, y1 = 0, side = 0;
  for (const Pose& p : poses) {
    boxes.push_back(model.box(p));
    const std::array<int, 4>& b = boxes.back();
    if (b[2] <= 0 || b[3] <= 0) continue;
    x0 = std::min(x0, b[0]), y0 = std::min(y0, b[1]), x1 = std::max(x1, b[0] + b[2]), y1 = std::max(y1, b[1] + b[3]);
    side = std::max({side, b[2], b[3]});
  }
  Window win;
  if (side == 0 || !window_of({x0, y0, x1 - x0, y1 - y0}, K, rgb.width, rgb.height, int(std::ceil(std::max(o.first_min_px, o.search_fraction * side))), win))
    return fits;
  const int bins = o.colour_bins, n = bins * bins * bins;
  std::vector<int> bin(size_t(win.w) * win.h);
  for (int y = 0; y < win.h; ++y)
    for (int x = 0; x < win.w; ++x) bin[size_t(y) * win.w + x] = int(colour_bin(rgb, x + win.x0, y + win.y0, bins));
  std::vector<double> in(size_t(n), 0.0), all(size_t(n), 0.0);
  for (int b : bin) all[size_t(b)] += 1;
  const double N = double(bin.size());
  for (size_t k = 0; k < poses.size(); ++k) {
    if (boxes[k][2] <= 0 || boxes[k][3] <= 0) continue;
    const std::vector<float> depth = model.render(poses[k], win.K, win.w, win.h).depth;
    std::fill(in.begin(), in.end(), 0.0);
    double n_in = 0;
    for (size_t i = 0; i < bin.size(); ++i)
      if (depth[i] > 0) in[size_t(bin[i])] += 1, n_in += 1;
    if (n_in == 0 || n_in == N) continue;
    // I(side; colour) = sum over colours and sides of p(c, s) log(p(c, s) / (p(c) p(s))).
    double mi = 0;
    for (int c = 0; c < n; ++c) {
      const double a = in[size_t(c)], b = all[size_t(c)] - a;
      if (a > 0) mi += a / N * std::log(a * N / (all[size_t(c)] * n_in));
      if (b > 0) mi += b / N * std::log(b * N / (all[size_t(c)] * (N - n_in)));
    }
    fits[k] = std::max(0.0, mi);
  }
  return fits;
}

}  // namespace osop::pipeline
