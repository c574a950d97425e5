#include "nets/pretrained_cells.hpp"

#include <algorithm>

#include <cmath>

#include "nets/arch.hpp"
#include "nets/layers.hpp"
#include "vk/error.hpp"
#include "vk/recorder.hpp"
#include "vk/scheduler.hpp"

namespace osop::nets {

namespace {
int block_channels(int block) {
  if (block < 0 || block >= int(kMobileNetV2Blocks.size())) throw vk::Error("pretrained cells: block " + std::to_string(block) + " out of range");
  return kMobileNetV2Blocks[size_t(block)].out_c;
}
}  // namespace

std::vector<float> mask_cell_coverage(const uint8_t* mask, int size, int cells) {
  if (size < cells || cells < 1) throw vk::Error("mask_cell_coverage: a " + std::to_string(size) + "-pixel mask has fewer pixels than " +
                                                 std::to_string(cells) + " cells");
  std::vector<float> w(size_t(cells) * cells, 0.0f);
  for (int cy = 0; cy < cells; ++cy)
    for (int cx = 0; cx < cells; ++cx) {
      // The same block split as the feature pooling in describe() (rows [k*s/C, (k+1)*s/C)).
      const int y0 = cy * size / cells, y1 = (cy + 1) * size / cells, x0 = cx * size / cells, x1 = (cx + 1) * size / cells;
      double acc = 0;
      for (int y = y0; y < y1; ++y)
        for (int x = x0; x < x1; ++x) acc += mask[size_t(y) * size + x] / 255.0;
      w[size_t(cy) * cells + cx] = float(acc / std::max(1, (y1 - y0) * (x1 - x0)));
    }
  return w;
}

void weight_cells(float* d, const std::vector<float>& w, int channels, int cells) {
  if (w.size() != size_t(cells) * cells) throw vk::Error("weight_cells: " + std::to_string(w.size()) + " weights for " +
                                                         std::to_string(cells * cells) + " cells");
  double sum = 0;
  for (float x : w) sum += x;
  if (!(sum > 0)) return;
  // Cells are stored as unit / C (describe()); C^2 w_c / sum makes the dot product with an
  // unweighted descriptor sum_c w_c cos_c / sum_c w_c (uniform weights: unchanged).
  for (size_t c = 0; c < w.size(); ++c) {
    const float s = float(double(cells) * cells * w[c] / sum);
    for (int ch = 0; ch < channels; ++ch) d[c * size_t(channels) + size_t(ch)] *= s;
  }
}

QuantizedCells quantize_cells(const std::vector<float>& d, int channels) {
  if (channels < 1 || d.size() % size_t(channels)) throw vk::Error("quantize_cells: " + std::to_string(d.size()) +
                                                                   " values are not whole cells of " + std::to_string(channels));
  QuantizedCells out;
  out.q.resize(d.size());
  out.scale.resize(d.size() / size_t(channels));
  for (size_t c = 0; c < out.scale.size(); ++c) {
    const float* v = d.data() + c * size_t(channels);
    float m = 0;
    for (int k = 0; k < channels; ++k) m = std::max(m, std::abs(v[k]));
    const float s = m > 0 ? m / 127.0f : 1.0f;
    out.scale[c] = s;
    for (int k = 0; k < channels; ++k) out.q[c * size_t(channels) + size_t(k)] = std::clamp(std::nearbyint(v[k] / s), -127.0f, 127.0f);
  }
  return out;
}

std::vector<float> dequantize_cells(const QuantizedCells& q, int channels) {
  if (channels < 1 || q.q.size() != q.scale.size() * size_t(channels))
    throw vk::Error("dequantize_cells: " + std::to_string(q.q.size()) + " values for " + std::to_string(q.scale.size()) + " cells of " +
                    std::to_string(channels));
  std::vector<float> d(q.q.size());
  for (size_t i = 0; i < d.size(); ++i) d[i] = q.q[i] * q.scale[i / size_t(channels)];
  return d;
}

PretrainedCells::PretrainedCells(vk::Context& ctx, vk::Scheduler& sched, const nn::WeightFile& w, PretrainedCellsOptions o)
    : sched_(sched), o_(o), net_(ctx, sched, w), arena_(ctx) {
  if (o_.block >= net_.blocks()) throw vk::Error("pretrained cells: block " + std::to_string(o_.block) + " is not in the weights");
  if (o_.input < 16 || o_.cells < 1 || o_.batch < 1) throw vk::Error("pretrained cells: input >= 16, cells >= 1, batch >= 1");
  channels_ = block_channels(o_.block);
  dim_ = o_.cells * o_.cells * channels_;
}

std::vector<float> PretrainedCells::describe(const std::vector<Image8>& crops) {
  const int S = o_.input, C = o_.cells;
  std::vector<float> out(crops.size() * size_t(dim_), 0.0f);
  for (size_t b0 = 0; b0 < crops.size(); b0 += size_t(o_.batch)) {
    const int B = int(std::min(crops.size() - b0, size_t(o_.batch)));
    // The batch stacked along the height: one dispatch per layer for all crops.
    const std::vector<float> x = MobileNetV2::batch_input_chw(crops, b0, B, S);
    const nn::Tensor& xt = arena_.tensor("input", 3, S * B, S);
    upload_chw(sched_, x, xt);
    vk::Recorder rec = sched_.record();
    const auto f = net_.record(rec, xt, arena_, {o_.block}, "cells.", B);
    sched_.run(rec);
    const std::vector<float> feat = download_chw(sched_, *f[0]);
    const int fh = f[0]->height / B, fw = f[0]->width;
    // Average-pool each crop's map into C x C cells (cell k covers rows [k*fh/C, (k+1)*fh/C)).
    for (int n = 0; n < B; ++n) {
      float* d = out.data() + (b0 + size_t(n)) * size_t(dim_);
      for (int cy = 0; cy < C; ++cy)
        for (int cx = 0; cx < C; ++cx) {
          const int y0 = cy * fh / C, y1 = std::max(y0 + 1, (cy + 1) * fh / C), x0 = cx * fw / C, x1 = std::max(x0 + 1, (cx + 1) * fw / C);
          float* cell = d + (size_t(cy) * C + cx) * channels_;
          double norm = 0;
          for (int ch = 0; ch < channels_; ++ch) {
            double acc = 0;
            for (int y = y0; y < y1; ++y)
              for (int xx = x0; xx < x1; ++xx) acc += feat[(size_t(ch) * fh * B + size_t(n) * fh + y) * fw + xx];
            cell[ch] = float(acc / ((y1 - y0) * (x1 - x0)));
            norm += double(cell[ch]) * cell[ch];
          }
          const float s = norm > 0 ? float(1.0 / (std::sqrt(norm) * C)) : 0.0f;
          for (int ch = 0; ch < channels_; ++ch) cell[ch] *= s;
        }
    }
  }
  return out;
}

}  // namespace osop::nets
