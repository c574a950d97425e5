// Runs with OSOP_MAX_BUFFER_RANGE=1 MiB (set below, before the context exists): every kernel must split operands
// that exceed one binding, and still match the double reference.
#include <cstdlib>

#include "kernels/correlation.hpp"
#include "shaders/corr/pearson_params.h"
#include "kernels/gemm.hpp"
#include "kernels/pearson.hpp"
#include "vk/error.hpp"
#include "vk/kernel.hpp"
#include "vk/recorder.hpp"
#include "vk_fixture.hpp"
#include "vk/shader_table.hpp"

namespace osop::test {
namespace {

// Cap every binding at 1 MiB before the shared context is created.
const bool kCapped = [] { return setenv("OSOP_MAX_BUFFER_RANGE", "1048576", 1) == 0; }();

class SplitTest : public VkTest {
 protected:
  void SetUp() override {
    VkTest::SetUp();
    ASSERT_TRUE(kCapped);
    ASSERT_EQ(ctx().caps().max_storage_buffer_range, 1u << 20);
  }
};

TEST_F(SplitTest, GemmSplitsEveryOperand) {
  for (const bool nt : {true, false}) {
    const int M = 301, N = 1203, K = 519;  // A 0.6 MiB, B 2.4 MiB, C 1.4 MiB
    const MatF A = random_matrix(M, K, 71), B = nt ? random_matrix(N, K, 72) : random_matrix(K, N, 72);
    const uint32_t lda = padded_ld(K), ldb = padded_ld(nt ? K : N);
    vk::Buffer a = upload(ctx(), sched(), A, lda), b = upload(ctx(), sched(), B, ldb);
    vk::Buffer c(ctx(), size_t(M) * N * 4, vk::MemoryUsage::Device, "C");
    vk::Recorder rec = sched().record();
    gemm(ctx(), rec, matrix(a, M, K, lda), nt ? matrix(b, N, K, ldb) : matrix(b, K, N, ldb),
         matrix(c, M, N), nt);
    EXPECT_GE(rec.dispatch_count(), 4u);
    sched().run(rec);
    const MatD a64 = A.cast<double>(), b64 = B.cast<double>();
    const MatD want = nt ? MatD(a64 * b64.transpose()) : MatD(a64 * b64);
    const ErrorStats e = compare(download(sched(), c, M, N), want);
    EXPECT_LE(e.max_rel, 1e-4) << (nt ? "NT" : "NN");
  }
}

TEST_F(SplitTest, PearsonAndCorrelationSplit) {
  const int M = 500, N = 3000, D = 131;  // templates 1.5 MiB, result 5.7 MiB
  const MatF f = random_matrix(M, D, 81), t = random_matrix(N, D, 82);
  vk::Buffer fb = upload(ctx(), sched(), f), tb = upload(ctx(), sched(), t);
  vk::Buffer out(ctx(), size_t(M) * N * 4, vk::MemoryUsage::Device, "corr");
  Correlator corr(ctx());
  vk::Recorder rec = sched().record();
  corr.set_templates(rec, matrix(tb, N, D));
  corr.correlate(rec, matrix(fb, M, D), matrix(out, M, N));
  sched().run(rec);
  auto norm = [](const MatF& x) {
    MatD y = x.cast<double>();
    for (int r = 0; r < y.rows(); ++r) {
      y.row(r).array() -= y.row(r).mean();
      y.row(r) /= y.row(r).norm();
    }
    return y;
  };
  const ErrorStats e = compare(download(sched(), out, M, N), norm(f) * norm(t).transpose());
  EXPECT_LE(e.max_rel, 1e-4);
}

TEST_F(SplitTest, OversizedBindingIsRejected) {
  vk::Kernel& k = ctx().kernels().get(vk::shaders::pearson_norm_f32, {{0, 64}});
  vk::Buffer a(ctx(), 2 << 20, vk::MemoryUsage::Device, "a"), b(ctx(), 2 << 20, vk::MemoryUsage::Device, "b");
  vk::Recorder rec = sched().record();
  shader::PearsonParams p{1 << 12, 128, 128, 128, 0, 0};
  try {
    rec.dispatch(k, {a.span(), b.span()}, p, {1 << 12});
    FAIL() << "a 2 MiB binding passed a 1 MiB limit";
  } catch (const vk::Error& e) {
    EXPECT_NE(std::string(e.what()).find("maxStorageBufferRange"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace osop::test
