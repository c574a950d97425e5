#include "nets/pretrained_matches.hpp"

#include <algorithm>
#include <cmath>

#include "kernels/gemm.hpp"
#include "nets/arch.hpp"
#include "nets/layers.hpp"
#include "vk/buffer.hpp"
#include "vk/error.hpp"
#include "vk/recorder.hpp"
#include "vk/scheduler.hpp"

namespace osop::nets {

namespace {
constexpr int G = kStage3OutSize;  // output grid (32): patch pixels 2i, 2i + 1
constexpr int P = 2 * G;           // the patch and template side the output refers to (64)
}  // namespace

std::vector<float> cosine_matrix(const std::vector<float>& q, const std::vector<float>& t, int cells, int dim) {
  if (q.size() != size_t(cells) * dim || t.size() != size_t(cells) * dim)
    throw vk::Error("cosine_matrix: expected two grids of " + std::to_string(cells) + " x " + std::to_string(dim) + " floats");
  std::vector<float> c(size_t(cells) * cells);
  for (int i = 0; i < cells; ++i)
    for (int j = 0; j < cells; ++j) {
      double acc = 0;
      for (int k = 0; k < dim; ++k) acc += double(q[size_t(i) * dim + k]) * t[size_t(j) * dim + k];
      c[size_t(i) * cells + j] = float(acc);
    }
  return c;
}

namespace {
void check_grid(const std::vector<float>& cos, const std::vector<uint8_t>& mask, int grid, const char* who) {
  const size_t n = size_t(grid) * grid;
  if (cos.size() != n * n || mask.size() != n)
    throw vk::Error(std::string(who) + ": expected a " + std::to_string(n) + "^2 cosine matrix and " + std::to_string(n) +
                    " mask values, got " + std::to_string(cos.size()) + " and " + std::to_string(mask.size()));
}
}  // namespace

GridMatch match_grids(const std::vector<float>& cos, const std::vector<uint8_t>& t_on, int grid, int radius, const std::vector<float>& centre) {
  check_grid(cos, t_on, grid, "match_grids");
  const size_t n = size_t(grid) * grid;
  if (!centre.empty() && centre.size() != 2 * n) throw vk::Error("match_grids: one window centre per query cell");
  GridMatch m;
  m.x.assign(n, 0.0f), m.y.assign(n, 0.0f), m.score.assign(n, -2.0f);
  const int side = 2 * radius + 1;
  std::vector<float> local(size_t(side) * side);
  for (int y = 0; y < grid; ++y)
    for (int x = 0; x < grid; ++x) {
      const size_t qi = size_t(y) * grid + x;
      const float* row = cos.data() + qi * n;
      // The window's centre (a cell of the template grid; the aligned position where given).
      const int cx = centre.empty() ? x : int(std::lround(centre[2 * qi])), cy = centre.empty() ? y : int(std::lround(centre[2 * qi + 1]));
      int bx = -1, by = -1;
      float best = -2.0f;
      std::fill(local.begin(), local.end(), -2.0f);
      for (int ty = std::max(0, cy - radius); ty <= std::min(grid - 1, cy + radius); ++ty)
        for (int tx = std::max(0, cx - radius); tx <= std::min(grid - 1, cx + radius); ++tx) {
          const size_t j = size_t(ty) * grid + tx;
          if (!t_on[j]) continue;
          const float c = row[j];
          local[size_t(ty - cy + radius) * side + size_t(tx - cx + radius)] = c;
          if (c > best) best = c, bx = tx, by = ty;
        }
      if (bx < 0) continue;
      const auto at = [&](int tx, int ty) {
        const int lx = tx - cx + radius, ly = ty - cy + radius;
        return lx < 0 || ly < 0 || lx >= side || ly >= side ? -2.0f : local[size_t(ly) * side + size_t(lx)];
      };
      // Parabola through (-1, c-), (0, c0), (+1, c+) where both neighbours were candidates.
      const auto refine = [](float cm, float c0, float cp) {
        if (cm < -1.5f || cp < -1.5f) return 0.0f;
        const float den = cm - 2 * c0 + cp;
        return den < 0 ? std::clamp(0.5f * (cm - cp) / den, -0.5f, 0.5f) : 0.0f;
      };
      m.x[qi] = float(bx) + refine(at(bx - 1, by), best, at(bx + 1, by));
      m.y[qi] = float(by) + refine(at(bx, by - 1), best, at(bx, by + 1));
      m.score[qi] = best;
    }
  return m;
}

GridAlignment align_grids(const std::vector<float>& cos, const std::vector<uint8_t>& q_on, const std::vector<uint8_t>& t_on, int grid,
                          const PretrainedMatchOptions& o, bool ranking_score) {
  check_grid(cos, q_on, grid, "align_grids");
  check_grid(cos, t_on, grid, "align_grids");
  const size_t n = size_t(grid) * grid;
  std::vector<int> qs;
  for (size_t i = 0; i < n; ++i)
    if (q_on[i]) qs.push_back(int(i));
  GridAlignment best;
  if (qs.empty() || std::none_of(t_on.begin(), t_on.end(), [](uint8_t v) { return v != 0; })) return best;
  std::vector<float> mean(qs.size(), 0.0f);  // align_centred: each query cell's mean cosine on the template's object
  if (o.align_centred) {
    size_t on = 0;
    for (size_t j = 0; j < n; ++j) on += t_on[j] != 0;
    for (size_t a = 0; a < qs.size(); ++a) {
      double acc = 0;
      for (size_t j = 0; j < n; ++j)
        if (t_on[j]) acc += cos[size_t(qs[a]) * n + j];
      mean[a] = float(acc / double(on));
    }
  }
  // Query cell a's cosine to template cell (u, v) (less its mean where centred): 0 off the
  // object or the grid.
  const auto at = [&](size_t a, int u, int v) {
    if (u < 0 || v < 0 || u >= grid || v >= grid) return 0.0f;
    const size_t j = size_t(v) * grid + u;
    return t_on[j] ? cos[size_t(qs[a]) * n + j] - mean[a] : 0.0f;
  };
  const double c = 0.5 * (grid - 1);
  best.score = -1e30;
  for (int si = 0; si < std::max(1, o.align_scales); ++si) {
    const double s = o.align_scales > 1 ? std::exp(-o.align_scale + 2 * o.align_scale * si / (o.align_scales - 1)) : 1.0;
    for (int dy = -o.align_shift; dy <= o.align_shift; ++dy)
      for (int dx = -o.align_shift; dx <= o.align_shift; ++dx) {
        double sum = 0;
        for (size_t a = 0; a < qs.size(); ++a)
          sum += at(a, int(std::lround(c + s * (qs[a] % grid - c) + dx)), int(std::lround(c + s * (qs[a] / grid - c) + dy)));
        // Ties (a flat score) go to the smallest change of framing.
        const double score = sum / qs.size() - 1e-6 * (std::abs(std::log(s)) + std::abs(dx) + std::abs(dy));
        if (score > best.score) best = {s, double(dx), double(dy), score};
      }
  }
  // Then finer, around the best: a quarter cell of shift, a quarter step of scale.
  const GridAlignment coarse = best;
  const double step = o.align_scales > 1 ? 2 * o.align_scale / (o.align_scales - 1) : 0.0;
  const auto mean_at = [&](double s, double dx, double dy) {  // bilinear between the template's cells
    double sum = 0;
    for (size_t a = 0; a < qs.size(); ++a) {
      const double u = c + s * (qs[a] % grid - c) + dx, v = c + s * (qs[a] / grid - c) + dy;
      const int u0 = int(std::floor(u)), v0 = int(std::floor(v));
      const double wu = u - u0, wv = v - v0;
      sum += (1 - wv) * ((1 - wu) * at(a, u0, v0) + wu * at(a, u0 + 1, v0)) + wv * ((1 - wu) * at(a, u0, v0 + 1) + wu * at(a, u0 + 1, v0 + 1));
    }
    return sum / qs.size();
  };
  best.score = -1e30;
  for (int si = -4; si <= 4; ++si) {
    const double s = coarse.scale * std::exp(step * si / 8);
    for (int jy = -4; jy <= 4; ++jy)
      for (int jx = -4; jx <= 4; ++jx) {
        const double dx = coarse.dx + 0.25 * jx, dy = coarse.dy + 0.25 * jy;
        const double score = mean_at(s, dx, dy);
        if (score > best.score) best = {s, dx, dy, score};
      }
  }
  // Where centred scores placed the template, the score is the plain alignment's own (its
  // best mean cosine), so that hypotheses ranked by it (EstimatorOptions::rgb_alignment_verify)
  // rank exactly as with plain scores: only the placement differs.
  if (o.align_centred && ranking_score) {
    PretrainedMatchOptions plain = o;
    plain.align_centred = false;
    best.score = align_grids(cos, q_on, t_on, grid, plain).score;
  }
  return best;
}

PretrainedMatcher::PretrainedMatcher(vk::Context& ctx, vk::Scheduler& sched, const MobileNetV2& net, PretrainedMatchOptions o)
    : ctx_(ctx), sched_(sched), net_(net), o_(std::move(o)), arena_(ctx) {
  if (o_.blocks.empty()) throw vk::Error("pretrained matches: no block to compare");
  for (int b : o_.blocks)
    if (b < 0 || b >= net_.blocks()) throw vk::Error("pretrained matches: block " + std::to_string(b) + " is not in the weights");
  if (o_.input < 32 || o_.input % 16 || o_.radius < 1) throw vk::Error("pretrained matches: input a multiple of 16 >= 32, radius >= 1");
}

std::vector<std::vector<float>> PretrainedMatcher::grids(const std::vector<Image8>& images, int* dim_out) {
  const int S = o_.input, B = int(images.size());
  const std::vector<float> x = MobileNetV2::batch_input_chw(images, 0, B, S);
  const nn::Tensor& xt = arena_.tensor("input", 3, S * B, S);
  upload_chw(sched_, x, xt);
  vk::Recorder rec = sched_.record();
  const auto taps = net_.record(rec, xt, arena_, o_.blocks, "match.", B);
  sched_.run(rec);
  int dim = 0;
  for (const nn::Tensor* t : taps) dim += t->channels;
  *dim_out = dim;
  std::vector<std::vector<float>> out(size_t(B), std::vector<float>(size_t(G) * G * dim, 0.0f));
  const float level_weight = 1.0f / std::sqrt(float(taps.size()));
  int off = 0;
  for (const nn::Tensor* t : taps) {
    const std::vector<float> f = download_chw(sched_, *t);
    const int fh = t->height / B, fw = t->width, C = t->channels;
    // Output cell i's centre, patch pixel 2i + 0.5, in this map's pixels (half-pixel centres).
    const auto src = [&](int i, int fs) { return std::clamp(((2 * i + 1) * (double(S) / P)) * fs / S - 0.5, 0.0, double(fs - 1)); };
    for (int n = 0; n < B; ++n) {
      std::vector<float>& g = out[size_t(n)];
      for (int gy = 0; gy < G; ++gy)
        for (int gx = 0; gx < G; ++gx) {
          const double sy = src(gy, fh), sx = src(gx, fw);
          const int y0 = int(sy), x0 = int(sx), y1 = std::min(y0 + 1, fh - 1), x1 = std::min(x0 + 1, fw - 1);
          const double wy = sy - y0, wx = sx - x0;
          float* v = g.data() + (size_t(gy) * G + gx) * dim + off;
          double norm = 0;
          for (int c = 0; c < C; ++c) {
            const auto at = [&](int yy, int xx) { return double(f[(size_t(c) * fh * B + size_t(n) * fh + yy) * fw + xx]); };
            const double val = (1 - wy) * ((1 - wx) * at(y0, x0) + wx * at(y0, x1)) + wy * ((1 - wx) * at(y1, x0) + wx * at(y1, x1));
            v[c] = float(val), norm += val * val;
          }
          const float s = norm > 0 ? float(level_weight / std::sqrt(norm)) : 0.0f;
          for (int c = 0; c < C; ++c) v[c] *= s;
        }
    }
    off += C;
  }
  return out;
}

std::vector<float> PretrainedMatcher::cosines(const std::vector<float>& q, const std::vector<float>& t, int dim) {
  const uint32_t n = uint32_t(G) * G;
  if (dim < 1 || q.size() != size_t(n) * dim || t.size() != size_t(n) * dim)
    throw vk::Error("pretrained matches: cosines of two " + std::to_string(n) + " x " + std::to_string(dim) + " grids");
  const vk::Buffer& qb = arena_.buffer("match.q", q.size());
  const vk::Buffer& tb = arena_.buffer("match.t", t.size());
  const vk::Buffer& cb = arena_.buffer("match.cos", size_t(n) * n);
  sched_.upload(qb, q.data(), q.size() * 4);
  sched_.upload(tb, t.data(), t.size() * 4);
  vk::Recorder rec = sched_.record();
  gemm(ctx_, rec, matrix(qb, n, uint32_t(dim)), matrix(tb, n, uint32_t(dim)), matrix(cb, n, n), /*b_transposed=*/true);
  sched_.run(rec);
  return sched_.download<float>(cb, size_t(n) * n);
}

Matches PretrainedMatcher::match(const Image8& patch, const Image8& templ, const std::vector<uint8_t>& template_mask,
                                 const std::vector<float>& patch_mask, GridAlignment* alignment, bool centred) {
  if (templ.width != templ.height || template_mask.size() != size_t(templ.width) * templ.height)
    throw vk::Error("pretrained matches: the template must be square with a mask of its size (" + std::to_string(templ.width) + "x" +
                    std::to_string(templ.height) + ", " + std::to_string(template_mask.size()) + " mask values)");
  if (patch.width != patch.height) throw vk::Error("pretrained matches: the patch must be square");
  if (!patch_mask.empty() && patch_mask.size() != size_t(patch.width) * patch.height)
    throw vk::Error("pretrained matches: the patch mask has " + std::to_string(patch_mask.size()) + " values for a " +
                    std::to_string(patch.width) + "-px patch");
  int dim = 0;
  const auto g = grids({patch, templ}, &dim);
  // A template cell is a candidate when most of its 2 x 2 block (at 64 px) is on the object.
  const int ts = templ.width;
  std::vector<uint8_t> on(size_t(G) * G, 0);
  for (int y = 0; y < G; ++y)
    for (int x = 0; x < G; ++x) {
      int n = 0;
      for (int dy = 0; dy < 2; ++dy)
        for (int dx = 0; dx < 2; ++dx) {
          const int px = std::min(ts - 1, (2 * x + dx) * ts / P), py = std::min(ts - 1, (2 * y + dy) * ts / P);
          n += template_mask[size_t(py) * ts + px] != 0;
        }
      on[size_t(y) * G + x] = n >= 2;
    }
  // The patch's object cells: its mask at each cell's centre pixel (patch pixel 2i + 1 at 64).
  const int ps = patch.width;
  std::vector<uint8_t> q_on(size_t(G) * G, 1);
  if (!patch_mask.empty())
    for (int y = 0; y < G; ++y)
      for (int x = 0; x < G; ++x)
        q_on[size_t(y) * G + x] = patch_mask[size_t(std::min(ps - 1, (2 * y + 1) * ps / P)) * ps + size_t(std::min(ps - 1, (2 * x + 1) * ps / P))] >= 0.5f;
  const std::vector<float> cos = cosines(g[0], g[1], dim);
  GridMatch gm;
  if (o_.align) {
    PretrainedMatchOptions ao = o_;
    ao.align_centred = o_.align_centred || centred;
    const GridAlignment al = align_grids(cos, q_on, on, G, ao, /*ranking_score=*/!centred || o_.align_centred);
    if (alignment) *alignment = al;
    std::vector<float> centre(size_t(G) * G * 2);
    const double c = 0.5 * (G - 1);
    for (int y = 0; y < G; ++y)
      for (int x = 0; x < G; ++x) {
        centre[2 * (size_t(y) * G + x)] = float(c + al.scale * (x - c) + al.dx);
        centre[2 * (size_t(y) * G + x) + 1] = float(c + al.scale * (y - c) + al.dy);
      }
    gm = match_grids(cos, on, G, o_.local_radius, centre);
  } else {
    gm = match_grids(cos, on, G, o_.radius);
  }
  Matches m;
  m.mask.assign(size_t(G) * G, 0.0f), m.u.assign(size_t(G) * G, 0), m.v.assign(size_t(G) * G, 0);
  for (size_t i = 0; i < m.mask.size(); ++i) {
    m.u[i] = std::clamp(int(std::lround(2 * gm.x[i] + 0.5)), 0, P - 1);
    m.v[i] = std::clamp(int(std::lround(2 * gm.y[i] + 0.5)), 0, P - 1);
    m.mask[i] = q_on[i] && gm.score[i] >= o_.min_cosine ? 1.0f : 0.0f;
  }
  return m;
}

}  // namespace osop::nets
