#include "train/cells_stage.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <sstream>

#include "io/progress.hpp"
#include "nets/pretrained_cells.hpp"
#include "nn/safetensors.hpp"
#include "vk/context.hpp"
#include "vk/scheduler.hpp"

namespace osop::train {

namespace fs = std::filesystem;
namespace F = torch::nn::functional;

namespace {

constexpr int64_t kBlock = 32;  // render_pairs draws one object per 32 pairs

torch::Tensor angles(const torch::Tensor& Ra, const torch::Tensor& Rb) {  // B x 3 x 3, N x 3 x 3 -> B x N radians
  const torch::Tensor tr = torch::einsum("bij,nij->bn", {Ra, Rb});
  return torch::acos(((tr - 1) / 2).clamp(-1, 1));
}

// Dilates (r > 0) or erodes (r < 0) a {0, 1} mask by |r| pixels (square structuring element).
torch::Tensor morph(const torch::Tensor& m, int r) {
  if (r == 0) return m;
  const auto o = F::MaxPool2dFuncOptions(2 * std::abs(r) + 1).stride(1).padding(std::abs(r));
  return r > 0 ? F::max_pool2d(m, o) : 1 - F::max_pool2d(1 - m, o);
}

torch::Tensor query_input(const PairSet& p, const torch::Tensor& ids, std::mt19937_64& rng, bool train, double masked_share,
                          bool masked_eval) {
  torch::Tensor x = train ? photometric(p.rgb1.index({ids}), rng, true) : p.rgb1.index({ids}).to(torch::kFloat32) / 255.0;
  const torch::Tensor m = p.mask1.index({ids}).to(torch::kFloat32);
  if (train && masked_share > 0) {
    std::uniform_real_distribution<double> u(0, 1);
    std::vector<torch::Tensor> ms;
    std::vector<float> on;
    for (int64_t b = 0; b < ids.size(0); ++b) {
      ms.push_back(morph(m[b].unsqueeze(0), int(rng() % 5) - 2));
      on.push_back(u(rng) < masked_share ? 1.0f : 0.0f);
    }
    const torch::Tensor use = torch::tensor(on).reshape({-1, 1, 1, 1});
    x = x * (use * torch::cat(ms) + (1 - use));
  } else if (masked_eval) {
    x = x * m;
  }
  return x;
}

}  // namespace

struct EngineCells::State {
  vk::Context ctx;
  vk::Scheduler sched{ctx};
  nets::PretrainedCells cells;
  explicit State(const std::string& w) : cells(ctx, sched, nn::WeightFile::load(w)) {}
};

EngineCells::EngineCells(const std::string& mobilenet_v2) : s_(std::make_unique<State>(mobilenet_v2)) {}
EngineCells::~EngineCells() = default;

torch::Tensor EngineCells::operator()(const torch::Tensor& rgb) {
  const torch::Tensor u8 = rgb.dtype() == torch::kUInt8 ? rgb : (rgb * 255).round().clamp(0, 255).to(torch::kUInt8);
  const torch::Tensor hwc = u8.permute({0, 2, 3, 1}).contiguous();
  const int64_t B = hwc.size(0), H = hwc.size(1), W = hwc.size(2);
  std::vector<Image8> crops(static_cast<size_t>(B));
  for (int64_t b = 0; b < B; ++b) {
    crops[size_t(b)] = {int(W), int(H), 3, {}};
    const uint8_t* src = hwc[b].data_ptr<uint8_t>();
    crops[size_t(b)].pixels.assign(src, src + H * W * 3);
  }
  const std::vector<float> d = s_->cells.describe(crops);
  const int C = s_->cells.options().cells, ch = s_->cells.channels();
  // Engine layout: cell-major, channels inner, each cell scaled to 1 / C.
  return torch::from_blob(const_cast<float*>(d.data()), {B, C, C, ch}).permute({0, 3, 1, 2}).contiguous() * double(C);
}

CellBank cell_bank(EngineCells& net, const PairSet& p, int64_t objects, const std::string& path) {
  CellBank b;
  b.by_object.resize(size_t(objects));
  auto o = p.obj.accessor<int64_t, 1>();
  for (int64_t i = 0; i < p.size(); ++i) b.by_object[size_t(o[i])].push_back(i);
  if (fs::exists(path)) {
    auto v = load_bundle(path, {"cells", "coverage"});
    if (v[0].size(0) == p.size()) {
      b.cells = v[0], b.coverage = v[1];
      return b;
    }
  }
  torch::NoGradGuard ng;
  std::vector<torch::Tensor> cells;
  Progress progress("template cells", size_t(p.size()));
  for (int64_t s = 0; s < p.size(); s += 256) {
    progress.update(size_t(s));
    cells.push_back(net(p.rgb2.slice(0, s, std::min(p.size(), s + 256))));
  }
  b.cells = torch::cat(cells);
  b.coverage = cell_coverage(p.mask2);
  save_bundle(path, {{"cells", b.cells}, {"coverage", b.coverage}});
  return b;
}

QueryCells query_cells(EngineCells& net, const PairSet& p, uint64_t seed, const std::string& path) {
  QueryCells q;
  if (fs::exists(path)) {
    auto v = load_bundle(path, {"background", "masked"});
    if (v[0].size(0) == p.size()) return {v[0], v[1]};
  }
  torch::NoGradGuard ng;
  std::mt19937_64 rng(seed);
  std::vector<torch::Tensor> bg, masked;
  Progress progress("crop cells", size_t(p.size()));
  for (int64_t s = 0; s < p.size(); s += 128) {
    progress.update(size_t(s));
    const torch::Tensor ids = torch::arange(s, std::min(p.size(), s + 128));
    bg.push_back(net(query_input(p, ids, rng, true, 0.0, false)));
    masked.push_back(net(query_input(p, ids, rng, true, 1.0, false)));
  }
  q.background = torch::cat(bg), q.masked = torch::cat(masked);
  save_bundle(path, {{"background", q.background}, {"masked", q.masked}});
  return q;
}

torch::Tensor cells_loss(CellHeadImpl& head, const PairSet& p, const QueryCells& qc, const CellBank& bank, int64_t block,
                         std::mt19937_64& rng, double masked_share) {
  const torch::Tensor ids = torch::arange(block * kBlock, std::min(p.size(), (block + 1) * kBlock));
  const int64_t obj = p.obj[ids[0].item<int64_t>()].item<int64_t>();
  const torch::Tensor cand = torch::tensor(bank.by_object[size_t(obj)]);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<float> m;
  for (int64_t b = 0; b < ids.size(0); ++b) m.push_back(u(rng) < masked_share ? 1.0f : 0.0f);
  const torch::Tensor use = torch::tensor(m).reshape({-1, 1, 1, 1});
  const torch::Tensor q = use * qc.masked.index({ids}) + (1 - use) * qc.background.index({ids});
  const torch::Tensor sim = cell_similarity(head.project(q), head.weight(q), head.project(bank.cells.index({cand})),
                                            bank.coverage.index({cand}));
  const torch::Tensor pos = (angles(p.R1.index({ids}), p.R2.index({cand})) < kPositiveDeg * M_PI / 180) |
                            (ids.unsqueeze(1) == cand.unsqueeze(0));
  const torch::Tensor logits = sim / kCellsTemperature;
  return (torch::logsumexp(logits, 1) - torch::logsumexp(logits.masked_fill(~pos, -1e9), 1)).mean();
}

std::string evaluate_cells(EngineCells& net, CellHeadImpl& head, const PairSet& p, const CellBank& bank) {
  torch::NoGradGuard ng;
  std::mt19937_64 rng(7);
  std::vector<double> err[2][2];  // [masked][trained], degrees
  std::map<int64_t, std::vector<double>> per_object[2][2];
  for (int64_t blk = 0; blk * kBlock < p.size(); ++blk) {
    const torch::Tensor ids = torch::arange(blk * kBlock, std::min(p.size(), (blk + 1) * kBlock));
    const int64_t obj = p.obj[ids[0].item<int64_t>()].item<int64_t>();
    const torch::Tensor cand = torch::tensor(bank.by_object[size_t(obj)]);
    const torch::Tensor t = bank.cells.index({cand}), cov = bank.coverage.index({cand});
    const torch::Tensor tp = head.project(t);
    const torch::Tensor ang = angles(p.R1.index({ids}), p.R2.index({cand})) * (180 / M_PI);
    for (int masked = 0; masked < 2; ++masked) {
      const torch::Tensor q = net(query_input(p, ids, rng, false, 0, masked == 1));
      for (int trained = 0; trained < 2; ++trained) {
        const torch::Tensor sim = trained ? cell_similarity(head.project(q), head.weight(q), tp, cov)
                                          : cell_similarity(q, torch::ones({q.size(0), 1, q.size(2), q.size(3)}), t, cov);
        const torch::Tensor best = ang.gather(1, sim.argmax(1, true)).reshape({-1});
        for (int64_t i = 0; i < best.size(0); ++i) {
          err[masked][trained].push_back(best[i].item<double>());
          per_object[masked][trained][obj].push_back(best[i].item<double>());
        }
      }
    }
  }
  std::ostringstream out;
  const char* mname[2] = {"bg", "masked"};
  const char* tname[2] = {"untrained", "head"};
  for (int m = 0; m < 2; ++m)
    for (int t = 0; t < 2; ++t) {
      auto& e = err[m][t];
      if (e.empty()) continue;
      std::sort(e.begin(), e.end());
      const double med = e[e.size() / 2];
      const double u15 = double(std::count_if(e.begin(), e.end(), [](double a) { return a < 15; })) / double(e.size());
      const double u30 = double(std::count_if(e.begin(), e.end(), [](double a) { return a < 30; })) / double(e.size());
      char buf[160];
      std::snprintf(buf, sizeof buf, "%s_%s_median=%.1f %s_%s_under15=%.3f %s_%s_under30=%.3f ", mname[m], tname[t], med, mname[m],
                    tname[t], u15, mname[m], tname[t], u30);
      out << buf;
    }
  // Per object (median, background in / masked; untrained -> head): where the head helps.
  out << "per_object(bg,masked untrained->head)=";
  for (const auto& [obj, e] : per_object[0][0]) {
    const auto med = [](std::vector<double> v) {
      std::sort(v.begin(), v.end());
      return v.empty() ? 0.0 : v[v.size() / 2];
    };
    char buf[120];
    std::snprintf(buf, sizeof buf, "%lld:%.0f->%.0f,%.0f->%.0f ", (long long)obj, med(e), med(per_object[0][1][obj]), med(per_object[1][0][obj]),
                  med(per_object[1][1][obj]));
    out << buf;
  }
  return out.str();
}

}  // namespace osop::train
