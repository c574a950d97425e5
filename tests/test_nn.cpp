// Network operators against double-precision CPU references on odd shapes.
#include <array>
#include <random>

#include "nn/conv2d.hpp"
#include "nn/ops.hpp"
#include "vk/error.hpp"
#include "vk/recorder.hpp"
#include "vk_fixture.hpp"

namespace osop::test {
namespace {

class NnTest : public VkTest {};


struct Case {
  int c, h, w;
  nn::ConvShape s;
};

TEST_F(NnTest, Conv2dMatchesDoubleReference) {
  using A = nn::ConvShape::Activation;
  auto shape = [](int ic, int oc, int kh, int kw, int st, int pad, int dil, A act) {
    nn::ConvShape s;
    s.in_c = ic, s.out_c = oc, s.kh = kh, s.kw = kw, s.stride_y = s.stride_x = st, s.pad_y = s.pad_x = pad;
    s.dilation_y = s.dilation_x = dil, s.activation = act;
    return s;
  };
  const std::vector<Case> cases = {{3, 17, 13, shape(3, 5, 3, 3, 1, 1, 1, A::None)},
                                   {8, 9, 11, shape(8, 16, 1, 1, 1, 0, 1, A::ReLU)},
                                   {7, 31, 29, shape(7, 9, 3, 3, 2, 1, 1, A::ReLU)},
                                   {5, 20, 23, shape(5, 6, 3, 3, 1, 2, 2, A::Sigmoid)},
                                   {6, 12, 10, shape(6, 21, 5, 3, 1, 0, 1, A::None)},
                                   {1, 1, 1, shape(1, 1, 1, 1, 1, 0, 1, A::Sigmoid)},
                                   {6, 11, 9, shape(6, 9, 3, 3, 1, 1, 1, A::ReLU)},    // grouped (3 groups, below)
                                   {8, 10, 10, shape(8, 8, 3, 3, 2, 1, 1, A::None)}};  // depthwise (8 groups)
  auto grouped = cases;
  grouped[6].s.groups = 3, grouped[7].s.groups = 8;
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-1, 1);
  for (const auto& cs : grouped) {
    std::vector<float> x(size_t(cs.c) * cs.h * cs.w), wt(size_t(cs.s.out_c) * cs.c / cs.s.groups * cs.s.kh * cs.s.kw), b(cs.s.out_c);
    for (auto* v : {&x, &wt, &b})
      for (auto& e : *v) e = u(rng);
    nn::Conv2d conv(ctx(), sched(), cs.s, wt, b);
    nn::Tensor xt = nn::make_tensor(ctx(), cs.c, cs.h, cs.w, "x");
    const int oh = cs.s.out_h(cs.h), ow = cs.s.out_w(cs.w);
    nn::Tensor yt = nn::make_tensor(ctx(), cs.s.out_c, oh, ow, "y");
    const auto packed = nn::pack_c4(x, cs.c, cs.h, cs.w);
    sched().upload(xt.buffer, packed.data(), packed.size() * 4);
    vk::Recorder rec = sched().record();
    conv.record(rec, xt, yt);
    sched().run(rec);
    const auto got = nn::unpack_c4(sched().download<float>(yt.buffer, yt.texels() * 4), cs.s.out_c, oh, ow);
    const auto want = conv_reference(x, cs.c, cs.h, cs.w, cs.s, wt, b);
    double max_abs = 0, scale = 0;
    for (size_t i = 0; i < want.size(); ++i) max_abs = std::max(max_abs, std::abs(got[i] - want[i])), scale = std::max(scale, std::abs(want[i]));
    EXPECT_LE(max_abs / std::max(scale, 1e-12), 1e-4) << cs.c << "->" << cs.s.out_c << " k" << cs.s.kh << "x" << cs.s.kw
                                                     << " s" << cs.s.stride_y << " p" << cs.s.pad_y << " d" << cs.s.dilation_y;
  }
}

// Batch norm folded into the weights equals batch norm applied after the convolution.
TEST_F(NnTest, FoldBatchNormMatchesBatchNormAfterConv) {
  const int c = 5, h = 9, w = 7, oc = 6;
  nn::ConvShape s;
  s.in_c = c, s.out_c = oc, s.kh = s.kw = 3, s.pad_y = s.pad_x = 1;
  std::mt19937 rng(9);
  std::uniform_real_distribution<float> u(-1, 1), pos(0.2f, 2.0f);
  std::vector<float> x(size_t(c) * h * w), wt(size_t(oc) * c * 9), b(oc), gamma(oc), beta(oc), mean(oc), var(oc);
  for (auto* v : {&x, &wt, &b, &gamma, &beta, &mean}) for (auto& e : *v) e = u(rng);
  for (auto& e : var) e = pos(rng);
  const auto plain = conv_reference(x, c, h, w, s, wt, b);
  auto wf = wt, bf = b;
  nn::fold_batch_norm(wf, bf, gamma, beta, mean, var, 1e-5f);
  nn::Conv2d conv(ctx(), sched(), s, wf, bf);
  nn::Tensor xt = nn::make_tensor(ctx(), c, h, w, "x"), yt = nn::make_tensor(ctx(), oc, h, w, "y");
  const auto packed = nn::pack_c4(x, c, h, w);
  sched().upload(xt.buffer, packed.data(), packed.size() * 4);
  vk::Recorder rec = sched().record();
  conv.record(rec, xt, yt);
  sched().run(rec);
  const auto got = nn::unpack_c4(sched().download<float>(yt.buffer, yt.texels() * 4), oc, h, w);
  for (int co = 0; co < oc; ++co)
    for (int p = 0; p < h * w; ++p) {
      const double want = gamma[co] * (plain[size_t(co) * h * w + p] - mean[co]) / std::sqrt(var[co] + 1e-5) + beta[co];
      ASSERT_NEAR(got[size_t(co) * h * w + p], want, 1e-4 * (1 + std::abs(want))) << co << "," << p;
    }
  std::vector<float> short_gamma(oc - 1, 1.f);
  EXPECT_THROW(nn::fold_batch_norm(wf, bf, short_gamma, beta, mean, var), vk::Error);
}

TEST_F(NnTest, Conv2dShapeErrorsNameTheShapes) {
  nn::ConvShape s;
  s.in_c = 4, s.out_c = 8, s.kh = s.kw = 3, s.pad_y = s.pad_x = 1;
  EXPECT_THROW(nn::Conv2d(ctx(), sched(), s, std::vector<float>(10), {}), vk::Error);
  nn::Conv2d conv(ctx(), sched(), s, std::vector<float>(8 * 4 * 9, 0.1f), {});
  nn::Tensor x = nn::make_tensor(ctx(), 3, 8, 8), y = nn::make_tensor(ctx(), 8, 8, 8);
  vk::Recorder rec = sched().record();
  try {
    conv.record(rec, x, y);
    FAIL();
  } catch (const vk::Error& e) {
    EXPECT_NE(std::string(e.what()).find("3 channels"), std::string::npos) << e.what();
  }
  nn::Tensor x4 = nn::make_tensor(ctx(), 4, 8, 8), y_bad = nn::make_tensor(ctx(), 8, 7, 8);
  EXPECT_THROW(conv.record(rec, x4, y_bad), vk::Error);
}

// Runs one operator on a random C x H x W input and returns the output as CHW floats.
template <class F>
std::vector<float> run_op(VkTest& t, vk::Context& ctx, vk::Scheduler& s, const std::vector<float>& x, int c, int h, int w,
                          int oh, int ow, F record) {
  nn::Tensor xt = nn::make_tensor(ctx, c, h, w, "x"), yt = nn::make_tensor(ctx, c, oh, ow, "y");
  const auto packed = nn::pack_c4(x, c, h, w);
  s.upload(xt.buffer, packed.data(), packed.size() * 4);
  vk::Recorder rec = s.record();
  record(rec, xt, yt);
  s.run(rec);
  return nn::unpack_c4(s.download<float>(yt.buffer, yt.texels() * 4), c, oh, ow);
}

std::vector<float> random_chw(int n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-2, 2);
  std::vector<float> v(n);
  for (auto& e : v) e = u(rng);
  return v;
}

