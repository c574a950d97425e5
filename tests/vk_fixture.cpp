#include "vk_fixture.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace osop::test {

vk::Context& context() {
  static vk::Context ctx;  // created on first use, destroyed at exit
  return ctx;
}

void VkTest::SetUp() {
  messages_before_ = ctx().validation_messages();
  sched_ = std::make_unique<vk::Scheduler>(ctx());
}

void VkTest::TearDown() {
  sched_.reset();  // waits for the device, so late messages land in this test
  const uint64_t n = ctx().validation_messages() - messages_before_;
  EXPECT_EQ(n, 0u) << "validation messages caused by this test; last: "
                   << ctx().last_validation_message();
}

MatF random_matrix(int rows, int cols, uint32_t seed, float lo, float hi) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(lo, hi);
  MatF m(rows, cols);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = u(rng);
  return m;
}

ErrorStats compare(const MatF& got, const MatD& want) {
  ErrorStats e;
  const MatD diff = (got.cast<double>() - want).cwiseAbs();
  e.max_abs = diff.size() ? diff.maxCoeff() : 0;
  e.mean_abs = diff.size() ? diff.mean() : 0;
  const double scale = want.size() ? want.cwiseAbs().maxCoeff() : 0;
  e.max_rel = scale > 0 ? e.max_abs / scale : e.max_abs;
  return e;
}

vk::Buffer upload(vk::Context& ctx, vk::Scheduler& s, const MatF& m, uint32_t ld,
                  size_t extra_bytes) {
  if (!ld) ld = static_cast<uint32_t>(m.cols());
  // Padding holds NaN: a kernel that lets padding reach a result fails the comparison.
  std::vector<float> host(size_t(m.rows()) * ld, std::numeric_limits<float>::quiet_NaN());
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) host[size_t(r) * ld + c] = m(r, c);
  vk::Buffer b(ctx, std::max<size_t>(16, host.size() * 4 + extra_bytes), vk::MemoryUsage::Device,
               "test input");
  s.upload(b, host.data(), host.size() * 4);
  return b;
}

MatF download(vk::Scheduler& s, const vk::Buffer& b, int rows, int cols, uint32_t ld) {
  if (!ld) ld = static_cast<uint32_t>(cols);
  std::vector<float> host(size_t(rows) * ld);
  s.download(b, host.data(), host.size() * 4);
  MatF m(rows, cols);
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < cols; ++c) m(r, c) = host[size_t(r) * ld + c];
  return m;
}

std::vector<double> conv_reference(const std::vector<float>& x, int c, int h, int w, const nn::ConvShape& s,
                                   const std::vector<float>& wt, const std::vector<float>& b) {
  const int oh = s.out_h(h), ow = s.out_w(w);
  const nn::ConvShape::Pads p = s.pads(h, w);
  const int gin = c / s.groups, gout = s.out_c / s.groups;
  std::vector<double> y(size_t(s.out_c) * oh * ow);
  using A = nn::ConvShape::Activation;
  for (int co = 0; co < s.out_c; ++co)
    for (int oy = 0; oy < oh; ++oy)
      for (int ox = 0; ox < ow; ++ox) {
        double acc = b.empty() ? 0.0 : b[size_t(co)];
        for (int ci = (co / gout) * gin; ci < (co / gout + 1) * gin; ++ci)
          for (int ky = 0; ky < s.kh; ++ky)
            for (int kx = 0; kx < s.kw; ++kx) {
              const int iy = oy * s.stride_y + ky * s.dilation_y - p.top, ix = ox * s.stride_x + kx * s.dilation_x - p.left;
              if (iy < 0 || ix < 0 || iy >= h || ix >= w) continue;
              acc += double(wt[((size_t(co) * gin + ci % gin) * s.kh + ky) * s.kw + kx]) * x[(size_t(ci) * h + iy) * w + ix];
            }
        if (s.activation == A::ReLU) acc = std::max(0.0, acc);
        if (s.activation == A::ReLU6) acc = std::clamp(acc, 0.0, 6.0);
        if (s.activation == A::Sigmoid) acc = 1.0 / (1.0 + std::exp(-acc));
        y[(size_t(co) * oh + oy) * ow + ox] = acc;
      }
  return y;
}

}  // namespace osop::test
