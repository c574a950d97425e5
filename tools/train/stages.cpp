#include "train/stages.hpp"

#include "train/cells_stage.hpp"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <sstream>

#include "io/progress.hpp"
#include "pose/kdtree.hpp"
#include "io/stopwatch.hpp"

namespace osop::train {

namespace fs = std::filesystem;
namespace F = torch::nn::functional;

MobileNetV2Impl& stage1m_extractor(Networks& n) { return n.stage1m->extractor ? *n.stage1m->extractor : *n.mnv2; }

namespace {


int default_batch(const std::string& stage) {
  if (stage == "backbone") return 32;
  if (stage == "stage1" || stage == "stage1m") return 16;
  if (stage == "stage2") return 64;
  if (stage == "stage2m") return 4;  // render blocks of 32 crops, each against its object's templates
  return 16;
}

// Steps between recomputations of the stage-1 training descriptors (the backbone they come
// from is being fine-tuned; a refresh costs ~10 s of 10K template passes).
constexpr int kDescriptorRefresh = 200;

torch::nn::Module& module_of(Networks& n, const std::string& stage) {
  if (stage == "backbone") return *n.backbone;
  if (stage == "stage1") return *n.stage1;
  if (stage == "stage1m") {
    if (!n.mnv2) throw std::runtime_error("stage 'stage1m' needs the pretrained extractor (--pretrained)");
    return *n.stage1m;
  }
  if (stage == "stage2") return *n.stage2;
  if (stage == "stage2m") {
    if (!n.mnv2) throw std::runtime_error("stage 'stage2m' needs the pretrained extractor (--pretrained)");
    return *n.cell_head;
  }
  if (stage == "stage3") return *n.stage3;
  throw std::runtime_error("unknown stage '" + stage + "' (backbone, stage1, stage1m, stage2, stage2m, stage3)");
}

std::string checkpoint_path(const std::string& run, const std::string& stage) { return run + "/ckpt_" + stage + ".pt"; }

// Photometric augmentation of real-looking inputs (not of templates): brightness,
// contrast, per-channel gain, sensor noise; returns the normalised network input.
torch::Tensor augment(const torch::Tensor& rgb_u8, std::mt19937_64& rng) {
  return (photometric(rgb_u8, rng, false) - nets::kInputMean) / nets::kInputStd;
}

torch::Tensor dice_loss(const torch::Tensor& logits, const torch::Tensor& target) {
  const torch::Tensor p = torch::sigmoid(logits);
  const torch::Tensor inter = (p * target).sum({1, 2, 3}), sum = p.sum({1, 2, 3}) + target.sum({1, 2, 3});
  return (1 - (2 * inter + 1) / (sum + 1)).mean();
}

// Per-cell model coordinates of a level with cells of `s` pixels: valid where every pixel
// of the cell is on the object. xyz f16 B x 3 x H x W (mm), mask u8 B x 1 x H x W.
std::pair<torch::Tensor, torch::Tensor> cell_xyz(const torch::Tensor& xyz, const torch::Tensor& mask, int s) {
  const torch::Tensor m = mask.to(torch::kFloat32);
  const torch::Tensor mp = F::avg_pool2d(m, F::AvgPool2dFuncOptions(s).stride(s));
  const torch::Tensor xp = F::avg_pool2d(xyz.to(torch::kFloat32) * m, F::AvgPool2dFuncOptions(s).stride(s)) / mp.clamp_min(1e-6);
  return {xp, mp > 0.999};
}

// Nearest valid cell of b for every cell of a (B x 3 x h x w each) -> index, distance
// (inf where b has no valid cell). A kd-tree per sample: libtorch's dense B x na x nb
// distance matrix took seconds a batch at stage 3's 1024 x 4096.
std::pair<torch::Tensor, torch::Tensor> nearest_cells(const torch::Tensor& xa, const torch::Tensor& xb, const torch::Tensor& vb) {
  const auto B = xa.size(0);
  const torch::Tensor pa = xa.reshape({B, 3, -1}).transpose(1, 2).contiguous().to(torch::kFloat64);
  const torch::Tensor pb = xb.reshape({B, 3, -1}).transpose(1, 2).contiguous().to(torch::kFloat64);
  const torch::Tensor valid = vb.reshape({B, -1}).contiguous();
  const auto na = pa.size(1), nb = pb.size(1);
  torch::Tensor idx = torch::zeros({B, na}, torch::kInt64), dist = torch::full({B, na}, INFINITY);
  auto I = idx.accessor<int64_t, 2>();
  auto D = dist.accessor<float, 2>();
  auto A = pa.accessor<double, 3>(), P = pb.accessor<double, 3>();
  auto V = valid.accessor<bool, 2>();
  for (int64_t b = 0; b < B; ++b) {
    std::vector<Eigen::Vector3d> pts;
    std::vector<int64_t> ids;
    for (int64_t j = 0; j < nb; ++j)
      if (V[b][j]) pts.emplace_back(P[b][j][0], P[b][j][1], P[b][j][2]), ids.push_back(j);
    if (pts.empty()) continue;
    const pose::KdTree tree(pts);
    for (int64_t i = 0; i < na; ++i) {
      double d2 = 0;
      const size_t k = tree.nearest(Eigen::Vector3d(A[b][i][0], A[b][i][1], A[b][i][2]), &d2);
      I[b][i] = ids[k];
      D[b][i] = float(std::sqrt(d2));
    }
  }
  return {idx, dist};
}

torch::Tensor info_nce(const torch::Tensor& fa, const torch::Tensor& fb, const torch::Tensor& idx, const torch::Tensor& valid) {
  const auto B = fa.size(0), D = fa.size(1);
  const torch::Tensor a = pearson(fa, 1).reshape({B, D, -1}).transpose(1, 2), b = pearson(fb, 1).reshape({B, D, -1});
  const torch::Tensor logits = torch::bmm(a, b) / 0.07;  // B x na x nb
  const torch::Tensor v = valid.reshape({-1});
  if (v.sum().item<int64_t>() == 0) return torch::zeros({});
  return F::cross_entropy(logits.reshape({-1, logits.size(2)}).index({v}), idx.reshape({-1}).index({v}));
}

torch::Tensor correspondence_loss(Networks& n, const PairSet& p, const torch::Tensor& ids, const torch::Tensor& diam,
                                  std::mt19937_64& rng, double* accuracy = nullptr) {
  const auto f1 = n.backbone->forward(augment(p.rgb1.index({ids}), rng));
  const auto f2 = n.backbone->forward(normalize_input(p.rgb2.index({ids})));
  const torch::Tensor d = diam.index({p.obj.index({ids})}).reshape({-1, 1});
  torch::Tensor loss = torch::zeros({});
  double correct = 0, total = 0;
  for (int k = 0; k < nets::kLevels; ++k) {
    const int s = nets::kLevelStride[k];
    auto [x1, v1] = cell_xyz(p.xyz1.index({ids}), p.mask1.index({ids}), s);
    auto [x2, v2] = cell_xyz(p.xyz2.index({ids}), p.mask2.index({ids}), s);
    const double tol = 0.03 * s / 4.0 * 2;  // half a cell, as a share of the diameter (a cell ~ diameter / 12 at stride 4)
    auto [i12, d12] = nearest_cells(x1, x2, v2);
    auto [i21, d21] = nearest_cells(x2, x1, v1);
    const torch::Tensor ok12 = v1.reshape({v1.size(0), -1}) & (d12 < tol * d);
    const torch::Tensor ok21 = v2.reshape({v2.size(0), -1}) & (d21 < tol * d);
    loss = loss + 0.5 * (info_nce(f1[k], f2[k], i12, ok12) + info_nce(f2[k], f1[k], i21, ok21));
    if (accuracy && k == 0) {
      const auto B = f1[0].size(0), D = f1[0].size(1);
      const torch::Tensor a = pearson(f1[0], 1).reshape({B, D, -1}).transpose(1, 2), b = pearson(f2[0], 1).reshape({B, D, -1});
      const torch::Tensor pred = torch::bmm(a, b).argmax(2);
      correct += ((pred == i12) & ok12).sum().item<double>();
      total += ok12.sum().item<double>();
    }
  }
  if (accuracy) *accuracy = total > 0 ? correct / total : 0;
  return loss;
}

// The stage-1 descriptor grid of every training object (objects x N x D_k per level):
// `features` of each object's templates (u8 N x 3 x T x T), averaged over their masks.
std::vector<torch::Tensor> descriptor_grid(const TemplateSet& t,
                                           const std::function<std::vector<torch::Tensor>(const torch::Tensor&)>& features) {
  torch::NoGradGuard ng;
  std::vector<std::vector<torch::Tensor>> per_level(nets::kLevels);
  for (int64_t o = 0; o < t.rgb.size(0); ++o) {
    const auto d = template_descriptors(features(t.rgb[o]), t.mask[o]);
    for (int k = 0; k < nets::kLevels; ++k) per_level[k].push_back(d[k]);
  }
  std::vector<torch::Tensor> out;
  for (auto& l : per_level) out.push_back(torch::stack(l));
  return out;
}

// From stage 1's backbone copy (which fine-tuning changes: fit() recomputes them every
// kDescriptorRefresh steps).
std::vector<torch::Tensor> object_descriptors(Networks& n, const TemplateSet& t) {
  const bool was_training = n.stage1->backbone->is_training();
  n.stage1->backbone->eval();
  auto out = descriptor_grid(t, [&](const torch::Tensor& rgb) { return n.stage1->backbone->forward(normalize_input(rgb)); });
  n.stage1->backbone->train(was_training);
  return out;
}

// From stage 1's pretrained extractor (stage1m; constants between refreshes when its upper
// blocks are fine-tuned).
std::vector<torch::Tensor> pretrained_descriptors(Networks& n, const TemplateSet& t) {
  MobileNetV2Impl& x = stage1m_extractor(n);
  return descriptor_grid(t, [&](const torch::Tensor& rgb) { return x.levels(pretrained_input(rgb.to(torch::kFloat32) / 255.0)); });
}

struct Stage1Batch {
  torch::Tensor logits, target;
};
Stage1Batch stage1_forward(Networks& n, const SceneSet& s, const std::vector<torch::Tensor>& desc, const torch::Tensor& ids,
                           std::mt19937_64& rng, bool train, bool tune_backbone = false) {
  // Stage 1's own backbone, fine-tuned through the image path (the descriptors are
  // constants between refreshes); frozen (phase 1), it needs no gradient.
  const torch::Tensor x = train ? augment(s.rgb.index({ids}), rng) : normalize_input(s.rgb.index({ids}));
  std::vector<torch::Tensor> levels;
  if (tune_backbone) {
    levels = n.stage1->backbone->forward(x);
  } else {
    torch::NoGradGuard ng;
    levels = n.stage1->backbone->forward(x);
  }
  std::vector<torch::Tensor> d;
  for (const auto& l : desc) d.push_back(l.index({s.obj.index({ids})}));
  return {n.stage1->forward(levels, d), s.mask.index({ids}).to(torch::kFloat32)};
}

// Stage 1 on the pretrained extractor: photometric augmentation and blur on the image; a
// gradient through MobileNetV2 only when its upper blocks are tuned (the frozen lower
// blocks build no graph: nothing upstream of them needs one).
Stage1Batch stage1m_forward(Networks& n, const SceneSet& s, const std::vector<torch::Tensor>& desc, const torch::Tensor& ids,
                            std::mt19937_64& rng, bool train, bool tune_extractor = false) {
  const torch::Tensor rgb = s.rgb.index({ids});
  const torch::Tensor x = pretrained_input(train ? photometric(rgb, rng, true) : rgb.to(torch::kFloat32) / 255.0);
  std::vector<torch::Tensor> levels;
  {
    const torch::AutoGradMode grad(tune_extractor);
    levels = stage1m_extractor(n).levels(x);
  }
  std::vector<torch::Tensor> d;
  for (const auto& l : desc) d.push_back(l.index({s.obj.index({ids})}));
  return {n.stage1m->forward(levels, d), s.mask.index({ids}).to(torch::kFloat32)};
}

double rotation_angle(const torch::Tensor& Ra, const torch::Tensor& Rb) {  // 3x3 each, radians
  const double tr = (Ra.transpose(0, 1).matmul(Rb)).trace().item<double>();
  return std::acos(std::clamp((tr - 1) / 2, -1.0, 1.0));
}

// Per object, the pair indices whose targets it is (pushers are drawn from them).
std::vector<std::vector<int64_t>> by_object(const PairSet& p, int64_t objects) {
  std::vector<std::vector<int64_t>> out(static_cast<size_t>(objects));
  auto o = p.obj.accessor<int64_t, 1>();
  for (int64_t i = 0; i < p.size(); ++i) out[size_t(o[i])].push_back(i);
  return out;
}

struct TripletBatch {
  torch::Tensor loss, accuracy;
};
TripletBatch triplets(Networks& n, const PairSet& p, const torch::Tensor& ids, const std::vector<std::vector<int64_t>>& groups,
                      std::mt19937_64& rng, bool train) {
  const auto B = ids.size(0);
  std::vector<int64_t> push(static_cast<size_t>(B));
  std::vector<float> margin(static_cast<size_t>(B));
  auto id = ids.accessor<int64_t, 1>();
  auto obj = p.obj.accessor<int64_t, 1>();
  for (int64_t b = 0; b < B; ++b) {
    const auto& g = groups[size_t(obj[id[b]])];
    int64_t best = g[rng() % g.size()];
    for (int tries = 0; tries < 10; ++tries) {  // a pusher at least 30 degrees from the anchor
      const int64_t c = g[rng() % g.size()];
      best = c;
      if (rotation_angle(p.R1[id[b]], p.R2[c]) > 30 * M_PI / 180) break;
    }
    push[size_t(b)] = best;
    margin[size_t(b)] = float(rotation_angle(p.R1[id[b]], p.R2[id[b]]));
  }
  const torch::Tensor pid = torch::tensor(push);
  std::vector<torch::Tensor> fa, fp, fn;
  {
    torch::NoGradGuard ng;
    fa = n.backbone->forward(train ? augment(p.rgb1.index({ids}), rng) : normalize_input(p.rgb1.index({ids})));
    fp = n.backbone->forward(normalize_input(p.rgb2.index({ids})));
    fn = n.backbone->forward(normalize_input(p.rgb2.index({pid})));
  }
  const int lv = nets::kStage2Level, s = nets::kLevelStride[lv];
  const torch::Tensor a = n.stage2->forward(fa[lv]), tp = n.stage2->forward(fp[lv]), tn = n.stage2->forward(fn[lv]);
  const torch::Tensor m = (F::avg_pool2d(p.mask1.index({ids}).to(torch::kFloat32), F::AvgPool2dFuncOptions(s).stride(s)) > 0.5).to(torch::kFloat32);
  const torch::Tensor sp = (1 + stage2_similarity(a, tp, m)) / 2, sn = (1 + stage2_similarity(a, tn, m)) / 2;
  const torch::Tensor loss = torch::relu(1 - sp / (sn + torch::tensor(margin))).mean();
  return {loss, (sp > sn).to(torch::kFloat32).mean()};
}

// Ranking among many templates of one object (what stage 2 does at run time): the pairs
// come in render batches of 32 sharing an object, so within a block every anchor's own
// template must out-score the block's other templates, except those within 20 degrees of
// the anchor (near-duplicates, not negatives). InfoNCE over the block, temperature 0.05.
torch::Tensor ranking_loss(Networks& n, const PairSet& p, int64_t block, std::mt19937_64& rng, bool train) {
  const int64_t B = 32;
  const torch::Tensor ids = torch::arange(block * B, (block + 1) * B);
  std::vector<torch::Tensor> fa, ft;
  {
    torch::NoGradGuard ng;
    fa = n.backbone->forward(train ? augment(p.rgb1.index({ids}), rng) : normalize_input(p.rgb1.index({ids})));
    ft = n.backbone->forward(normalize_input(p.rgb2.index({ids})));
  }
  const int lv = nets::kStage2Level, s = nets::kLevelStride[lv];
  const torch::Tensor a = n.stage2->forward(fa[lv]), t = n.stage2->forward(ft[lv]);
  const torch::Tensor m = (F::avg_pool2d(p.mask1.index({ids}).to(torch::kFloat32), F::AvgPool2dFuncOptions(s).stride(s)) > 0.5).to(torch::kFloat32);
  const torch::Tensor sim = torch::einsum("bchw,dchw->bd", {a * m, t}) / m.sum({1, 2, 3}).clamp_min(1.0).unsqueeze(1);
  const torch::Tensor R1 = p.R1.index({ids}), R2 = p.R2.index({ids});
  const torch::Tensor tr = torch::einsum("bij,dij->bd", {R1, R2});  // trace(R1_b^T R2_d)
  const torch::Tensor close = torch::acos(((tr - 1) / 2).clamp(-1, 1)) < 20 * M_PI / 180;
  const torch::Tensor eye = torch::eye(B, torch::kBool);
  const torch::Tensor logits = (sim / 0.05).masked_fill(close & ~eye, -1e9);
  return F::cross_entropy(logits, torch::arange(B));
}

struct Stage3Batch {
  torch::Tensor out, mask, valid, u, v;
};
Stage3Batch stage3_forward(Networks& n, const PairSet& p, const torch::Tensor& ids, const torch::Tensor& diam,
                           std::mt19937_64& rng, bool train) {
  std::vector<torch::Tensor> fp, ft;
  {
    torch::NoGradGuard ng;
    fp = n.backbone->forward(train ? augment(p.rgb1.index({ids}), rng) : normalize_input(p.rgb1.index({ids})));
    ft = n.backbone->forward(normalize_input(p.rgb2.index({ids})));
  }
  Stage3Batch r;
  r.out = n.stage3->forward(fp, ft);
  torch::NoGradGuard ng;
  const torch::Tensor m1 = p.mask1.index({ids});
  const torch::Tensor mp = F::avg_pool2d(m1.to(torch::kFloat32), F::AvgPool2dFuncOptions(2).stride(2));
  r.mask = (mp >= 0.5).to(torch::kFloat32);
  auto [x1, v1] = cell_xyz(p.xyz1.index({ids}), m1, 2);
  const torch::Tensor x2 = p.xyz2.index({ids}).to(torch::kFloat32), v2 = p.mask2.index({ids}) > 0;
  auto [idx, dist] = nearest_cells(x1, x2, v2);  // B x 1024 -> template pixel index
  const torch::Tensor d = diam.index({p.obj.index({ids})}).reshape({-1, 1});
  r.valid = v1.reshape({v1.size(0), -1}) & (dist < 0.03 * d);
  r.u = idx % nets::kTemplateSize;
  r.v = idx.div(nets::kTemplateSize, "floor");
  return r;
}

torch::Tensor stage3_loss(const Stage3Batch& b) {
  const auto B = b.out.size(0);
  const int nb = nets::kStage3Bins;
  torch::Tensor loss = dice_loss(b.out.slice(1, 0, 1), b.mask);
  const torch::Tensor v = b.valid.reshape({-1});
  if (v.sum().item<int64_t>() == 0) return loss;
  const torch::Tensor lu = b.out.slice(1, 1, 1 + nb).reshape({B, nb, -1}).transpose(1, 2).reshape({-1, nb}).index({v});
  const torch::Tensor lv = b.out.slice(1, 1 + nb, 1 + 2 * nb).reshape({B, nb, -1}).transpose(1, 2).reshape({-1, nb}).index({v});
  return loss + F::cross_entropy(lu, b.u.reshape({-1}).index({v})) + F::cross_entropy(lv, b.v.reshape({-1}).index({v}));
}

void save_checkpoint(torch::nn::Module& m, torch::optim::Optimizer& opt, int step, int phase, const std::string& path) {
  torch::serialize::OutputArchive a;
  m.save(a);
  torch::serialize::OutputArchive oa;
  opt.save(oa);
  a.write("optimizer", oa);
  a.write("step", torch::tensor(int64_t(step)));
  a.write("phase", torch::tensor(int64_t(phase)));
  const std::string tmp = path + ".tmp";
  a.save_to(tmp);
  fs::rename(tmp, path);
}

// Module::load, except that tensors absent from the archive are listed in `missing`
// (dotted names) and left as they are.
void load_present(torch::nn::Module& m, torch::serialize::InputArchive& a, const std::string& path, std::vector<std::string>& missing) {
  torch::NoGradGuard ng;
  for (auto& p : m.named_parameters(/*recurse=*/false)) {
    torch::Tensor t;
    if (a.try_read(p.key(), t)) p.value().copy_(t);
    else missing.push_back(path + p.key());
  }
  for (auto& b : m.named_buffers(/*recurse=*/false)) {
    torch::Tensor t;
    if (a.try_read(b.key(), t, /*is_buffer=*/true)) b.value().copy_(t);
    else missing.push_back(path + b.key());
  }
  for (auto& c : m.named_children()) {
    torch::serialize::InputArchive ca;
    if (a.try_read(c.key(), ca)) load_present(*c.value(), ca, path + c.key() + ".", missing);
    else missing.push_back(path + c.key() + ".*");
  }
}

// Stage 1's backbone copy := the shared backbone.
void copy_shared_backbone(Networks& n) {
  torch::NoGradGuard ng;
  const auto src = n.backbone->named_parameters(), src_b = n.backbone->named_buffers();
  for (auto& p : n.stage1->backbone->named_parameters()) p.value().copy_(src[p.key()]);
  for (auto& b : n.stage1->backbone->named_buffers()) b.value().copy_(src_b[b.key()]);
}

// Loads a stage checkpoint and returns its step. A checkpoint of an earlier phase than
// `phase` (a stage trained in phases, e.g. stage 1's head, then its backbone copy) gives
// its weights but step 0 and no optimizer state: the new phase's schedule starts. A
// stage-1 checkpoint from before stage 1 had its own backbone loads too, as phase 1 with
// the copy starting from the shared backbone.
int load_checkpoint(torch::nn::Module& m, torch::optim::Optimizer* opt, const std::string& path, Networks* n = nullptr,
                    int phase = 0) {
  torch::serialize::InputArchive a;
  try {
    a.load_from(path);
    std::vector<std::string> missing;
    load_present(m, a, "", missing);
    const bool old_stage1 = n && &m == n->stage1.get() && missing == std::vector<std::string>{"backbone.*"};
    // A stage1m checkpoint from before stage 1 had its own extractor copy: a frozen run, so
    // the copy stays the pretrained network it was made from.
    const bool frozen_stage1m = n && &m == n->stage1m.get() && missing == std::vector<std::string>{"extractor.*"};
    if (!missing.empty() && !old_stage1 && !frozen_stage1m) throw std::runtime_error("no tensor '" + missing.front() + "'");
    if (old_stage1) {
      copy_shared_backbone(*n);
      std::printf("%s: no stage-1 backbone yet; it starts as a copy of the shared one\n", path.c_str());
    }
    torch::Tensor step, saved_phase = torch::tensor(int64_t(1));
    a.read("step", step);
    a.try_read("phase", saved_phase);
    if (old_stage1 || saved_phase.item<int64_t>() < phase) {
      std::printf("%s: phase %lld -> %d, the step count restarts\n", path.c_str(), (long long)saved_phase.item<int64_t>(), phase);
      return 0;
    }
    if (opt) {
      torch::serialize::InputArchive oa;
      a.read("optimizer", oa);
      opt->load(oa);
    }
    return int(step.item<int64_t>());
  } catch (const std::exception& e) {
    throw std::runtime_error("checkpoint '" + path + "' is unreadable (" + std::string(e.what()).substr(0, 200) +
                             "); delete it to restart that stage");
  }
}

torch::Tensor random_ids(int64_t n, int batch, std::mt19937_64& rng) {
  std::vector<int64_t> v(static_cast<size_t>(batch));
  for (auto& x : v) x = int64_t(rng() % uint64_t(n));
  return torch::tensor(v);
}

}  // namespace

void load_checkpoints(Networks& n, const std::string& run) {
  for (const char* st : {"backbone", "stage1", "stage1m", "stage2", "stage2m", "stage3"})
    if (fs::exists(checkpoint_path(run, st))) load_checkpoint(module_of(n, st), nullptr, checkpoint_path(run, st), &n);
}

std::string evaluate(Networks& n, Datasets& data, const std::string& stage) {
  torch::NoGradGuard ng;
  n.backbone->eval(), n.stage1->eval(), n.stage1m->eval(), n.stage2->eval(), n.stage3->eval(), n.cell_head->eval();
  std::mt19937_64 rng(7);
  std::ostringstream out;
  const int B = 32;
  if (stage == "backbone") {
    double acc_sum = 0, loss_sum = 0;
    int batches = 0;
    for (int64_t s = 0; s + B <= data.val_pairs.size(); s += B, ++batches) {
      double acc = 0;
      loss_sum += correspondence_loss(n, data.val_pairs, torch::arange(s, s + B), data.diameters, rng, &acc).item<double>();
      acc_sum += acc;
    }
    out << "val_loss=" << loss_sum / std::max(1, batches) << " val_cell_top1=" << acc_sum / std::max(1, batches);
  } else if (stage == "stage1" || stage == "stage1m") {
    const bool pre = stage == "stage1m";
    const auto desc = pre ? pretrained_descriptors(n, data.templates) : object_descriptors(n, data.templates);
    double tp = 0, fp = 0, fn = 0, loss = 0;
    int batches = 0;
    for (int64_t s = 0; s + 16 <= data.val_scenes.size(); s += 16, ++batches) {
      const torch::Tensor ids = torch::arange(s, s + 16);
      const auto b = pre ? stage1m_forward(n, data.val_scenes, desc, ids, rng, false) : stage1_forward(n, data.val_scenes, desc, ids, rng, false);
      loss += dice_loss(b.logits, b.target).item<double>();
      const torch::Tensor pred = b.logits > 0;
      const torch::Tensor gt = b.target > 0.5;
      tp += (pred & gt).sum().item<double>(), fp += (pred & ~gt).sum().item<double>(), fn += (~pred & gt).sum().item<double>();
    }
    out << "val_dice_loss=" << loss / std::max(1, batches) << " precision=" << tp / std::max(1.0, tp + fp)
        << " recall=" << tp / std::max(1.0, tp + fn) << " iou=" << tp / std::max(1.0, tp + fp + fn);
  } else if (stage == "stage2") {
    const auto groups = by_object(data.val_pairs, data.diameters.size(0));
    double acc = 0, loss = 0;
    int batches = 0;
    for (int64_t s = 0; s + B <= data.val_pairs.size(); s += B, ++batches) {
      const auto t = triplets(n, data.val_pairs, torch::arange(s, s + B), groups, rng, false);
      acc += t.accuracy.item<double>(), loss += t.loss.item<double>();
    }
    // Ranking top-1 within blocks of 32 templates of one object (near-duplicates allowed).
    double top1 = 0;
    const int64_t blocks = data.val_pairs.size() / 32;
    for (int64_t b = 0; b < blocks; ++b) {
      const torch::Tensor ids = torch::arange(b * 32, (b + 1) * 32);
      const auto fa = n.backbone->forward(normalize_input(data.val_pairs.rgb1.index({ids})));
      const auto ft = n.backbone->forward(normalize_input(data.val_pairs.rgb2.index({ids})));
      const int lv = nets::kStage2Level, st = nets::kLevelStride[lv];
      const torch::Tensor a = n.stage2->forward(fa[lv]), t = n.stage2->forward(ft[lv]);
      const torch::Tensor m = (F::avg_pool2d(data.val_pairs.mask1.index({ids}).to(torch::kFloat32), F::AvgPool2dFuncOptions(st).stride(st)) > 0.5).to(torch::kFloat32);
      const torch::Tensor sim = torch::einsum("bchw,dchw->bd", {a * m, t});
      const torch::Tensor R1 = data.val_pairs.R1.index({ids}), R2 = data.val_pairs.R2.index({ids});
      const torch::Tensor best = sim.argmax(1);
      const torch::Tensor tr = torch::einsum("bij,bij->b", {R1, R2.index({best})});
      top1 += (torch::acos(((tr - 1) / 2).clamp(-1, 1)) < 30 * M_PI / 180).to(torch::kFloat32).mean().item<double>();
    }
    out << "val_triplet_loss=" << loss / std::max(1, batches) << " triplet_accuracy=" << acc / std::max(1, batches)
        << " block_top1_within30=" << top1 / std::max<int64_t>(1, blocks);
  } else if (stage == "stage2m") {
    if (!n.mnv2) throw std::runtime_error("stage2m: needs the pretrained extractor (--pretrained)");
    if (data.val_cell_pairs.size() == 0) throw std::runtime_error("stage2m: no held-out box-framed pairs (data --val-cell-pairs)");
    EngineCells cells(n.pretrained_path);
    const CellBank bank = cell_bank(cells, data.val_cell_pairs, data.diameters.size(0), data.run_dir + "/val_cell_bank.pt");
    out << evaluate_cells(cells, *n.cell_head, data.val_cell_pairs, bank);
  } else if (stage == "stage3") {
    double within2 = 0, valid = 0, loss = 0;
    int batches = 0;
    for (int64_t s = 0; s + 16 <= data.val_pairs.size(); s += 16, ++batches) {
      const auto b = stage3_forward(n, data.val_pairs, torch::arange(s, s + 16), data.diameters, rng, false);
      loss += stage3_loss(b).item<double>();
      const int nb = nets::kStage3Bins;
      const auto Bn = b.out.size(0);
      const torch::Tensor pu = b.out.slice(1, 1, 1 + nb).argmax(1).reshape({Bn, -1});
      const torch::Tensor pv = b.out.slice(1, 1 + nb, 1 + 2 * nb).argmax(1).reshape({Bn, -1});
      const torch::Tensor err = ((pu - b.u).pow(2) + (pv - b.v).pow(2)).to(torch::kFloat32).sqrt();
      within2 += ((err <= 2) & b.valid).sum().item<double>(), valid += b.valid.sum().item<double>();
    }
    out << "val_loss=" << loss / std::max(1, batches) << " match_within_2px=" << within2 / std::max(1.0, valid);
  }
  return out.str();
}

int fit(Networks& n, Datasets& data, const FitOptions& o) {
  torch::nn::Module& m = module_of(n, o.stage);
  const int batch = o.batch > 0 ? o.batch : default_batch(o.stage);
  // Stage 1 fine-tunes its backbone copy at a tenth of the head's rate (o.backbone_lr_scale);
  // stage1m its extractor copy's blocks tune_from_block..12 (the last level tap) at that
  // rate, the rest of the copy frozen and left out of the optimiser. The blocks hold no
  // batch norm (folded at import), so what the engine runs is exactly what trained.
  const bool tune_extractor = o.stage == "stage1m" && o.tune_from_block >= 0;
  if (o.stage == "stage1m") {
    if (!n.stage1m->extractor) throw std::runtime_error("stage1m: no extractor copy (--pretrained)");
    const int last = *std::max_element(nets::kMobileNetV2LevelBlock.begin(), nets::kMobileNetV2LevelBlock.end());
    if (o.tune_from_block > last) throw std::runtime_error("--tune-from-block must be at most " + std::to_string(last));
    for (auto& p : n.stage1m->extractor->named_parameters()) {
      const int b = MobileNetV2Impl::block_of(p.key());
      p.value().set_requires_grad(tune_extractor && b >= o.tune_from_block && b <= last);
    }
  }
  std::vector<torch::Tensor> head, tuned;
  for (auto& p : m.named_parameters()) {
    const bool in_extractor = p.key().rfind("extractor.", 0) == 0;
    if (in_extractor && !p.value().requires_grad()) continue;
    (in_extractor || (o.stage == "stage1" && p.key().rfind("backbone.", 0) == 0) ? tuned : head).push_back(p.value());
  }
  std::vector<torch::optim::OptimizerParamGroup> param_groups{torch::optim::OptimizerParamGroup(head)};
  if (!tuned.empty()) param_groups.emplace_back(tuned, std::make_unique<torch::optim::AdamOptions>(o.lr * o.backbone_lr_scale));
  const std::vector<double> group_scale{1.0, o.backbone_lr_scale};
  torch::optim::Adam opt(param_groups, torch::optim::AdamOptions(o.lr));
  const std::string ckpt = checkpoint_path(o.run_dir, o.stage);
  int step = fs::exists(ckpt) ? load_checkpoint(m, &opt, ckpt, &n, o.phase) : 0;
  if (o.stage == "stage1" && !fs::exists(ckpt)) copy_shared_backbone(n);  // the copy starts as the shared backbone
  if (o.stage != "backbone" && o.stage != "stage1m" && o.stage != "stage2m" && !fs::exists(checkpoint_path(o.run_dir, "backbone")))
    throw std::runtime_error("stage '" + o.stage + "' trains on the frozen backbone: train the backbone first");
  if (step >= o.steps) {
    std::printf("%s: already at step %d of %d\n", o.stage.c_str(), step, o.steps);
    return step;
  }
  std::printf("%s: steps %d -> %d, batch %d\n", o.stage.c_str(), step, o.steps, batch);
  const int first_step = step;
  std::mt19937_64 rng(1000 + uint64_t(step));
  torch::manual_seed(uint64_t(step));
  std::vector<torch::Tensor> desc;
  if (o.stage == "stage1") desc = object_descriptors(n, data.templates);
  if (o.stage == "stage1m") desc = pretrained_descriptors(n, data.templates);  // refreshed below when the extractor is tuned
  const auto groups = by_object(data.pairs, data.diameters.size(0));
  CellBank cbank;
  QueryCells qcells;
  if (o.stage == "stage2m") {
    if (data.cell_pairs.size() < 32) throw std::runtime_error("stage2m: no box-framed pairs (data --cell-pairs)");
    EngineCells cells(n.pretrained_path);
    cbank = cell_bank(cells, data.cell_pairs, data.diameters.size(0), o.run_dir + "/cell_bank.pt");
    qcells = query_cells(cells, data.cell_pairs, 5, o.run_dir + "/crop_cells.pt");
  }
  std::ofstream log(o.run_dir + "/log_" + o.stage + ".tsv", std::ios::app);
  const Stopwatch t0;
  Stopwatch last_ckpt;
  double loss_acc = 0;
  int loss_n = 0;
  while (step < o.steps && t0.seconds() < o.minutes * 60) {
    // Step decay: x0.1 for the last 30 % of the steps.
    for (size_t g = 0; g < opt.param_groups().size(); ++g)
      static_cast<torch::optim::AdamOptions&>(opt.param_groups()[g].options())
          .lr(group_scale[g] * (step < 0.7 * o.steps ? o.lr : 0.1 * o.lr));
    n.backbone->train(o.stage == "backbone");
    m.train();
    // Stage 1's backbone keeps the batch-norm statistics it started with (the engine folds
    // them); its weights still learn.
    if (o.stage == "stage1") {
      n.stage1->backbone->eval();
      if (step % kDescriptorRefresh == 0 && step > 0) desc = object_descriptors(n, data.templates);
    }
    if (tune_extractor && step % kDescriptorRefresh == 0 && step > first_step) desc = pretrained_descriptors(n, data.templates);
    torch::Tensor loss;
    if (o.stage == "backbone") {
      loss = correspondence_loss(n, data.pairs, random_ids(data.pairs.size(), batch, rng), data.diameters, rng);
    } else if (o.stage == "stage1") {
      const auto b = stage1_forward(n, data.scenes, desc, random_ids(data.scenes.size(), batch, rng), rng, true,
                                    o.backbone_lr_scale > 0);
      loss = dice_loss(b.logits, b.target);
    } else if (o.stage == "stage1m") {
      // Dice for the shape, plus per-pixel cross-entropy so that background far from the
      // object is pushed below the estimator's 0.5 threshold too (absent targets: 10 %).
      const auto b = stage1m_forward(n, data.scenes, desc, random_ids(data.scenes.size(), batch, rng), rng, true, tune_extractor);
      loss = dice_loss(b.logits, b.target) + 0.5 * F::binary_cross_entropy_with_logits(b.logits, b.target);
    } else if (o.stage == "stage2") {
      // The paper's triplet loss plus the ranking among a block of templates.
      loss = triplets(n, data.pairs, random_ids(data.pairs.size(), batch, rng), groups, rng, true).loss;
      if (o.ranking_weight > 0)
        loss = loss + o.ranking_weight * ranking_loss(n, data.pairs, int64_t(rng() % uint64_t(data.pairs.size() / 32)), rng, true);
    } else if (o.stage == "stage2m") {
      // Half the crops masked (stage 1's mask as the estimator applies it), half with the background in.
      loss = torch::zeros({});
      for (int k = 0; k < batch; ++k)
        loss = loss + cells_loss(*n.cell_head, data.cell_pairs, qcells, cbank, int64_t(rng() % uint64_t(data.cell_pairs.size() / 32)), rng,
                                 0.5) / batch;
    } else if (o.stage == "stage3") {
      loss = stage3_loss(stage3_forward(n, data.pairs, random_ids(data.pairs.size(), batch, rng), data.diameters, rng, true));
    } else {
      throw std::runtime_error("unknown stage '" + o.stage + "'");
    }
    opt.zero_grad();
    loss.backward();
    opt.step();
    ++step;
    loss_acc += loss.item<double>(), ++loss_n;
    const bool last = step >= o.steps;
    if (step % 25 == 0 || last) {
      // Rate and time left over the steps of this run (a resumed run starts its clock anew).
      const double rate = (step - first_step) / std::max(1e-9, t0.seconds());
      std::printf("%s step %d/%d loss %.4f (%.1f s, %.2f steps/s, %s left)\n", o.stage.c_str(), step, o.steps, loss_acc / loss_n,
                  t0.seconds(), rate, osop::Progress::format_duration((o.steps - step) / std::max(1e-9, rate)).c_str());
      log << step << "\t" << loss_acc / loss_n << "\t" << t0.seconds() << "\n";
      log.flush();
      std::fflush(stdout);
      loss_acc = 0, loss_n = 0;
    }
    if (last_ckpt.seconds() > o.checkpoint_minutes * 60 || last || t0.seconds() >= o.minutes * 60) {
      save_checkpoint(m, opt, step, o.phase, ckpt);
      last_ckpt.restart();
    }
    if (step % o.eval_every == 0 || last) {
      const std::string e = evaluate(n, data, o.stage);
      std::printf("%s step %d held-out: %s\n", o.stage.c_str(), step, e.c_str());
      log << "#eval\t" << step << "\t" << e << "\n";
      log.flush();
    }
  }
  save_checkpoint(m, opt, step, o.phase, ckpt);
  return step;
}

}  // namespace osop::train