TEST_F(NnTest, EltwisePoolingAndResize) {
  const int c = 7, h = 13, w = 11;  // 7 channels: a padded channel quad
  const auto x = random_chw(c * h * w, 21), x2 = random_chw(c * h * w, 22);
  // Element-wise.
  for (const auto op : {nn::Eltwise::Add, nn::Eltwise::Sub, nn::Eltwise::Mul}) {
    nn::Tensor bt = nn::make_tensor(ctx(), c, h, w, "b");
    const auto pb = nn::pack_c4(x2, c, h, w);
    sched().upload(bt.buffer, pb.data(), pb.size() * 4);
    const auto got = run_op(*this, ctx(), sched(), x, c, h, w, h, w,
                            [&](vk::Recorder& r, const nn::Tensor& a, const nn::Tensor& y) { nn::eltwise(ctx(), r, op, a, bt, y); });
    for (size_t i = 0; i < x.size(); ++i) {
      const float want = op == nn::Eltwise::Add ? x[i] + x2[i] : op == nn::Eltwise::Sub ? x[i] - x2[i] : x[i] * x2[i];
      ASSERT_NEAR(got[i], want, 1e-6) << i;
    }
  }
  // Max and average pooling, 3x3 stride 2 pad 1 (padding ignored in the average).
  for (const bool is_max : {true, false}) {
    nn::PoolShape ps;
    ps.kh = ps.kw = 3, ps.stride_y = ps.stride_x = 2, ps.pad_y = ps.pad_x = 1, ps.max = is_max;
    const int oh = ps.out_h(h), ow = ps.out_w(w);
    const auto got = run_op(*this, ctx(), sched(), x, c, h, w, oh, ow,
                            [&](vk::Recorder& r, const nn::Tensor& a, const nn::Tensor& y) { nn::pool2d(ctx(), r, ps, a, y); });
    for (int ch = 0; ch < c; ++ch)
      for (int oy = 0; oy < oh; ++oy)
        for (int ox = 0; ox < ow; ++ox) {
          double acc = is_max ? -1e30 : 0.0;
          int n = 0;
          for (int ky = 0; ky < 3; ++ky)
            for (int kx = 0; kx < 3; ++kx) {
              const int iy = oy * 2 - 1 + ky, ix = ox * 2 - 1 + kx;
              if (iy < 0 || ix < 0 || iy >= h || ix >= w) continue;
              const double v = x[(size_t(ch) * h + iy) * w + ix];
              acc = is_max ? std::max(acc, v) : acc + v;
              ++n;
            }
          if (!is_max) acc /= n;
          ASSERT_NEAR(got[(size_t(ch) * oh + oy) * ow + ox], acc, 1e-5) << (is_max ? "max" : "avg");
        }
  }
  // Global average.
  const auto gap = run_op(*this, ctx(), sched(), x, c, h, w, 1, 1,
                          [&](vk::Recorder& r, const nn::Tensor& a, const nn::Tensor& y) { nn::global_avg_pool(ctx(), r, a, y); });
  for (int ch = 0; ch < c; ++ch) {
    double sum = 0;
    for (int i = 0; i < h * w; ++i) sum += x[size_t(ch) * h * w + i];
    EXPECT_NEAR(gap[ch], sum / (h * w), 1e-5);
  }
  // Resize 13x11 -> 20x7 in every mode against the ONNX formulas.
  const int oh = 20, ow = 7;
  for (const auto mode : {nn::ResizeMode::LinearHalfPixel, nn::ResizeMode::LinearAlignCorners,
                          nn::ResizeMode::LinearAsymmetric, nn::ResizeMode::Nearest}) {
    const auto got = run_op(*this, ctx(), sched(), x, c, h, w, oh, ow,
                            [&](vk::Recorder& r, const nn::Tensor& a, const nn::Tensor& y) { nn::resize(ctx(), r, mode, a, y); });
    auto src = [&](int o, int in, int out) {
      if (mode == nn::ResizeMode::LinearAlignCorners) return out > 1 ? double(o) * (in - 1) / (out - 1) : 0.0;
      if (mode == nn::ResizeMode::LinearAsymmetric || mode == nn::ResizeMode::Nearest) return double(o) * in / out;
      return (o + 0.5) * in / out - 0.5;
    };
    auto at = [&](int ch, int y, int xx) {
      y = std::clamp(y, 0, h - 1), xx = std::clamp(xx, 0, w - 1);
      return double(x[(size_t(ch) * h + y) * w + xx]);
    };
    for (int ch = 0; ch < c; ++ch)
      for (int oy = 0; oy < oh; ++oy)
        for (int ox = 0; ox < ow; ++ox) {
          double want;
          if (mode == nn::ResizeMode::Nearest) {
            want = at(ch, int(std::floor(src(oy, h, oh))), int(std::floor(src(ox, w, ow))));
          } else {
            const double sy = std::clamp(src(oy, h, oh), 0.0, double(h - 1)), sx = std::clamp(src(ox, w, ow), 0.0, double(w - 1));
            const int y0 = int(std::floor(sy)), x0 = int(std::floor(sx));
            const double fy = sy - y0, fx = sx - x0;
            want = (1 - fy) * ((1 - fx) * at(ch, y0, x0) + fx * at(ch, y0, x0 + 1)) +
                   fy * ((1 - fx) * at(ch, y0 + 1, x0) + fx * at(ch, y0 + 1, x0 + 1));
          }
          ASSERT_NEAR(got[(size_t(ch) * oh + oy) * ow + ox], want, 1e-5) << "mode " << int(mode) << " at " << oy << "," << ox;
        }
  }
  // Softmax and argmax along channels.
  const auto sm = run_op(*this, ctx(), sched(), x, c, h, w, h, w,
                         [&](vk::Recorder& r, const nn::Tensor& a, const nn::Tensor& y) { nn::softmax_channels(ctx(), r, a, y); });
  nn::Tensor xt = nn::make_tensor(ctx(), c, h, w, "x"), am = nn::make_tensor(ctx(), 1, h, w, "argmax");
  {
    const auto packed = nn::pack_c4(x, c, h, w);
    sched().upload(xt.buffer, packed.data(), packed.size() * 4);
    vk::Recorder r = sched().record();
    nn::argmax_channels(ctx(), r, xt, am);
    sched().run(r);
  }
  const auto idx = nn::unpack_c4(sched().download<float>(am.buffer, am.texels() * 4), 1, h, w);
  for (int i = 0; i < h * w; ++i) {
    double m = -1e30, s = 0;
    int best = 0;
    for (int ch = 0; ch < c; ++ch) {
      const double v = x[size_t(ch) * h * w + i];
      if (v > m) m = v, best = ch;
    }
    for (int ch = 0; ch < c; ++ch) s += std::exp(x[size_t(ch) * h * w + i] - m);
    for (int ch = 0; ch < c; ++ch) ASSERT_NEAR(sm[size_t(ch) * h * w + i], std::exp(x[size_t(ch) * h * w + i] - m) / s, 1e-6);
    ASSERT_EQ(int(idx[i]), best);
  }
  // Concat 7 + 3 channels (quads straddle the boundary).
  {
    const auto x3 = random_chw(3 * h * w, 23);
    nn::Tensor bt = nn::make_tensor(ctx(), 3, h, w, "b"), yt = nn::make_tensor(ctx(), 10, h, w, "y");
    const auto pb = nn::pack_c4(x3, 3, h, w);
    sched().upload(bt.buffer, pb.data(), pb.size() * 4);
    vk::Recorder r = sched().record();
    nn::concat_channels(ctx(), r, xt, bt, yt);
    sched().run(r);
    const auto got = nn::unpack_c4(sched().download<float>(yt.buffer, yt.texels() * 4), 10, h, w);
    for (size_t i = 0; i < x.size(); ++i) ASSERT_EQ(got[i], x[i]);
    for (size_t i = 0; i < x3.size(); ++i) ASSERT_EQ(got[x.size() + i], x3[i]);
  }
  // C4HW4 -> pixel rows (the correlation layout), with a padded stride.
  {
    const uint32_t ld = 12;
    vk::Buffer rows(ctx(), size_t(h) * w * ld * 4, vk::MemoryUsage::Device, "rows");
    std::vector<float> junk(size_t(h) * w * ld, 7.0f);
    sched().upload(rows, junk.data(), junk.size() * 4);
    vk::Recorder r = sched().record();
    nn::to_rows(ctx(), r, xt, rows, ld);
    sched().run(r);
    const auto got = sched().download<float>(rows, size_t(h) * w * ld);
    for (int p = 0; p < h * w; ++p)
      for (uint32_t ch = 0; ch < ld; ++ch)
        ASSERT_EQ(got[size_t(p) * ld + ch], ch < uint32_t(c) ? x[size_t(ch) * h * w + p] : 0.0f) << p << "," << ch;
    EXPECT_THROW(nn::to_rows(ctx(), r, xt, rows, 6), vk::Error);
    // ... and back (from_rows), bit-exact.
    nn::Tensor back = nn::make_tensor(ctx(), c, h, w, "back");
    vk::Recorder r2 = sched().record();
    nn::from_rows(ctx(), r2, rows, ld, back);
    sched().run(r2);
    const auto round = nn::unpack_c4(sched().download<float>(back.buffer, back.texels() * 4), c, h, w);
    for (size_t i = 0; i < x.size(); ++i) ASSERT_EQ(round[i], x[i]) << i;
    EXPECT_THROW(nn::from_rows(ctx(), r2, rows, 6, back), vk::Error);
  }
  // One channel with an unpadded stride of 1 (attention maps), both ways.
  {
    const auto a = random_chw(h * w, 29);
    vk::Buffer rows(ctx(), size_t(h) * w * 4, vk::MemoryUsage::Device, "rows1");
    sched().upload(rows, a.data(), a.size() * 4);
    nn::Tensor t = nn::make_tensor(ctx(), 1, h, w, "t1");
    vk::Buffer again(ctx(), size_t(h) * w * 4, vk::MemoryUsage::Device, "rows1b");
    vk::Recorder r = sched().record();
    nn::from_rows(ctx(), r, rows, 1, t);
    nn::to_rows(ctx(), r, t, again, 1);
    sched().run(r);
    const auto got = sched().download<float>(again, size_t(h) * w);
    for (size_t i = 0; i < a.size(); ++i) ASSERT_EQ(got[i], a[i]) << i;
  }
  // Shape errors name the shapes.
  nn::Tensor a = nn::make_tensor(ctx(), 4, 8, 8), b = nn::make_tensor(ctx(), 4, 8, 7);
  vk::Recorder rec = sched().record();
  try {
    nn::eltwise(ctx(), rec, nn::Eltwise::Add, a, b, a);
    FAIL();
  } catch (const vk::Error& e) {
    EXPECT_NE(std::string(e.what()).find("4x8x7"), std::string::npos) << e.what();
  }
  EXPECT_THROW(nn::global_avg_pool(ctx(), rec, a, a), vk::Error);
}

