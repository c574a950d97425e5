// Pearson normalisation and correlation against double references, including constant
// rows (defined result: zeros, never NaN) and a result larger than maxStorageBufferRange.
#include <cmath>

#include "kernels/correlation.hpp"
#include "kernels/gemm.hpp"
#include "kernels/pearson.hpp"
#include "kernels/stage1_correlation.hpp"
#include "kernels/attention.hpp"
#include "vk/error.hpp"
#include "vk/recorder.hpp"
#include "vk_fixture.hpp"

namespace osop::test {
namespace {

class CorrelationTest : public VkTest {};

// Row-wise Pearson normalisation in double; constant rows become zeros.
MatD pearson_ref(const MatF& x) {
  MatD y = x.cast<double>();
  for (int r = 0; r < y.rows(); ++r) {
    y.row(r).array() -= y.row(r).mean();
    const double n = y.row(r).norm();
    y.row(r) *= n > 0 ? 1.0 / n : 0.0;
  }
  return y;
}

TEST_F(CorrelationTest, PearsonNormalisesOddShapesAndZeroesPadding) {
  for (const auto& [rows, dim] : {std::pair{1, 1}, std::pair{7, 3}, std::pair{131, 67}, std::pair{65, 256}}) {
    MatF x = random_matrix(rows, dim, 31, -3.f, 5.f);
    vk::Buffer in = upload(ctx(), sched(), x);
    const uint32_t ld = padded_ld(dim) + 4;
    vk::Buffer out = upload(ctx(), sched(), MatF::Constant(rows, ld, 7.0f));  // garbage to overwrite
    vk::Recorder rec = sched().record();
    pearson_normalize(ctx(), rec, matrix(in, rows, dim), matrix(out, rows, dim, ld));
    sched().run(rec);
    const MatF full = download(sched(), out, rows, ld);
    if (dim > 1) {
      const ErrorStats e = compare(full.leftCols(dim), pearson_ref(x));
      EXPECT_LE(e.max_rel, 1e-4) << rows << "x" << dim;
    }
    EXPECT_EQ(full.rightCols(ld - dim).cwiseAbs().maxCoeff(), 0.0f) << "padding not zeroed";
    if (dim == 1) {
      EXPECT_EQ(full.leftCols(1).cwiseAbs().maxCoeff(), 0.0f) << "a 1-vector is constant";
    }
  }
}

TEST_F(CorrelationTest, ConstantRowsBecomeZeroNeverNaN) {
  MatF x = random_matrix(6, 33, 41);
  x.row(1).setConstant(3.7f);      // constant
  x.row(3).setZero();              // all zeros
  x.row(4).setConstant(-1e6f);     // large constant: fp32 mean leaves a residual
  vk::Buffer in = upload(ctx(), sched(), x);
  vk::Buffer out(ctx(), 6 * 36 * 4, vk::MemoryUsage::Device, "out");
  vk::Recorder rec = sched().record();
  pearson_normalize(ctx(), rec, matrix(in, 6, 33), matrix(out, 6, 33, 36));
  sched().run(rec);
  const MatF y = download(sched(), out, 6, 33, 36);
  EXPECT_TRUE(y.allFinite());
  for (int r : {1, 3, 4}) EXPECT_EQ(y.row(r).cwiseAbs().maxCoeff(), 0.0f) << "row " << r;
  for (int r : {0, 2, 5}) EXPECT_NEAR(y.row(r).norm(), 1.0f, 1e-5f) << "row " << r;
}

TEST_F(CorrelationTest, CorrelatorMatchesDoubleReference) {
  for (const DType dt : {DType::F32, DType::F16}) {
    if (dt == DType::F16 && !ctx().caps().storage_buffer_16bit) continue;
    const int M = 123, N = 1001, D = 67;
    const MatF f = random_matrix(M, D, 51), t = random_matrix(N, D, 52, 0.f, 2.f);
    vk::Buffer fb = upload(ctx(), sched(), f), tb = upload(ctx(), sched(), t);
    vk::Buffer out(ctx(), size_t(M) * N * 4, vk::MemoryUsage::Device, "corr");
    Correlator corr(ctx(), dt);
    vk::Recorder rec = sched().record();
    corr.set_templates(rec, matrix(tb, N, D));
    corr.correlate(rec, matrix(fb, M, D), matrix(out, M, N));
    sched().run(rec);
    const MatD want = pearson_ref(f) * pearson_ref(t).transpose();
    const MatF got = download(sched(), out, M, N);
    const ErrorStats e = compare(got, want);
    EXPECT_LE(e.max_rel, dt == DType::F32 ? 1e-4 : 1e-2) << dtype_name(dt);
    EXPECT_LE(got.cwiseAbs().maxCoeff(), 1.0f + 1e-3f) << "a correlation is within [-1, 1]";
  }
}

TEST_F(CorrelationTest, FeatureLengthMismatchIsAnError) {
  vk::Buffer a(ctx(), 1 << 16, vk::MemoryUsage::Device, "a");
  Correlator corr(ctx());
  vk::Recorder rec = sched().record();
  EXPECT_THROW(corr.correlate(rec, matrix(a, 4, 8), matrix(a, 4, 4)), vk::Error);  // no templates
  corr.set_templates(rec, matrix(a, 10, 16));
  try {
    corr.correlate(rec, matrix(a, 4, 8), matrix(a, 4, 10));
    FAIL() << "no exception";
  } catch (const vk::Error& e) {
    EXPECT_NE(std::string(e.what()).find("4x8"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("10x16"), std::string::npos) << e.what();
  }
}

// A correlation result of 136 MB: more than one binding (maxStorageBufferRange is 128 MiB
// on lavapipe), so the GEMM must write it in row blocks.
TEST_F(CorrelationTest, ResultLargerThanOneBinding) {
  const int M = 1100, N = 31000, D = 20;
  const uint64_t bytes = uint64_t(M) * N * 4;
  ASSERT_GT(bytes, ctx().caps().max_storage_buffer_range) << "shape no longer exceeds one binding";
  const MatF f = random_matrix(M, D, 61), t = random_matrix(N, D, 62);
  vk::Buffer fb = upload(ctx(), sched(), f), tb = upload(ctx(), sched(), t);
  vk::Buffer out(ctx(), bytes, vk::MemoryUsage::Device, "big corr");
  Correlator corr(ctx());
  vk::Recorder rec = sched().record();
  corr.set_templates(rec, matrix(tb, N, D));
  corr.correlate(rec, matrix(fb, M, D), matrix(out, M, N));
  EXPECT_GE(rec.dispatch_count(), 4u) << "expected the GEMM to be split into row blocks";
  sched().run(rec);
  const MatD want = pearson_ref(f) * pearson_ref(t).transpose();
  const ErrorStats e = compare(download(sched(), out, M, N), want);
  EXPECT_LE(e.max_rel, 1e-4) << "max abs " << e.max_abs;
}

// Stage 1's collapsed path (f̂ (W Ô)ᵀ and f̂ · Σ ô) equals the explicit 1x1 convolution
// over the full pixels x N correlation tensor, and both equal a double reference.
TEST_F(CorrelationTest, Stage1CollapsedEqualsExplicit) {
  const int P = 517, N = 3001, D = 67, L = 29;
  const MatF f = random_matrix(P, D, 91), t = random_matrix(N, D, 92), w = random_matrix(L, N, 93, -0.05f, 0.05f);
  vk::Buffer fb = upload(ctx(), sched(), f), tb = upload(ctx(), sched(), t), wb = upload(ctx(), sched(), w);
  Stage1Correlation s1(ctx(), sched(), matrix(tb, N, D), matrix(wb, L, N));
  vk::Buffer c1(ctx(), size_t(P) * L * 4, vk::MemoryUsage::Device, "c collapsed"),
      c2(ctx(), size_t(P) * L * 4, vk::MemoryUsage::Device, "c explicit"),
      a1(ctx(), size_t(P) * 4, vk::MemoryUsage::Device, "a collapsed"), a2(ctx(), size_t(P) * 4, vk::MemoryUsage::Device, "a explicit");
  vk::Recorder rec = sched().record();
  s1.collapsed(rec, matrix(fb, P, D), matrix(c1, P, L), matrix(a1, P, 1));
  s1.explicit_path(rec, matrix(fb, P, D), matrix(c2, P, L), matrix(a2, P, 1));
  sched().run(rec);
  const MatD C = pearson_ref(f) * pearson_ref(t).transpose();  // P x N
  const MatD want_c = C * w.cast<double>().transpose();
  const MatD want_a = C.rowwise().sum();
  const MatF got_c1 = download(sched(), c1, P, L), got_c2 = download(sched(), c2, P, L);
  EXPECT_LE(compare(got_c1, got_c2.cast<double>()).max_rel, 1e-4) << "collapsed vs explicit";
  EXPECT_LE(compare(got_c1, want_c).max_rel, 1e-4);
  EXPECT_LE(compare(got_c2, want_c).max_rel, 1e-4);
  const MatF got_a1 = download(sched(), a1, P, 1), got_a2 = download(sched(), a2, P, 1);
  EXPECT_LE(compare(got_a1, got_a2.cast<double>()).max_rel, 1e-4) << "attention: collapsed vs explicit";
  EXPECT_LE(compare(got_a1, want_a).max_rel, 1e-4);
}

// Eq. 2-4 against a CPU reference: clamp, condition, zero below the mean, scale, attend.
TEST_F(CorrelationTest, PixelAttentionAndAttendedFeatures) {
  const int P = 1237, D = 19;
  const MatF raw = random_matrix(P, 1, 101, -50, 200), last = random_matrix(P, 1, 102, 0, 1);
  const MatF f = random_matrix(P, D, 103);
  vk::Buffer rb = upload(ctx(), sched(), raw), lb = upload(ctx(), sched(), last), fb = upload(ctx(), sched(), f);
  vk::Buffer a0(ctx(), P * 4, vk::MemoryUsage::Device, "a last-level"), a1(ctx(), P * 4, vk::MemoryUsage::Device, "a conditioned");
  vk::Recorder rec = sched().record();
  pixel_attention(ctx(), rec, rb, nullptr, a0, P);
  pixel_attention(ctx(), rec, rb, &lb, a1, P);
  attend_features(ctx(), rec, a1, matrix(fb, P, D));
  sched().run(rec);
  auto ref = [&](bool cond) {
    std::vector<double> a(P);
    double mean = 0, mx = 0;
    for (int i = 0; i < P; ++i) a[i] = std::max(0.0, double(raw(i, 0))) * (cond ? last(i, 0) : 1.0), mean += a[i];
    mean /= P;
    for (auto& v : a) v = v > mean ? v : 0.0, mx = std::max(mx, v);
    for (auto& v : a) v = mx > 0 ? v / mx : 0.0;
    return a;
  };
  for (const bool cond : {false, true}) {
    const MatF got = download(sched(), cond ? a1 : a0, P, 1);
    const auto want = ref(cond);
    int zeros = 0;
    for (int i = 0; i < P; ++i) {
      ASSERT_NEAR(got(i, 0), want[i], 1e-5) << (cond ? "conditioned" : "last level") << " pixel " << i;
      zeros += want[i] == 0;
    }
    EXPECT_GT(zeros, P / 4) << "the mean threshold should zero a good share";
    EXPECT_NEAR(*std::max_element(want.begin(), want.end()), 1.0, 1e-12);
  }
  const auto a = ref(true);
  const MatF attended = download(sched(), fb, P, D);
  for (int i = 0; i < P; ++i)
    for (int c = 0; c < D; ++c) ASSERT_NEAR(attended(i, c), (2 * a[i] - 1) * f(i, c), 1e-5);
}

}  // namespace
}  // namespace osop::test
