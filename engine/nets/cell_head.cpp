#include "nets/cell_head.hpp"

#include <Eigen/Dense>
#include <cmath>
#include <string>

#include "nets/arch.hpp"

namespace osop::nets {

namespace {

using RowCells = Eigen::Map<Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>;

void read_conv(const nn::WeightFile& w, const std::string& name, int in, Eigen::MatrixXf& W, Eigen::VectorXf& b, int out = -1) {
  const std::string p = std::string(kCellHeadPrefix) + name;
  if (out < 0) {  // the output width from the file (the hidden layers' widths are the trainer's choice)
    const auto it = w.tensors().find(p + ".bias");
    if (it == w.tensors().end() || it->second.shape.size() != 1)
      throw nn::WeightError("cell head: no 1-D tensor '" + p + ".bias' in " + w.source());
    out = int(it->second.shape[0]);
  }
  const auto& wt = w.get(p + ".weight", {out, in, 1, 1});
  const auto& bt = w.get(p + ".bias", {out});
  W = Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(wt.data(), out, in);
  b = Eigen::Map<const Eigen::VectorXf>(bt.data(), out);
}

}  // namespace

bool CellHead::present(const nn::WeightFile& w) { return w.has(std::string(kCellHeadPrefix) + "fc1.weight"); }

CellHead::CellHead(const nn::WeightFile& w, int channels) : channels_(channels) {
  read_conv(w, "fc1", channels, fc1_, b1_);
  read_conv(w, "fc2", int(fc1_.rows()), fc2_, b2_, channels);
  read_conv(w, "w1", channels, w1_, bw1_);
  read_conv(w, "w2", int(w1_.rows()), w2_, bw2_, 1);
}

void CellHead::project(float* d, size_t count, int cells) const {
  const Eigen::Index n = Eigen::Index(count) * cells * cells;
  if (n == 0) return;
  // Cells are stored as unit / C: the MLP sees unit cells, the result is stored the same way.
  RowCells x(d, n, channels_);
  const float C = float(cells);
  constexpr Eigen::Index kChunk = 8192;  // rows at a time: the hidden layer stays in cache
  for (Eigen::Index r0 = 0; r0 < n; r0 += kChunk) {
    const Eigen::Index r = std::min(kChunk, n - r0);
    auto xs = x.middleRows(r0, r);
    const Eigen::MatrixXf unit = xs * C;
    const Eigen::MatrixXf h = ((unit * fc1_.transpose()).rowwise() + b1_.transpose()).cwiseMax(0.0f);
    Eigen::MatrixXf y = unit + ((h * fc2_.transpose()).rowwise() + b2_.transpose());
    for (Eigen::Index i = 0; i < r; ++i) {
      const float norm = y.row(i).norm();
      y.row(i) *= norm > 0 ? 1.0f / (norm * C) : 0.0f;
    }
    xs = y;
  }
}

std::vector<float> CellHead::weights(const float* d, int cells) const {
  const int n = cells * cells;
  const Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> x(d, n, channels_);
  const Eigen::MatrixXf unit = x * float(cells);
  const Eigen::MatrixXf h = ((unit * w1_.transpose()).rowwise() + bw1_.transpose()).cwiseMax(0.0f);
  const Eigen::VectorXf z = (h * w2_.transpose()).col(0).array() + bw2_(0);
  std::vector<float> w(static_cast<size_t>(n));
  double sum = 0;
  for (int i = 0; i < n; ++i) sum += (w[size_t(i)] = 1.0f / (1.0f + std::exp(-z(i))));
  const float mean = float(std::max(sum / n, 1e-6));
  for (float& v : w) v /= mean;
  return w;
}

void CellHead::project_query(float* d, int cells) const {
  const std::vector<float> w = weights(d, cells);
  project(d, 1, cells);
  for (int c = 0; c < cells * cells; ++c)
    for (int k = 0; k < channels_; ++k) d[size_t(c) * channels_ + size_t(k)] *= w[size_t(c)];
}

}  // namespace osop::nets