// Pooling with ONNX's every option at once (asymmetric pads, dilation, ceil mode, counting
// the padding) and the max's indices, against a double reference on random data.
TEST_F(NnTest, PoolingWithEveryOption) {
  const int c = 6, h = 12, w = 9;
  const auto x = random_chw(c * h * w, 31);
  for (const bool is_max : {true, false})
    for (const bool ceil : {false, true})
      for (const bool include_pad : {false, true}) {
        nn::PoolShape p;
        p.max = is_max, p.ceil_mode = ceil, p.count_include_pad = include_pad;
        p.kh = 3, p.kw = 2, p.stride_y = 2, p.stride_x = 3, p.dilation_y = 2, p.dilation_x = 1;
        p.pad_y = 1, p.pad_y_end = 2, p.pad_x = 0, p.pad_x_end = 1;
        const int oh = p.out_h(h), ow = p.out_w(w);
        nn::Tensor xt = nn::make_tensor(ctx(), c, h, w, "x"), yt = nn::make_tensor(ctx(), c, oh, ow, "y"),
                   it = nn::make_tensor(ctx(), c, oh, ow, "i");
        const auto px = nn::pack_c4(x, c, h, w);
        sched().upload(xt.buffer, px.data(), px.size() * 4);
        vk::Recorder r = sched().record();
        if (is_max) nn::max_pool2d_indices(ctx(), r, p, xt, yt, it);
        else nn::pool2d(ctx(), r, p, xt, yt);
        sched().run(r);
        const auto got = nn::unpack_c4(sched().download<float>(yt.buffer, yt.texels() * 4), c, oh, ow);
        const auto idx = nn::unpack_c4(sched().download<float>(it.buffer, it.texels() * 4), c, oh, ow);
        for (int ch = 0; ch < c; ++ch)
          for (int oy = 0; oy < oh; ++oy)
            for (int ox = 0; ox < ow; ++ox) {
              double acc = is_max ? -1e30 : 0.0;
              int n = 0, padded = 0, arg = -1;
              for (int ky = 0; ky < p.kh; ++ky)
                for (int kx = 0; kx < p.kw; ++kx) {
                  const int iy = oy * p.stride_y - p.pad_y + ky * p.dilation_y, ix = ox * p.stride_x - p.pad_x + kx * p.dilation_x;
                  if (iy >= -p.pad_y && ix >= -p.pad_x && iy < h + p.pad_y_end && ix < w + p.pad_x_end) ++padded;
                  if (iy < 0 || ix < 0 || iy >= h || ix >= w) continue;
                  const double v = x[(size_t(ch) * h + iy) * w + ix];
                  if (is_max && v > acc) acc = v, arg = iy * w + ix;
                  if (!is_max) acc += v;
                  ++n;
                }
              if (!is_max) acc /= std::max(1, include_pad ? padded : n);
              const size_t o = (size_t(ch) * oh + oy) * ow + ox;
              ASSERT_NEAR(got[o], acc, 1e-5) << (is_max ? "max" : "avg") << " ceil " << ceil << " include_pad " << include_pad;
              if (is_max) {
                ASSERT_EQ(int(idx[o]), arg) << "argmax index at " << o;
              }
            }
      }
  // ceil mode: 12 rows + 3 of padding, span 5, stride 2 -> ceil(10 / 2) + 1 = 6 (floor: 6 too);
  // 9 + 1 columns, span 2, stride 3 -> floor 3, ceil 4 (the 4th window starts at column 9 = in the padding: dropped).
  nn::PoolShape q;
  q.kh = 3, q.kw = 2, q.stride_y = 2, q.stride_x = 3, q.dilation_y = 2, q.pad_y = 1, q.pad_y_end = 2, q.pad_x_end = 1;
  EXPECT_EQ(q.out_w(w), 3);
  q.ceil_mode = true;
  EXPECT_EQ(q.out_w(w), 3);
  EXPECT_EQ(q.out_h(h), 6);
}

