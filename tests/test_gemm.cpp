// GEMM against a double-precision Eigen reference on odd shapes (none a multiple of the
// workgroup or register tile), both layouts, alpha/beta, fp16 storage, and shape errors.
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <vector>

#include <Eigen/Core>

#include "kernels/gemm.hpp"
#include "pipeline/tile_tuning.hpp"
#include "vk/tile_store.hpp"
#include "vk/pipeline_cache.hpp"
#include "kernels/matrix.hpp"
#include "vk/error.hpp"
#include "vk/recorder.hpp"
#include "vk_fixture.hpp"

namespace osop::test {
namespace {

struct Shape {
  int M, N, K;
};

class GemmTest : public VkTest, public ::testing::WithParamInterface<std::tuple<Shape, bool>> {};

MatD reference(const MatF& A, const MatF& B, bool nt, double alpha, double beta, const MatF& C0) {
  const MatD a = A.cast<double>(), b = B.cast<double>();
  MatD c = nt ? MatD(a * b.transpose()) : MatD(a * b);
  return alpha * c + beta * C0.cast<double>();
}

TEST_P(GemmTest, MatchesDoubleReference) {
  const auto [shape, nt] = GetParam();
  const auto [M, N, K] = shape;
  const MatF A = random_matrix(M, K, 11), B = nt ? random_matrix(N, K, 12) : random_matrix(K, N, 12);
  const MatF C0 = random_matrix(M, N, 13);
  const uint32_t lda = padded_ld(K), ldb = padded_ld(nt ? K : N), ldc = N + 3;  // odd ldc
  vk::Buffer a = upload(ctx(), sched(), A, lda), b = upload(ctx(), sched(), B, ldb);
  vk::Buffer c = upload(ctx(), sched(), C0, ldc);
  const MatrixView av = matrix(a, M, K, lda), bv = nt ? matrix(b, N, K, ldb) : matrix(b, K, N, ldb);
  const MatrixView cv = matrix(c, M, N, ldc);
  for (const auto& [alpha, beta] : {std::pair{1.0f, 0.0f}, std::pair{0.5f, -2.0f}}) {
    vk::Buffer cc = upload(ctx(), sched(), C0, ldc);
    vk::Recorder rec = sched().record();
    gemm(ctx(), rec, av, bv, matrix(cc, M, N, ldc), nt, alpha, beta);
    sched().run(rec);
    const ErrorStats e = compare(download(sched(), cc, M, N, ldc), reference(A, B, nt, alpha, beta, C0));
    EXPECT_LE(e.max_rel, 1e-4) << M << "x" << N << "x" << K << (nt ? " NT" : " NN") << " alpha "
                               << alpha << " beta " << beta << ": max abs " << e.max_abs;
  }
  (void)cv;
}

INSTANTIATE_TEST_SUITE_P(
    OddShapes, GemmTest,
    ::testing::Combine(::testing::Values(Shape{1, 1, 1}, Shape{3, 5, 7}, Shape{37, 53, 29},
                                         Shape{129, 67, 130}, Shape{200, 301, 257},
                                         Shape{65, 1030, 3}),
                       ::testing::Bool()),
    [](const auto& info) {
      const Shape s = std::get<0>(info.param);
      return std::to_string(s.M) + "x" + std::to_string(s.N) + "x" + std::to_string(s.K) +
             (std::get<1>(info.param) ? "_NT" : "_NN");
    });

// fp16 storage of A and B (RGBA16F texel views), fp32 accumulation: within 1e-2 of the
// double product of the fp32 inputs.
TEST_F(GemmTest, Fp16StorageWithinOnePercent) {
  for (const bool nt : {true, false}) {
    const int M = 45, N = 77, K = 91;
    const MatF A = random_matrix(M, K, 21), B = nt ? random_matrix(N, K, 22) : random_matrix(K, N, 22);
    auto to_half = [&](const MatF& m, uint32_t ld) {
      std::vector<Eigen::half> h(size_t(m.rows()) * ld, Eigen::half(0.0f));
      for (int r = 0; r < m.rows(); ++r)
        for (int c = 0; c < m.cols(); ++c) h[size_t(r) * ld + c] = Eigen::half(m(r, c));
      vk::Buffer buf(ctx(), h.size() * 2, vk::MemoryUsage::Device, "f16");
      sched().upload(buf, h.data(), h.size() * 2);
      return buf;
    };
    const uint32_t lda = padded_ld(K), ldb = padded_ld(nt ? K : N);
    vk::Buffer a = to_half(A, lda), b = to_half(B, ldb);
    vk::Buffer c(ctx(), size_t(M) * N * 4, vk::MemoryUsage::Device, "C");
    vk::Recorder rec = sched().record();
    gemm(ctx(), rec, matrix(a, M, K, lda, DType::F16),
         nt ? matrix(b, N, K, ldb, DType::F16) : matrix(b, K, N, ldb, DType::F16), matrix(c, M, N),
         nt);
    sched().run(rec);
    const ErrorStats e = compare(download(sched(), c, M, N), reference(A, B, nt, 1, 0, MatF::Zero(M, N)));
    EXPECT_LE(e.max_rel, 1e-2) << (nt ? "NT" : "NN");
    EXPECT_GT(e.max_abs, 0.0) << "fp16 rounding should be visible: was fp32 used?";
  }
}

// The per-device tile tune: every candidate must give the built-in tile's output bit for
// bit (a candidate that does not is rejected, gflops 0), the choice is saved in the cache
// folder, read back and handed to the kernels, and a damaged or foreign tile file is
// ignored, not trusted.
TEST_F(GemmTest, TuningKeepsTheResultsAndChecksItsFile) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("osop_tiles_" + std::to_string(getpid()));
  fs::remove_all(dir);
  setenv("OSOP_CACHE_DIR", dir.c_str(), 1);
  setenv("OSOP_TUNE", "1", 1);
  EXPECT_FALSE(read_tiles(ctx()).tuned) << "no tile file yet";

