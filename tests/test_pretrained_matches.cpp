// The untrained stage 3 (nets/pretrained_matches.hpp): on the host, the window argmax against
// a brute-force one, the alignment recovering a known scale and shift of a synthetic grid
// and the aligned search finding every cell there, sizes that do not fit named; on the
// device (lavapipe, validation on), the GEMM's cosines against the host reference, and a
// rendered object matched to itself scaled in the crop.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include <filesystem>

#include "nets/pretrained_matches.hpp"
#include "nn/safetensors.hpp"
#include "vk/error.hpp"
#include "vk_fixture.hpp"

namespace osop::test {
namespace {

constexpr int kGrid = 32, kDim = 16;

// A smooth random field of unit vectors (neighbours alike, far cells not), as features are.
std::vector<float> field(uint64_t seed, double cx, double cy, double s) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  // Each channel: a sum of a few random plane waves; position p is sampled at c + (p - c) / s + d.
  std::vector<std::array<double, 4>> waves(size_t(kDim) * 4);
  for (auto& w : waves) w = {n(rng) * 0.5, n(rng) * 0.5, n(rng) * 3.14, n(rng)};
  std::vector<float> g(size_t(kGrid) * kGrid * kDim);
  const double c = 0.5 * (kGrid - 1);
  for (int y = 0; y < kGrid; ++y)
    for (int x = 0; x < kGrid; ++x) {
      const double px = c + (x - c) / s + cx, py = c + (y - c) / s + cy;
      float* v = g.data() + (size_t(y) * kGrid + x) * kDim;
      double norm = 0;
      for (int k = 0; k < kDim; ++k) {
        double a = 0;
        for (int j = 0; j < 4; ++j) {
          const auto& w = waves[size_t(k) * 4 + j];
          a += w[3] * std::cos(w[0] * px + w[1] * py + w[2]);
        }
        v[k] = float(a), norm += a * a;
      }
      for (int k = 0; k < kDim; ++k) v[k] = float(v[k] / std::sqrt(norm));
    }
  return g;
}

float dot(const std::vector<float>& a, size_t i, const std::vector<float>& b, size_t j) {
  float c = 0;
  for (int k = 0; k < kDim; ++k) c += a[i * kDim + k] * b[j * kDim + k];
  return c;
}

TEST(PretrainedMatches, WindowArgmaxEqualsBruteForce) {
  const std::vector<float> q = field(1, 0, 0, 1), t = field(2, 0, 0, 1);
  std::vector<uint8_t> on(size_t(kGrid) * kGrid);
  std::mt19937 rng(3);
  for (auto& o : on) o = rng() % 3 != 0;
  const int r = 3;
  const nets::GridMatch m = nets::match_grids(nets::cosine_matrix(q, t, kGrid * kGrid, kDim), on, kGrid, r);
  for (int y = 0; y < kGrid; ++y)
    for (int x = 0; x < kGrid; ++x) {
      float best = -2;
      int bx = -1, by = -1;
      for (int ty = 0; ty < kGrid; ++ty)
        for (int tx = 0; tx < kGrid; ++tx) {
          if (std::abs(tx - x) > r || std::abs(ty - y) > r || !on[size_t(ty) * kGrid + tx]) continue;
          const float c = dot(q, size_t(y) * kGrid + x, t, size_t(ty) * kGrid + tx);
          if (c > best) best = c, bx = tx, by = ty;
        }
      const size_t i = size_t(y) * kGrid + x;
      ASSERT_NEAR(m.score[i], best, 1e-5f) << x << "," << y;
      if (bx >= 0) {  // the sub-cell refinement moves at most half a cell from the argmax
        EXPECT_LE(std::abs(m.x[i] - bx), 0.5f);
        EXPECT_LE(std::abs(m.y[i] - by), 0.5f);
      }
    }
}

TEST(PretrainedMatches, AlignmentRecoversScaleAndShift) {
  // The template grid shows the query's field scaled by 1.2 about the centre and moved by
  // (3, -2) cells: query cell p is at template c + 1.2 (p - c) + (3, -2).
  const double s = 1.2, dx = 3, dy = -2;
  const std::vector<float> q = field(7, 0, 0, 1);
  // t(u) = q-field at c + (u - c - d) / s, i.e. field(...) sampled that way.
  std::vector<float> t(q.size());
  {
    const std::vector<float> base = field(7, -dx / s, -dy / s, s);  // position c + (u - c) / s - d / s
    t = base;
  }
  std::vector<uint8_t> q_on(size_t(kGrid) * kGrid, 0), t_on(size_t(kGrid) * kGrid, 1);
  for (int y = 8; y < 24; ++y)
    for (int x = 8; x < 24; ++x) q_on[size_t(y) * kGrid + x] = 1;  // the object: the middle of the crop
  nets::PretrainedMatchOptions o;
  const std::vector<float> cos = nets::cosine_matrix(q, t, kGrid * kGrid, kDim);
  const nets::GridAlignment al = nets::align_grids(cos, q_on, t_on, kGrid, o);
  EXPECT_NEAR(al.scale, s, 0.03);
  EXPECT_NEAR(al.dx, dx, 0.5);
  EXPECT_NEAR(al.dy, dy, 0.5);
  EXPECT_GT(al.score, 0.9);
  // Centred scores (each cell's cosines less their mean on the template) find the same.
  nets::PretrainedMatchOptions oc;
  oc.align_centred = true;
  const nets::GridAlignment ac = nets::align_grids(cos, q_on, t_on, kGrid, oc);
  EXPECT_NEAR(ac.scale, s, 0.03);
  EXPECT_NEAR(ac.dx, dx, 0.5);
  EXPECT_NEAR(ac.dy, dy, 0.5);
  // Its score is the plain alignment's (hypotheses rank by it exactly as with plain scores).
  EXPECT_DOUBLE_EQ(ac.score, al.score);
  // Searching 1 cell around the aligned position finds each object cell where it went.
  std::vector<float> centre(size_t(kGrid) * kGrid * 2);
  const double c = 0.5 * (kGrid - 1);
  for (int y = 0; y < kGrid; ++y)
    for (int x = 0; x < kGrid; ++x) {
      centre[2 * (size_t(y) * kGrid + x)] = float(c + al.scale * (x - c) + al.dx);
      centre[2 * (size_t(y) * kGrid + x) + 1] = float(c + al.scale * (y - c) + al.dy);
    }
  const nets::GridMatch m = nets::match_grids(cos, t_on, kGrid, 1, centre);
  int right = 0, n = 0;
  for (int y = 8; y < 24; ++y)
    for (int x = 8; x < 24; ++x) {
      const size_t i = size_t(y) * kGrid + x;
      ++n;
      right += std::hypot(m.x[i] - (c + s * (x - c) + dx), m.y[i] - (c + s * (y - c) + dy)) <= 1.0;
    }
  EXPECT_GE(right, n * 9 / 10) << right << " of " << n;
}

TEST(PretrainedMatches, CentredAlignmentKeepsTheScaleAndRanksByThePlainScore) {
  // A mask that bleeds two cells past the object, and cosines as real features give them:
  // 0.8 to anywhere on the template's object, 1 at the cell's own place. Plain scores then
  // gain by shrinking the crop until the bleeding cells land on the object too (the
  // containment pull); centred ones find the true scale. The centred alignment's score is
  // the plain alignment's own, so hypotheses rank exactly as with plain scores.
  const size_t n = size_t(kGrid) * kGrid;
  std::vector<uint8_t> q_on(n, 0), t_on(n, 0);
  for (int y = 6; y < 26; ++y)
    for (int x = 6; x < 26; ++x) q_on[size_t(y) * kGrid + x] = 1;
  for (int y = 8; y < 24; ++y)
    for (int x = 8; x < 24; ++x) t_on[size_t(y) * kGrid + x] = 1;
  std::vector<float> cos(n * n, 0.0f);
  for (size_t a = 0; a < n; ++a)
    for (size_t j = 0; j < n; ++j) cos[a * n + j] = t_on[j] ? (a == j ? 1.0f : 0.8f) : 0.1f;
  nets::PretrainedMatchOptions o;
  const nets::GridAlignment plain = nets::align_grids(cos, q_on, t_on, kGrid, o);
  o.align_centred = true;
  const nets::GridAlignment centred = nets::align_grids(cos, q_on, t_on, kGrid, o);
  EXPECT_LT(plain.scale, 0.9);
  EXPECT_NEAR(centred.scale, 1.0, 0.02);
  EXPECT_NEAR(centred.dx, 0.0, 0.3);
  EXPECT_NEAR(centred.dy, 0.0, 0.3);
  EXPECT_GT(plain.score, 0.79);  // every crop cell on the object
  EXPECT_DOUBLE_EQ(centred.score, plain.score);  // not 0.64, the plain cosine where centred put it
  // A caller that only places skips the plain search: the same alignment, its own score.
  const nets::GridAlignment placed = nets::align_grids(cos, q_on, t_on, kGrid, o, /*ranking_score=*/false);
  EXPECT_DOUBLE_EQ(placed.scale, centred.scale);
  EXPECT_DOUBLE_EQ(placed.dx, centred.dx);
  EXPECT_DOUBLE_EQ(placed.dy, centred.dy);
  EXPECT_LT(placed.score, 0.5);  // the centred objective's (about 0.13), not the plain 0.80
}

TEST(PretrainedMatches, SizesThatDoNotFitAreNamed) {
  const std::vector<float> q = field(1, 0, 0, 1);
  std::vector<uint8_t> on(size_t(kGrid) * kGrid, 1);
  const std::vector<float> cos = nets::cosine_matrix(q, q, kGrid * kGrid, kDim);
  EXPECT_THROW(nets::cosine_matrix(q, std::vector<float>(10), kGrid * kGrid, kDim), vk::Error);
  EXPECT_THROW(nets::match_grids(std::vector<float>(10), on, kGrid, 2), vk::Error);
  EXPECT_THROW(nets::match_grids(cos, on, kGrid, 2, std::vector<float>(3)), vk::Error);
  EXPECT_THROW(nets::align_grids(cos, std::vector<uint8_t>(5), on, kGrid, {}), vk::Error);
}

class PretrainedMatcherTest : public VkTest {
 protected:
  void SetUp() override {
    VkTest::SetUp();
    const std::string wp = OSOP_ASSETS "/pretrained/mobilenet_v2_imagenet.safetensors";
    ASSERT_TRUE(std::filesystem::exists(wp)) << "missing " << wp;
    w_ = nn::WeightFile::load(wp);
    net_ = std::make_unique<nets::MobileNetV2>(ctx(), sched(), w_);
  }
  nn::WeightFile w_;
  std::unique_ptr<nets::MobileNetV2> net_;
};

// A textured disc on black (a template's look), of radius r pixels about (cx, cy).
Image8 disc(int size, double cx, double cy, double r, std::vector<uint8_t>* mask) {
  Image8 im{size, size, 3, std::vector<uint8_t>(size_t(size) * size * 3, 0)};
  if (mask) mask->assign(size_t(size) * size, 0);
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      const double u = (x + 0.5 - cx) / r, v = (y + 0.5 - cy) / r;  // in the disc's own units
      if (u * u + v * v > 1) continue;
      const size_t i = size_t(y) * size + x;
      im.pixels[i * 3] = uint8_t(128 + 100 * std::sin(7 * u) * std::cos(5 * v));
      im.pixels[i * 3 + 1] = uint8_t(128 + 100 * std::cos(9 * u + 3 * v));
      im.pixels[i * 3 + 2] = uint8_t(u > 0 ? 220 : 40);
      if (mask) (*mask)[i] = 255;
    }
  return im;
}