// Resize's cubic and tf_crop_and_resize paths, and argmax's last-of-ties, against double
// references on odd sizes (7 channels: a padded quad).
TEST_F(NnTest, CubicCropResizeAndArgmaxTies) {
  const int c = 7, h = 13, w = 11, oh = 9, ow = 17;
  const auto x = random_chw(c * h * w, 51);
  const auto at = [&](int ch, int y, int xx) {
    return double(x[(size_t(ch) * h + std::clamp(y, 0, h - 1)) * w + std::clamp(xx, 0, w - 1)]);
  };
  // Keys weights of taps floor(s) - 1 .. floor(s) + 2; outside taps dropped if asked.
  const auto weights = [](double s, int n, double A, bool exclude) {
    const double t = s - std::floor(s);
    const auto k = [A](double d) {  // the cubic kernel at distance d
      d = std::abs(d);
      return d <= 1 ? ((A + 2) * d - (A + 3)) * d * d + 1 : d < 2 ? ((A * d - 5 * A) * d + 8 * A) * d - 4 * A : 0.0;
    };
    std::array<double, 4> wt{k(t + 1), k(t), k(1 - t), k(2 - t)};
    if (exclude) {
      const int i0 = int(std::floor(s)) - 1;
      double sum = 0;
      for (int j = 0; j < 4; ++j) sum += (i0 + j < 0 || i0 + j >= n) ? (wt[size_t(j)] = 0) : wt[size_t(j)];
      for (auto& v : wt) v /= sum;
    }
    return wt;
  };
  for (const bool exclude : {false, true}) {
    nn::ResizeSpec spec;
    spec.cubic = true, spec.cubic_a = exclude ? -0.5f : -0.75f, spec.exclude_outside = exclude;
    const auto got = run_op(*this, ctx(), sched(), x, c, h, w, oh, ow,
                            [&](vk::Recorder& r, const nn::Tensor& a, const nn::Tensor& y) { nn::resize(ctx(), r, spec, a, y); });
    for (int ch = 0; ch < c; ++ch)
      for (int oy = 0; oy < oh; ++oy)
        for (int ox = 0; ox < ow; ++ox) {
          const double sy = (oy + 0.5) * h / oh - 0.5, sx = (ox + 0.5) * w / ow - 0.5;  // half_pixel
          const auto wy = weights(sy, h, spec.cubic_a, exclude), wx = weights(sx, w, spec.cubic_a, exclude);
          double want = 0;
          for (int i = 0; i < 4; ++i)
            for (int j = 0; j < 4; ++j)
              want += wy[size_t(i)] * wx[size_t(j)] * at(ch, int(std::floor(sy)) - 1 + i, int(std::floor(sx)) - 1 + j);
          ASSERT_NEAR(got[(size_t(ch) * oh + oy) * ow + ox], want, 1e-4) << "cubic exclude " << exclude << " at " << oy << "," << ox;
        }
  }
  {  // tf_crop_and_resize: a region reaching past the image, bilinear, extrapolation -7
    nn::ResizeSpec spec;
    spec.coord = nn::ResizeSpec::Coord::TfCropAndResize;
    // (Region ends chosen so that no sample lands exactly on the image border.)
    spec.roi_y0 = 0.21f, spec.roi_x0 = -0.13f, spec.roi_y1 = 0.87f, spec.roi_x1 = 0.71f, spec.extrapolation = -7.0f;
    const double ry0 = spec.roi_y0, rx0 = spec.roi_x0, ry1 = spec.roi_y1, rx1 = spec.roi_x1;
    const auto got = run_op(*this, ctx(), sched(), x, c, h, w, oh, ow,
                            [&](vk::Recorder& r, const nn::Tensor& a, const nn::Tensor& y) { nn::resize(ctx(), r, spec, a, y); });
    int outside = 0;
    for (int ch = 0; ch < c; ++ch)
      for (int oy = 0; oy < oh; ++oy)
        for (int ox = 0; ox < ow; ++ox) {
          const double sy = ry0 * (h - 1) + oy * (ry1 - ry0) * (h - 1) / (oh - 1);
          const double sx = rx0 * (w - 1) + ox * (rx1 - rx0) * (w - 1) / (ow - 1);
          double want = -7.0;
          if (sy >= 0 && sx >= 0 && sy <= h - 1 && sx <= w - 1) {
            const int y0 = int(std::floor(sy)), x0 = int(std::floor(sx));
            const double fy = sy - y0, fx = sx - x0;
            want = (1 - fy) * ((1 - fx) * at(ch, y0, x0) + fx * at(ch, y0, x0 + 1)) + fy * ((1 - fx) * at(ch, y0 + 1, x0) + fx * at(ch, y0 + 1, x0 + 1));
          } else {
            ++outside;
          }
          ASSERT_NEAR(got[(size_t(ch) * oh + oy) * ow + ox], want, 1e-4) << "tf_crop_and_resize at " << oy << "," << ox;
        }
    EXPECT_GT(outside, 0) << "the region should reach past the image";
  }
  {  // argmax with ties: values quantised to 3 levels, so most pixels tie
    std::vector<float> q(x.size());
    for (size_t i = 0; i < x.size(); ++i) q[i] = std::round(x[i] * 1.5f);
    nn::Tensor xt = nn::make_tensor(ctx(), c, h, w, "q"), am = nn::make_tensor(ctx(), 1, h, w, "argmax");
    const auto packed = nn::pack_c4(q, c, h, w);
    sched().upload(xt.buffer, packed.data(), packed.size() * 4);
    for (const bool last : {false, true}) {
      vk::Recorder r = sched().record();
      nn::argmax_channels(ctx(), r, xt, am, last);
      sched().run(r);
      const auto idx = nn::unpack_c4(sched().download<float>(am.buffer, am.texels() * 4), 1, h, w);
      for (int i = 0; i < h * w; ++i) {
        int best = 0;
        for (int ch = 1; ch < c; ++ch) {
          const float v = q[size_t(ch) * h * w + i], m = q[size_t(best) * h * w + i];
          if (v > m || (last && v == m)) best = ch;
        }
        ASSERT_EQ(int(idx[size_t(i)]), best) << (last ? "last" : "first") << " of ties at " << i;
      }
    }
  }
}

