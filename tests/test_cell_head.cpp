// Stage 2's trained cell head (nets/cell_head.hpp) on the host: against a double-precision
// reference of its formula on random weights, the untrained identity it starts from, the
// trainer's stored pair when the shipped weights have a head, and a missing tensor named.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <random>

#include "nets/arch.hpp"
#include "nets/cell_head.hpp"

namespace osop::test {
namespace {

constexpr int kCh = 32, kHidden = 64, kWHidden = 16, kCells = 8;

nn::WeightFile random_head(uint64_t seed, bool zero_last) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> n(0.0f, 0.3f);
  nn::WeightFile w;
  const auto put = [&](const std::string& name, int out, int in, bool zero) {
    std::vector<float> wt(static_cast<size_t>(out) * in), b(static_cast<size_t>(out));
    for (auto& v : wt) v = zero ? 0.0f : n(rng);
    for (auto& v : b) v = zero ? 0.0f : n(rng);
    w.put(std::string(nets::kCellHeadPrefix) + name + ".weight", {out, in, 1, 1}, wt);
    w.put(std::string(nets::kCellHeadPrefix) + name + ".bias", {out}, b);
  };
  put("fc1", kHidden, kCh, false);
  put("fc2", kCh, kHidden, zero_last);
  put("w1", kWHidden, kCh, false);
  put("w2", 1, kWHidden, zero_last);
  return w;
}

// Descriptors as nets::PretrainedCells writes them: cell major, channels inner, unit / C.
std::vector<float> random_descriptors(int count, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> n(0.3f, 1.0f);
  std::vector<float> d(size_t(count) * kCells * kCells * kCh);
  for (size_t c = 0; c < d.size() / kCh; ++c) {
    double s = 0;
    for (int k = 0; k < kCh; ++k) s += std::pow(d[c * kCh + k] = n(rng), 2);
    for (int k = 0; k < kCh; ++k) d[c * kCh + k] = float(d[c * kCh + k] / (std::sqrt(s) * kCells));
  }
  return d;
}

double dot(const std::vector<float>& W, int row, int in, const std::vector<double>& x) {
  double s = 0;
  for (int i = 0; i < in; ++i) s += double(W[size_t(row) * in + i]) * x[size_t(i)];
  return s;
}

TEST(CellHead, MatchesADoubleReference) {
  const nn::WeightFile w = random_head(3, false);
  const nets::CellHead head(w, kCh);
  std::vector<float> d = random_descriptors(3, 4), q = std::vector<float>(d.begin(), d.begin() + kCells * kCells * kCh);
  const std::vector<float> in = d;
  head.project(d.data(), 3, kCells);
  head.project_query(q.data(), kCells);
  const auto& W1 = w.get("pretrained.cells.fc1.weight", {kHidden, kCh, 1, 1});
  const auto& B1 = w.get("pretrained.cells.fc1.bias", {kHidden});
  const auto& W2 = w.get("pretrained.cells.fc2.weight", {kCh, kHidden, 1, 1});
  const auto& B2 = w.get("pretrained.cells.fc2.bias", {kCh});
  const auto& V1 = w.get("pretrained.cells.w1.weight", {kWHidden, kCh, 1, 1});
  const auto& C1 = w.get("pretrained.cells.w1.bias", {kWHidden});
  const auto& V2 = w.get("pretrained.cells.w2.weight", {1, kWHidden, 1, 1});
  const auto& C2 = w.get("pretrained.cells.w2.bias", {1});
  std::vector<double> weight(kCells * kCells);
  double wsum = 0;
  double worst = 0;
  for (int c = 0; c < 3 * kCells * kCells; ++c) {
    std::vector<double> unit(kCh), h(kHidden), y(kCh), hw(kWHidden);
    for (int k = 0; k < kCh; ++k) unit[size_t(k)] = in[size_t(c) * kCh + k] * kCells;
    for (int j = 0; j < kHidden; ++j) h[size_t(j)] = std::max(0.0, dot(W1, j, kCh, unit) + B1[size_t(j)]);
    double norm = 0;
    for (int k = 0; k < kCh; ++k) norm += std::pow(y[size_t(k)] = unit[size_t(k)] + dot(W2, k, kHidden, h) + B2[size_t(k)], 2);
    for (int k = 0; k < kCh; ++k) worst = std::max(worst, std::abs(d[size_t(c) * kCh + k] - y[size_t(k)] / (std::sqrt(norm) * kCells)));
    if (c < kCells * kCells) {
      for (int j = 0; j < kWHidden; ++j) hw[size_t(j)] = std::max(0.0, dot(V1, j, kCh, unit) + C1[size_t(j)]);
      wsum += weight[size_t(c)] = 1 / (1 + std::exp(-(dot(V2, 0, kWHidden, hw) + C2[0])));
    }
  }
  EXPECT_LT(worst, 1e-6) << "projected cells";
  double qworst = 0;
  for (int c = 0; c < kCells * kCells; ++c)
    for (int k = 0; k < kCh; ++k)
      qworst = std::max(qworst, std::abs(q[size_t(c) * kCh + k] - d[size_t(c) * kCh + k] * weight[size_t(c)] / (wsum / (kCells * kCells))));
  EXPECT_LT(qworst, 1e-6) << "query cells";
}

TEST(CellHead, ZeroLastLayersLeaveTheUntrainedCells) {  // the trainer's starting point
  const nets::CellHead head(random_head(5, true), kCh);
  std::vector<float> d = random_descriptors(2, 6);
  const std::vector<float> in = d;
  head.project(d.data(), 2, kCells);
  std::vector<float> q(in.begin(), in.begin() + kCells * kCells * kCh);
  head.project_query(q.data(), kCells);
  for (size_t i = 0; i < d.size(); ++i) ASSERT_NEAR(d[i], in[i], 1e-6) << i;
  for (size_t i = 0; i < q.size(); ++i) ASSERT_NEAR(q[i], in[i], 1e-6) << i;
}

TEST(CellHead, MissingTensorIsNamed) {
  const nn::WeightFile full = random_head(7, false);
  nn::WeightFile w;
  for (const auto& [name, t] : full.tensors())
    if (name != "pretrained.cells.fc2.weight") w.put(name, t.shape, t.values);
  EXPECT_TRUE(nets::CellHead::present(w));
  try {
    nets::CellHead head(w, kCh);
    FAIL() << "a head without fc2.weight was accepted";
  } catch (const nn::WeightError& e) {
    EXPECT_NE(std::string(e.what()).find("pretrained.cells.fc2.weight"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(nets::CellHead::present(nn::WeightFile{}));
}

// A head against the trainer (osop-train export-stage2m, or parity --random --cells-parity,
// wrote both files): the shipped weights, or OSOP_NETS_WEIGHTS / OSOP_CELLS_PARITY (the
// trainer's random-init ctest trainer.parity_cell_head).
TEST(CellHead, HeadMatchesTheTrainer) {
  const auto path_from = [](const char* env, const char* fallback) {
    const char* e = std::getenv(env);
    return std::string(e && *e ? e : fallback);
  };
  const std::string wp = path_from("OSOP_NETS_WEIGHTS", OSOP_ASSETS "/weights/osop.safetensors");
  const std::string pp = path_from("OSOP_CELLS_PARITY", OSOP_ASSETS "/weights/parity_cells.safetensors");
  const nn::WeightFile w = nn::WeightFile::load(wp);
  if (!nets::CellHead::present(w)) GTEST_SKIP() << wp << " holds no cell head";
  ASSERT_TRUE(std::filesystem::exists(pp)) << "the weights have a cell head but its parity pair " << pp << " is missing";
  const nn::WeightFile p = nn::WeightFile::load(pp);
  const nets::CellHead head(w, kCh);
  const int64_t B = 4, dim = kCells * kCells * kCh;
  std::vector<float> d = p.get("in.descriptors", {B, dim});
  std::vector<float> q = d;
  head.project(d.data(), size_t(B), kCells);
  for (int64_t b = 0; b < B; ++b) head.project_query(q.data() + b * dim, kCells);
  const auto& want_p = p.get("out.projected", {B, dim});
  const auto& want_q = p.get("out.query", {B, dim});
  for (size_t i = 0; i < d.size(); ++i) {
    ASSERT_NEAR(d[i], want_p[i], 1e-5) << "projected " << i;
    ASSERT_NEAR(q[i], want_q[i], 1e-5) << "query " << i;
  }
}

}  // namespace
}  // namespace osop::test