TEST_F(PretrainedMatcherTest, DeviceCosinesMatchTheHost) {
  nets::PretrainedMatcher m(ctx(), sched(), *net_);
  std::vector<uint8_t> mask;
  int dim = 0;
  const auto g = m.grids({disc(64, 32, 32, 24, &mask), disc(64, 30, 35, 20, nullptr)}, &dim);
  ASSERT_EQ(g.size(), 2u);
  EXPECT_EQ(dim, 24 + 32);  // blocks 2 and 5
  const std::vector<float> want = nets::cosine_matrix(g[0], g[1], kGrid * kGrid, dim), got = m.cosines(g[0], g[1], dim);
  ASSERT_EQ(got.size(), want.size());
  for (size_t i = 0; i < got.size(); ++i) ASSERT_NEAR(got[i], want[i], 1e-4f) << i;
  // Cells are unit vectors: a cell's cosine with itself is 1.
  const std::vector<float> self = m.cosines(g[0], g[0], dim);
  EXPECT_NEAR(self[5 * kGrid * kGrid + 5], 1.0f, 1e-4f);
}

TEST_F(PretrainedMatcherTest, AlignsAnObjectFramedTooWide) {
  // The template shows the disc at radius 24; the crop shows it at 20 (framed ~1.2x too
  // wide) and 4 px to the right: crop pixel p shows template pixel 32 + 1.2 (p - 36, p - 32).
  nets::PretrainedMatcher m(ctx(), sched(), *net_);
  std::vector<uint8_t> tmask, pmask8;
  const Image8 templ = disc(64, 32, 32, 24, &tmask), patch = disc(64, 36, 32, 20, &pmask8);
  std::vector<float> pmask(pmask8.begin(), pmask8.end());
  for (float& v : pmask) v /= 255.0f;
  nets::GridAlignment al;
  const nets::Matches mt = m.match(patch, templ, tmask, pmask, &al);
  EXPECT_NEAR(al.scale, 1.2, 0.06);
  // In grid cells (cell x is centred on pixel index 2x + 0.5; a pixel index is its centre's
  // coordinate - 0.5): the crop's disc centre, index 35.5 = cell 17.5, maps to the template's, cell 15.5.
  const double c = 15.5;
  EXPECT_NEAR(c + al.scale * (17.5 - c) + al.dx, 15.5, 0.5);
  EXPECT_NEAR(al.dy, 0.0, 0.5);
  int on = 0, right = 0;
  for (int p = 0; p < kGrid * kGrid; ++p) {
    if (mt.mask[size_t(p)] < 0.5f) continue;
    ++on;
    const double px = 2 * (p % kGrid) + 1.0, py = 2 * (p / kGrid) + 1.0;  // the cell's centre, continuous coordinates
    right += std::hypot(mt.u[size_t(p)] + 0.5 - (32 + 1.2 * (px - 36)), mt.v[size_t(p)] + 0.5 - (32 + 1.2 * (py - 32))) <= 2.0;
  }
  EXPECT_GT(on, 100);
  EXPECT_GE(right, on * 3 / 4) << right << " of " << on;
}

}  // namespace
}  // namespace osop::test