// Broadcasting element-wise ops and uint8 wrap-around, against the host.
TEST_F(NnTest, EltwiseBroadcastingAndIntegerWrap) {
  const std::vector<int64_t> ad{2, 3, 4}, bd{3, 1};
  const auto a = random_chw(24, 41), b = random_chw(3, 42);
  nn::Tensor at = nn::make_tensor(ctx(), 1, 1, 24, "a"), bt = nn::make_tensor(ctx(), 1, 1, 3, "b"), yt = nn::make_tensor(ctx(), 1, 1, 24, "y");
  const auto pa = nn::pack_c4(a, 1, 1, 24), pb = nn::pack_c4(b, 1, 1, 3);
  sched().upload(at.buffer, pa.data(), pa.size() * 4);
  sched().upload(bt.buffer, pb.data(), pb.size() * 4);
  EXPECT_EQ(nn::broadcast_dims(ad, bd), ad);
  EXPECT_THROW(nn::broadcast_dims({2, 3}, {4}), vk::Error);
  for (const auto op : {nn::Eltwise::Add, nn::Eltwise::Sub, nn::Eltwise::Mul}) {
    vk::Recorder r = sched().record();
    nn::eltwise_broadcast(ctx(), r, op, at, ad, bt, bd, yt);
    sched().run(r);
    const auto got = nn::unpack_c4(sched().download<float>(yt.buffer, yt.texels() * 4), 1, 1, 24);
    for (int i = 0; i < 24; ++i) {
      const float bb = b[size_t((i / 4) % 3)];  // b (3 x 1) broadcast over the 2 x . x 4 of a
      const float want = op == nn::Eltwise::Add ? a[size_t(i)] + bb : op == nn::Eltwise::Sub ? a[size_t(i)] - bb : a[size_t(i)] * bb;
      ASSERT_NEAR(got[size_t(i)], want, 1e-6) << i;
    }
  }
  // uint8: 200 + 100 = 44, 3 - 5 = 254, 200 * 100 = 32 (mod 256).
  const std::vector<float> u{200, 3, 20}, v{100, 5, 30};
  nn::Tensor ut = nn::make_tensor(ctx(), 1, 1, 3, "u"), vt = nn::make_tensor(ctx(), 1, 1, 3, "v"), ot = nn::make_tensor(ctx(), 1, 1, 3, "o");
  const auto pu = nn::pack_c4(u, 1, 1, 3), pv = nn::pack_c4(v, 1, 1, 3);
  sched().upload(ut.buffer, pu.data(), pu.size() * 4);
  sched().upload(vt.buffer, pv.data(), pv.size() * 4);
  const float want[3][3] = {{44, 8, 50}, {100, 254, 246}, {32, 15, 88}};  // add, sub, mul per element
  int k = 0;
  for (const auto op : {nn::Eltwise::Add, nn::Eltwise::Sub, nn::Eltwise::Mul}) {
    vk::Recorder r = sched().record();
    nn::eltwise_broadcast(ctx(), r, op, ut, {3}, vt, {3}, ot, 256.0f);
    sched().run(r);
    const auto got = nn::unpack_c4(sched().download<float>(ot.buffer, ot.texels() * 4), 1, 1, 3);
    for (int i = 0; i < 3; ++i) EXPECT_EQ(got[size_t(i)], want[k][i]) << "op " << k << " element " << i;
    ++k;
  }
}

TEST_F(NnTest, StandaloneActivations) {
  const int c = 7, h = 5, w = 6;
  std::vector<float> x(size_t(c) * h * w);
  std::mt19937 rng(4);
  std::uniform_real_distribution<float> u(-6, 6);
  for (auto& e : x) e = u(rng);
  const auto relu = run_op(*this, ctx(), sched(), x, c, h, w, h, w, [&](vk::Recorder& r, const nn::Tensor& a, const nn::Tensor& y) {
    nn::unary(ctx(), r, nn::Unary::ReLU, a, y);
  });
  const auto sig = run_op(*this, ctx(), sched(), x, c, h, w, h, w, [&](vk::Recorder& r, const nn::Tensor& a, const nn::Tensor& y) {
    nn::unary(ctx(), r, nn::Unary::Sigmoid, a, y);
  });
  for (size_t i = 0; i < x.size(); ++i) {
    ASSERT_EQ(relu[i], std::max(0.0f, x[i]));
    ASSERT_NEAR(sig[i], 1.0 / (1.0 + std::exp(-double(x[i]))), 1e-6);
  }
}

}  // namespace
}  // namespace osop::test
