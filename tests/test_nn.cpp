// Network operators against double-precision CPU references on odd shapes.
#include <random>

#include "nn/conv2d.hpp"
#include "vk/error.hpp"
#include "vk/recorder.hpp"
#include "vk_fixture.hpp"

namespace osop::test {
namespace {

class NnTest : public VkTest {};

std::vector<double> conv_ref(const std::vector<float>& x, int c, int h, int w, const nn::ConvShape& s,
                             const std::vector<float>& wt, const std::vector<float>& b) {
  const int oh = s.out_h(h), ow = s.out_w(w);
  std::vector<double> y(size_t(s.out_c) * oh * ow);
  for (int co = 0; co < s.out_c; ++co)
    for (int oy = 0; oy < oh; ++oy)
      for (int ox = 0; ox < ow; ++ox) {
        double acc = b.empty() ? 0.0 : b[co];
        for (int ci = 0; ci < c; ++ci)
          for (int ky = 0; ky < s.kh; ++ky)
            for (int kx = 0; kx < s.kw; ++kx) {
              const int iy = oy * s.stride_y + ky * s.dilation_y - s.pad_y, ix = ox * s.stride_x + kx * s.dilation_x - s.pad_x;
              if (iy < 0 || ix < 0 || iy >= h || ix >= w) continue;
              acc += double(wt[((size_t(co) * c + ci) * s.kh + ky) * s.kw + kx]) * x[(size_t(ci) * h + iy) * w + ix];
            }
        y[(size_t(co) * oh + oy) * ow + ox] = s.relu ? std::max(0.0, acc) : acc;
      }
  return y;
}

struct Case {
  int c, h, w;
  nn::ConvShape s;
};

TEST_F(NnTest, Conv2dMatchesDoubleReference) {
  auto shape = [](int ic, int oc, int kh, int kw, int st, int pad, int dil, bool relu) {
    nn::ConvShape s;
    s.in_c = ic, s.out_c = oc, s.kh = kh, s.kw = kw, s.stride_y = s.stride_x = st, s.pad_y = s.pad_x = pad;
    s.dilation_y = s.dilation_x = dil, s.relu = relu;
    return s;
  };
  const std::vector<Case> cases = {{3, 17, 13, shape(3, 5, 3, 3, 1, 1, 1, false)},
                                   {8, 9, 11, shape(8, 16, 1, 1, 1, 0, 1, true)},
                                   {7, 31, 29, shape(7, 9, 3, 3, 2, 1, 1, true)},
                                   {5, 20, 23, shape(5, 6, 3, 3, 1, 2, 2, false)},
                                   {6, 12, 10, shape(6, 21, 5, 3, 1, 0, 1, false)},
                                   {1, 1, 1, shape(1, 1, 1, 1, 1, 0, 1, false)}};
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-1, 1);
  for (const auto& cs : cases) {
    std::vector<float> x(size_t(cs.c) * cs.h * cs.w), wt(size_t(cs.s.out_c) * cs.c * cs.s.kh * cs.s.kw), b(cs.s.out_c);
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
    const auto want = conv_ref(x, cs.c, cs.h, cs.w, cs.s, wt, b);
    double max_abs = 0, scale = 0;
    for (size_t i = 0; i < want.size(); ++i) max_abs = std::max(max_abs, std::abs(got[i] - want[i])), scale = std::max(scale, std::abs(want[i]));
    EXPECT_LE(max_abs / std::max(scale, 1e-12), 1e-4) << cs.c << "->" << cs.s.out_c << " k" << cs.s.kh << "x" << cs.s.kw
                                                     << " s" << cs.s.stride_y << " p" << cs.s.pad_y << " d" << cs.s.dilation_y;
  }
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

}  // namespace
}  // namespace osop::test