  const KernelTiles r = tune_tiles(ctx(), sched());
  ASSERT_EQ(r.timings.size(), kTunedKernels.size());
  for (size_t k = 0; k < r.timings.size(); ++k) {
    ASSERT_GE(r.timings[k].size(), 2u) << kTunedKernels[k] << ": more than one candidate";
    for (const TileTiming& t : r.timings[k]) EXPECT_GT(t.gflops, 0.0) << kTunedKernels[k] << " " << describe(t.tile) << " changed the result";
  }
  const KernelTiles back = read_tiles(ctx());
  ASSERT_TRUE(back.tuned);
  EXPECT_EQ(back.summary(), r.summary());
  EXPECT_EQ(describe(*vk::tuned_tile(ctx(), "gemm_nt")), describe(r.tiles[0])) << "the kernels see what was tuned";
  EXPECT_TRUE(fs::exists(back.path));

  {  // one flipped byte in the payload
    std::fstream f(back.path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekg(40);
    char c = 0;
    f.read(&c, 1);
    c ^= 0x20;
    f.seekp(40);
    f.write(&c, 1);
  }
  EXPECT_FALSE(read_tiles(ctx()).tuned) << "a corrupt tile file must be ignored";

  // A valid file naming a tile this build does not offer (tm 7) is not trusted either.
  const std::string foreign =
      R"({"version": 2, "tiles": {"gemm_nt": [16, 7, 8], "gemm_nn": [16, 8, 2], "conv2d": [16, 8, 12]}})";
  vk::write_pipeline_cache(back.path, std::vector<uint8_t>(foreign.begin(), foreign.end()), "tile file");
  EXPECT_FALSE(read_tiles(ctx()).tuned);

  setenv("OSOP_TUNE", "0", 1);
  unsetenv("OSOP_CACHE_DIR");
  fs::remove_all(dir);
}

// A tune keeps the built-in tile unless a candidate is clearly faster (5 %): noise between
// runs must not swap tiles, since each swap recompiles the driver's shader variants.
TEST(TileChoice, KeepsTheBuiltInTileUnlessACandidateWinsClearly) {
  const vk::Tile a{16, 32, 8}, b{16, 32, 6}, c{16, 16, 8};
  EXPECT_EQ(describe(choose_tile({{a, 40.0}, {b, 41.5}, {c, 39.0}}).tile), describe(a)) << "3.75 % is noise";
  EXPECT_EQ(describe(choose_tile({{a, 40.0}, {b, 41.5}, {c, 43.0}}).tile), describe(c)) << "7.5 % wins";
  EXPECT_EQ(describe(choose_tile({{a, 40.0}, {b, 41.5}}, 1.0).tile), describe(b)) << "no margin: the fastest";
  EXPECT_EQ(describe(choose_tile({{a, 0.0}, {b, 1.0}}).tile), describe(b)) << "a rejected default loses";
  EXPECT_THROW(choose_tile({}), std::invalid_argument);
}

// The GPU tiles (workgroups of 64-256) are compiled and run here too, under the validation
// layer, and must reproduce the built-in tile's output bit for bit: a GPU gets tiles that
// were checked even though only lavapipe runs in this project's CI.
TEST_F(GemmTest, GpuTileCandidatesGiveTheSameResults) {
  for (const std::string& k : kTunedKernels) {
    std::vector<vk::Tile> c = tile_candidates(ctx(), k, /*gpu=*/true);
    const vk::Tile here = tile_candidates(ctx(), k, false).front();
    if (c.front() != here) c.insert(c.begin(), here);  // this device's built-in tile is the reference
    const std::vector<TileTiming> t = time_tiles(ctx(), sched(), k, c, /*reps=*/1);
    ASSERT_GE(t.size(), 4u);
    for (const TileTiming& x : t) EXPECT_GT(x.gflops, 0.0) << k << " " << describe(x.tile) << " differs from " << describe(here);
  }
}

TEST_F(GemmTest, ShapeMismatchNamesBothShapes) {
  vk::Buffer a(ctx(), 4096, vk::MemoryUsage::Device, "a"), b(ctx(), 4096, vk::MemoryUsage::Device, "b"),
      c(ctx(), 4096, vk::MemoryUsage::Device, "c");
  vk::Recorder rec = sched().record();
  try {
    gemm(ctx(), rec, matrix(a, 8, 12), matrix(b, 16, 8), matrix(c, 8, 16), /*nt=*/true);
    FAIL() << "no exception";
  } catch (const vk::Error& e) {
    EXPECT_NE(std::string(e.what()).find("8x12"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("16x8"), std::string::npos) << e.what();
  }
  EXPECT_THROW(gemm(ctx(), rec, matrix(a, 8, 12), matrix(b, 12, 16), matrix(c, 9, 16), false), vk::Error);
  EXPECT_THROW(matrix(a, 100, 100), vk::Error);  // does not fit the buffer
  // Row stride not a multiple of 4 elements: rejected with a hint, never misread.
  EXPECT_THROW(gemm(ctx(), rec, matrix(a, 8, 5, 5), matrix(b, 5, 16), matrix(c, 8, 16), false), vk::Error);
}

}  // namespace
}  // namespace osop::test
