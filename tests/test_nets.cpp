// The engine's networks against the trainer's: a stored input/output pair (written by
// `osop-train parity`) run through the exported weights. Every output must agree within
// 1e-3 of its range. By default the shipped assets/weights/{osop,parity}.safetensors;
// OSOP_NETS_WEIGHTS / OSOP_NETS_PARITY point elsewhere (the trainer's own parity ctest).
#include <cmath>
#include <cstdlib>
#include <random>
#include <filesystem>

#include "nets/arch.hpp"
#include "nets/backbone.hpp"
#include "nets/layers.hpp"
#include "nets/mobilenet_v2.hpp"
#include "nets/pretrained_cells.hpp"
#include "nets/stage1.hpp"
#include "nets/stage2.hpp"
#include "nets/stage3.hpp"
#include "vk/recorder.hpp"
#include "vk_fixture.hpp"

namespace osop::test {
namespace {

std::string path_from(const char* env, const char* fallback) {
  const char* e = std::getenv(env);
  return e && *e ? e : fallback;
}

class NetsTest : public VkTest {
 protected:
  void SetUp() override {
    VkTest::SetUp();
    const std::string wp = path_from("OSOP_NETS_WEIGHTS", OSOP_ASSETS "/weights/osop.safetensors");
    const std::string pp = path_from("OSOP_NETS_PARITY", OSOP_ASSETS "/weights/parity.safetensors");
    ASSERT_TRUE(std::filesystem::exists(wp)) << "missing weights " << wp;
    ASSERT_TRUE(std::filesystem::exists(pp)) << "missing parity pair " << pp;
    weights = nn::WeightFile::load(wp);
    pair = nn::WeightFile::load(pp);
  }
  const std::vector<float>& in(const std::string& name, const std::vector<int64_t>& shape) { return pair.get(name, shape); }
  // max |got - want| <= 1e-3 (max want - min want)
  void expect_close(const std::vector<float>& got, const std::vector<float>& want, const std::string& what) {
    ASSERT_EQ(got.size(), want.size()) << what;
    float lo = want[0], hi = want[0];
    double err = 0;
    for (size_t i = 0; i < want.size(); ++i) {
      lo = std::min(lo, want[i]), hi = std::max(hi, want[i]);
      err = std::max(err, double(std::abs(got[i] - want[i])));
    }
    const double range = std::max(1e-6, double(hi - lo));
    EXPECT_LE(err, 1e-3 * range) << what << ": max abs error " << err << " over a range of " << range;
    std::printf("%-24s max abs error %.3g, range %.3g (%.2g of it)\n", what.c_str(), err, range, err / range);
  }
  nets::Levels run_backbone(const nets::Backbone& bb, const std::vector<float>& rgb255, int h, int w, nn::Arena& arena,
                            const std::string& prefix) {
    const nn::Tensor& x = arena.tensor(prefix + "input", 3, h, w);
    nets::upload_chw(sched(), nets::normalized_chw(rgb255), x);
    vk::Recorder r = sched().record();
    const auto levels = bb.record(r, x, arena, prefix);
    sched().run(r);
    return levels;
  }
  nn::WeightFile weights, pair;
};

TEST_F(NetsTest, EngineMatchesTrainer) {
  const int T = nets::kTemplateSize, S = 128, N = nets::kStage1Templates;
  nets::Backbone bb(ctx(), sched(), weights), bb1(ctx(), sched(), weights, nets::kStage1BackbonePrefix);
  nn::Arena arena(ctx());
  // Stage 1's backbone on the scene.
  const auto levels = run_backbone(bb1, in("in.scene", {3, S, S}), S, S, arena, "scene.");
  for (int k = 0; k < nets::kLevels; ++k) {
    const int s = nets::kLevelStride[size_t(k)], d = nets::kLevelDim[size_t(k)];
    expect_close(nets::download_chw(sched(), *levels[size_t(k)]), in("out.scene_level" + std::to_string(k), {d, S / s, S / s}),
                 "backbone level " + std::to_string(k));
  }
  // Stage-1 descriptor vectors of the first templates.
  for (int i = 0; i < 4; ++i) {
    const auto& all = in("in.templates_rgb", {4, 3, T, T});
    const auto& masks = in("in.templates_mask", {4, 1, T, T});
    const std::vector<float> rgb(all.begin() + size_t(i) * 3 * T * T, all.begin() + size_t(i + 1) * 3 * T * T);
    const std::vector<float> mask(masks.begin() + size_t(i) * T * T, masks.begin() + size_t(i + 1) * T * T);
    const auto tl = run_backbone(bb1, rgb, T, T, arena, "templ.");
    const auto vec = nets::template_vectors(sched(), tl, mask, T, T);
    for (int k = 0; k < nets::kLevels; ++k) {
      const int d = nets::kLevelDim[size_t(k)];
      const auto& want = in("in.desc" + std::to_string(k), {N, d});
      expect_close(vec[size_t(k)], std::vector<float>(want.begin() + size_t(i) * d, want.begin() + size_t(i + 1) * d),
                   "descriptor t" + std::to_string(i) + " l" + std::to_string(k));
    }
  }
  // Stage 1: the mask of the scene given the descriptor grid.
  {
    nets::Stage1 s1(ctx(), sched(), weights);
    nets::Stage1Descriptor d;
    for (int k = 0; k < nets::kLevels; ++k) d.vectors[size_t(k)] = in("in.desc" + std::to_string(k), {N, nets::kLevelDim[size_t(k)]});
    nets::Stage1::Object obj(ctx(), sched(), s1, d);
    vk::Recorder r = sched().record();
    const nn::Tensor& mask = s1.record(r, levels, obj, arena);
    sched().run(r);
    // Probabilities far from 0.5 hide differences: compare the logits log(p / (1 - p)).
    const auto logits = [](std::vector<float> p) {
      for (auto& v : p) v = std::log(std::max(v, 1e-30f) / std::max(1.0f - v, 1e-7f));
      return p;
    };
    const auto got = nets::download_chw(sched(), mask);
    expect_close(got, in("out.stage1_mask", {1, S, S}), "stage 1 mask");
    expect_close(logits(got), logits(in("out.stage1_mask", {1, S, S})), "stage 1 logits");
  }
  const auto pl = run_backbone(bb, in("in.patch", {3, T, T}), T, T, arena, "patch.");
  const auto tl = run_backbone(bb, in("in.template", {3, T, T}), T, T, arena, "template.");
  // Stage 2: the patch's normalised cell descriptors (engine: cell-major rows).
  {
    nets::Stage2 s2(ctx(), sched(), weights);
    vk::Buffer out(ctx(), nets::kStage2VectorSize * 4, vk::MemoryUsage::Device, "s2");
    vk::Recorder r = sched().record();
    s2.record(r, pl, arena, out);
    sched().run(r);
    const auto rows = sched().download<float>(out, nets::kStage2VectorSize);
    const int C = nets::kStage2Cells, D = nets::kStage2Dim;
    std::vector<float> chw(rows.size());
    for (int p = 0; p < C * C; ++p)
      for (int c = 0; c < D; ++c) chw[size_t(c) * C * C + p] = rows[size_t(p) * D + c];
    expect_close(chw, in("out.stage2", {D, C, C}), "stage 2 descriptors");
  }
  // Stage 3: the head's logits.
  {
    nets::Stage3 s3(ctx(), sched(), weights);
    vk::Recorder r = sched().record();
    const nn::Tensor& out = s3.record(r, pl, tl, arena);
    sched().run(r);
    const int O = nets::kStage3OutSize;
    expect_close(nets::download_chw(sched(), out), in("out.stage3", {1 + 2 * nets::kStage3Bins, O, O}), "stage 3 logits");
  }
}

// Stage 1 on the pretrained extractor (weights "pretrained.stage1.*"): the engine's
// MobileNetV2 taps of the stored scene and templates, the descriptor vectors and the mask
// against the trainer's. The pair: assets/weights/parity_stage1m.safetensors (osop-train
// export-stage1m), or OSOP_NETS_PARITY_S1M (the trainer's random-init ctest).
TEST_F(NetsTest, PretrainedStage1MatchesTrainer) {
  ASSERT_TRUE(nets::Stage1::available(weights, nets::Stage1Features::Pretrained)) << "the weights hold no pretrained-feature stage 1";
  const std::string pp = path_from("OSOP_NETS_PARITY_S1M", OSOP_ASSETS "/weights/parity_stage1m.safetensors");
  const std::string mp = path_from("OSOP_MNV2_WEIGHTS", OSOP_ASSETS "/pretrained/mobilenet_v2_imagenet.safetensors");
  ASSERT_TRUE(std::filesystem::exists(pp)) << "missing parity pair " << pp;
  const nn::WeightFile p = nn::WeightFile::load(pp);
  // Stage 1's extractor: the pretrained one with the weights' tuned blocks, if any (the
  // random-init pair perturbs blocks 10-12, so the merge is checked too).
  const nets::MobileNetV2 mnv2(ctx(), sched(), nets::stage1_extractor_weights(nn::WeightFile::load(mp), weights));
  const int T = nets::kTemplateSize, S = 128, N = nets::kStage1Templates;
  const std::vector<int> taps(nets::kMobileNetV2LevelBlock.begin(), nets::kMobileNetV2LevelBlock.end());
  nn::Arena arena(ctx());
  const auto run = [&](const std::vector<float>& rgb255, int side, const std::string& prefix) {
    Image8 img{side, side, 3, std::vector<uint8_t>(size_t(side) * side * 3)};
    for (int c = 0; c < 3; ++c)
      for (int i = 0; i < side * side; ++i) img.pixels[size_t(i) * 3 + c] = uint8_t(std::lround(rgb255[size_t(c) * side * side + i]));
    const nn::Tensor& x = arena.tensor(prefix + "input", 3, side, side);
    nets::upload_chw(sched(), nets::MobileNetV2::input_chw(img), x);
    vk::Recorder r = sched().record();
    const auto t = mnv2.record(r, x, arena, taps, prefix);
    sched().run(r);
    return nets::Levels{t[0], t[1], t[2]};
  };
  const auto dim = [](int k) { return nets::stage1_level_dim(nets::Stage1Features::Pretrained, k); };
  for (int i = 0; i < 4; ++i) {
    const auto& all = p.get("in.templates_rgb", {4, 3, T, T});
    const auto& masks = p.get("in.templates_mask", {4, 1, T, T});
    const auto tl = run(std::vector<float>(all.begin() + size_t(i) * 3 * T * T, all.begin() + size_t(i + 1) * 3 * T * T), T, "templ.");
    const auto vec = nets::template_vectors(sched(), tl, std::vector<float>(masks.begin() + size_t(i) * T * T, masks.begin() + size_t(i + 1) * T * T), T, T);
    for (int k = 0; k < nets::kLevels; ++k) {
      const auto& want = p.get("in.pdesc" + std::to_string(k), {N, dim(k)});
      expect_close(vec[size_t(k)], std::vector<float>(want.begin() + size_t(i) * dim(k), want.begin() + size_t(i + 1) * dim(k)),
                   "pretrained descriptor t" + std::to_string(i) + " l" + std::to_string(k));
    }
  }
  const auto levels = run(p.get("in.scene", {3, S, S}), S, "scene.");
  nets::Stage1 s1(ctx(), sched(), weights, nets::Stage1Features::Pretrained);
  nets::Stage1Descriptor d;
  for (int k = 0; k < nets::kLevels; ++k) d.vectors[size_t(k)] = p.get("in.pdesc" + std::to_string(k), {N, dim(k)});
  nets::Stage1::Object obj(ctx(), sched(), s1, d);
  vk::Recorder r = sched().record();
  const nn::Tensor& mask = s1.record(r, levels, obj, arena);
  sched().run(r);
  // Probabilities near 0 or 1 hide differences (a trained stage 1 sees no object in this
  // procedural scene): the logits log(p / (1 - p)) too.
  const auto logits = [](std::vector<float> q) {
    for (auto& v : q) v = std::log(std::max(v, 1e-30f) / std::max(1.0f - v, 1e-7f));
    return q;
  };
  const auto got = nets::download_chw(sched(), mask);
  expect_close(got, p.get("out.stage1m_mask", {1, S, S}), "pretrained stage 1 mask");
  expect_close(logits(got), logits(p.get("out.stage1m_mask", {1, S, S})), "pretrained stage 1 logits");
}

TEST_F(NetsTest, MissingOrMisshapenTensorIsNamed) {
  nn::WeightFile w = weights;
  nn::WeightFile broken;
  for (const auto& [name, t] : w.tensors())
    if (name != "stage1.dec0.weight") broken.put(name, t.shape, t.values);
  try {
    nets::Stage1 s1(ctx(), sched(), broken);
    FAIL() << "a missing tensor was accepted";
  } catch (const nn::WeightError& e) {
    EXPECT_NE(std::string(e.what()).find("stage1.dec0.weight"), std::string::npos) << e.what();
  }
  broken.put("stage1.dec0.weight", {1, 2, 3, 3}, std::vector<float>(18, 0.f));
  try {
    nets::Stage1 s1(ctx(), sched(), broken);
    FAIL() << "a misshapen tensor was accepted";
  } catch (const nn::WeightError& e) {
    EXPECT_NE(std::string(e.what()).find("stage1.dec0.weight"), std::string::npos) << e.what();
  }
}

// Stage 1's extractor (osop-train fit --tune-from-block): the weights' tuned tensors
// ("pretrained.mnv2.*") replace the pretrained file's of the same name, the rest and the
// metadata stay; a tuned tensor with no counterpart, or another shape, is refused by name.
TEST(TunedExtractor, TunedTensorsReplaceThePretrainedOnes) {
  nn::WeightFile pretrained, weights;
  pretrained.put("mnv2.stem.weight", {2}, {1.f, 2.f});
  pretrained.put("mnv2.block12.dw.bias", {3}, {3.f, 4.f, 5.f});
  pretrained.metadata()["mnv2.dilated"] = "0";
  weights.put("pretrained.stage1.dec0.bias", {1}, {7.f});  // stage 1's head: not an extractor tensor
  EXPECT_FALSE(nets::has_tuned_extractor(weights));
  const nn::WeightFile same = nets::stage1_extractor_weights(pretrained, weights);
  EXPECT_EQ(same.tensors().size(), 2u);
  EXPECT_EQ(same.get("mnv2.block12.dw.bias", {3}), (std::vector<float>{3.f, 4.f, 5.f}));

  weights.put("pretrained.mnv2.block12.dw.bias", {3}, {-1.f, 0.5f, 9.f});
  EXPECT_TRUE(nets::has_tuned_extractor(weights));
  const nn::WeightFile tuned = nets::stage1_extractor_weights(pretrained, weights);
  EXPECT_EQ(tuned.tensors().size(), 2u);
  EXPECT_EQ(tuned.get("mnv2.block12.dw.bias", {3}), (std::vector<float>{-1.f, 0.5f, 9.f}));
  EXPECT_EQ(tuned.get("mnv2.stem.weight", {2}), (std::vector<float>{1.f, 2.f}));
  EXPECT_EQ(tuned.metadata().at("mnv2.dilated"), "0");

  const auto refused = [&](const nn::WeightFile& w, const std::string& name) {
    try {
      nets::stage1_extractor_weights(pretrained, w);
      ADD_FAILURE() << "accepted " << name;
    } catch (const nn::WeightError& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  };
  nn::WeightFile misshapen = weights;
  misshapen.put("pretrained.mnv2.block12.dw.bias", {4}, {0.f, 0.f, 0.f, 0.f});
  refused(misshapen, "pretrained.mnv2.block12.dw.bias");
  nn::WeightFile unknown = weights;
  unknown.put("pretrained.mnv2.block13.dw.bias", {3}, {0.f, 0.f, 0.f});
  refused(unknown, "pretrained.mnv2.block13.dw.bias");
}

// The pretrained MobileNetV2: the engine (nets/mobilenet_v2) and the trainer's libtorch
// module, both built from arch.hpp's table, on the same imported weights and inputs. The
// stored pair is assets/pretrained/parity.safetensors (osop-train parity-mobilenet);
// OSOP_MNV2_PARITY points at a fresh one (the trainer's ctest).
// Stage 2's descriptor masked on the device (mask_cells) equals the host reference: cells
// of every foreground share, the vector at an offset inside a larger buffer.
class MaskCells : public VkTest {};
TEST_F(MaskCells, DeviceMatchesHost) {
  const int T = nets::kTemplateSize, n = nets::kStage2VectorSize, offset = 37;
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-1, 1);
  std::vector<float> mask(size_t(T) * T), vec(static_cast<size_t>(n));
  for (int y = 0; y < T; ++y)
    for (int x = 0; x < T; ++x)  // a disc (cells inside, outside and across its edge) and noise
      mask[size_t(y) * T + x] = std::hypot(x - 30.0, y - 26.0) < 19 ? 1.0f : (x * 7 + y * 3) % 5 == 0 ? 0.9f : 0.0f;
  for (auto& v : vec) v = u(rng);
  std::vector<float> padded(size_t(n + offset + 11), 5.0f);
  std::copy(vec.begin(), vec.end(), padded.begin() + offset);
  vk::Buffer mb(ctx(), mask.size() * 4, vk::MemoryUsage::Device, "mask"), vb(ctx(), padded.size() * 4, vk::MemoryUsage::Device, "vec");
  sched().upload(mb, mask.data(), mask.size() * 4);
  sched().upload(vb, padded.data(), padded.size() * 4);
  vk::Recorder r = sched().record();
  nets::record_mask_stage2_vector(ctx(), r, mb, vb, offset);
  sched().run(r);
  const auto got = sched().download<float>(vb, padded.size());
  std::vector<float> want = vec;
  nets::mask_stage2_vector(want, mask);
  int zeroed = 0;
  for (int i = 0; i < n; ++i) {
    ASSERT_EQ(got[size_t(offset + i)], want[size_t(i)]) << "element " << i;
    zeroed += want[size_t(i)] == 0.0f;
  }
  EXPECT_GT(zeroed, n / 4) << "the mask must zero some cells";
  EXPECT_LT(zeroed, 3 * n / 4) << "and keep others";
  for (int i = 0; i < offset; ++i) EXPECT_EQ(got[size_t(i)], 5.0f) << "before the vector";
  for (size_t i = size_t(offset + n); i < got.size(); ++i) EXPECT_EQ(got[i], 5.0f) << "after the vector";
}

// Template-masked cells (nets::weight_cells): the dot product of an unweighted query with a
// weighted template is the coverage-weighted mean of the cells' cosines; a full mask and an
// empty one leave the template as it was.
TEST(TemplateMaskedCells, DotProductIsTheCoverWeightedMeanCosine) {
  const int C = 4, ch = 5, size = 16;  // 4 x 4 cells of 4 x 4 mask pixels
  std::mt19937 rng(7);
  std::normal_distribution<float> g;
  const auto unit_cells = [&] {  // as PretrainedCells::describe stores them: each cell unit / C
    std::vector<float> d(size_t(C) * C * ch);
    for (int c = 0; c < C * C; ++c) {
      double n = 0;
      for (int k = 0; k < ch; ++k) n += double(d[size_t(c * ch + k)] = g(rng)) * d[size_t(c * ch + k)];
      for (int k = 0; k < ch; ++k) d[size_t(c * ch + k)] = float(d[size_t(c * ch + k)] / (std::sqrt(n) * C));
    }
    return d;
  };
  const std::vector<float> q = unit_cells(), t = unit_cells();
  const auto dot = [](const std::vector<float>& a, const std::vector<float>& b) {
    double s = 0;
    for (size_t i = 0; i < a.size(); ++i) s += double(a[i]) * b[i];
    return s;
  };
  // The mask: the left half of the crop, and one pixel of the top-right cell.
  std::vector<uint8_t> mask(size_t(size) * size, 0);
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size / 2; ++x) mask[size_t(y) * size + x] = 255;
  mask[size_t(1) * size + 14] = 255;
  const std::vector<float> w = nets::mask_cell_coverage(mask.data(), size, C);
  ASSERT_EQ(w.size(), size_t(C * C));
  EXPECT_FLOAT_EQ(w[0], 1.0f);
  EXPECT_FLOAT_EQ(w[3], 1.0f / 16) << "one pixel of the top-right cell's 16";
  EXPECT_FLOAT_EQ(w[7], 0.0f);
  double num = 0, den = 0;
  for (int c = 0; c < C * C; ++c) {
    double cs = 0;
    for (int k = 0; k < ch; ++k) cs += double(q[size_t(c * ch + k)]) * t[size_t(c * ch + k)] * C * C;  // the cell's cosine
    num += w[size_t(c)] * cs, den += w[size_t(c)];
  }
  std::vector<float> tw = t;
  nets::weight_cells(tw.data(), w, ch, C);
  EXPECT_NEAR(dot(q, tw), num / den, 1e-6);
  EXPECT_GT(std::abs(dot(q, tw) - dot(q, t)), 1e-3) << "the weighting must change the score";
  for (float full : {1.0f, 0.0f}) {  // uniform cover, and none: the template unchanged
    std::vector<float> tu = t;
    nets::weight_cells(tu.data(), std::vector<float>(size_t(C * C), full), ch, C);
    for (size_t i = 0; i < t.size(); ++i) ASSERT_NEAR(tu[i], t[i], 1e-7) << "cover " << full << ", element " << i;
  }
  EXPECT_THROW(nets::weight_cells(tw.data(), std::vector<float>(3, 1.0f), ch, C), std::exception);
  EXPECT_THROW(nets::mask_cell_coverage(mask.data(), 3, C), std::exception);
}

// The cache's int8 cells (nets::quantize_cells): every component within half a step of
// its cell's scale (max |v| / 127), the largest exact, a zero cell zero, and the dot
// products between descriptors (stage 2's scores) within a few 1e-3 of the float ones.
TEST(QuantizedCells, WithinHalfAStepPerComponent) {
  const int cells = 6, ch = 32;
  std::mt19937 rng(3);
  std::normal_distribution<float> g;
  std::vector<float> a(size_t(cells) * ch), b(a.size());
  for (float& v : a) v = g(rng) * 0.05f;
  for (float& v : b) v = g(rng) * 0.05f;
  for (int k = 0; k < ch; ++k) a[size_t(2 * ch + k)] = 0.0f;  // an empty cell
  const nets::QuantizedCells qa = nets::quantize_cells(a, ch);
  ASSERT_EQ(qa.scale.size(), size_t(cells));
  const std::vector<float> da = nets::dequantize_cells(qa, ch);
  for (int c = 0; c < cells; ++c) {
    float m = 0;
    for (int k = 0; k < ch; ++k) m = std::max(m, std::abs(a[size_t(c * ch + k)]));
    for (int k = 0; k < ch; ++k) {
      const size_t i = size_t(c * ch + k);
      ASSERT_EQ(qa.q[i], std::nearbyint(qa.q[i]));
      ASSERT_LE(std::abs(qa.q[i]), 127.0f);
      ASSERT_LE(std::abs(da[i] - a[i]), 0.5f * qa.scale[size_t(c)] * 1.0001f) << "cell " << c << ", component " << k;
      if (std::abs(a[i]) == m) {
        EXPECT_NEAR(da[i], a[i], 1e-6f * m + 1e-12f) << "the largest component is exact";
      }
    }
  }
  for (int k = 0; k < ch; ++k) EXPECT_EQ(da[size_t(2 * ch + k)], 0.0f);
  const std::vector<float> db = nets::dequantize_cells(nets::quantize_cells(b, ch), ch);
  double exact = 0, quant = 0, na = 0, nb = 0;
  for (size_t i = 0; i < a.size(); ++i) exact += double(a[i]) * b[i], quant += double(da[i]) * db[i], na += double(a[i]) * a[i], nb += double(b[i]) * b[i];
  EXPECT_NEAR(quant / std::sqrt(na * nb), exact / std::sqrt(na * nb), 3e-3);
  EXPECT_THROW(nets::quantize_cells(std::vector<float>(33), ch), std::exception);
  EXPECT_THROW(nets::dequantize_cells({std::vector<float>(64), std::vector<float>(3)}, ch), std::exception);
}

class MobileNetV2Parity : public VkTest {};

TEST_F(MobileNetV2Parity, EngineMatchesTrainer) {
  const std::string wp = OSOP_ASSETS "/pretrained/mobilenet_v2_imagenet.safetensors";
  const std::string pp = path_from("OSOP_MNV2_PARITY", OSOP_ASSETS "/pretrained/parity.safetensors");
  ASSERT_TRUE(std::filesystem::exists(wp) && std::filesystem::exists(pp)) << "missing " << wp << " or " << pp;
  const nn::WeightFile w = nn::WeightFile::load(wp), pair = nn::WeightFile::load(pp);
  vk::Context& ctx = this->ctx();
  vk::Scheduler& sched = this->sched();
  nets::MobileNetV2 net(ctx, sched, w);
  nn::Arena arena(ctx);
  const std::vector<int> taps(nets::kMobileNetV2LevelBlock.begin(), nets::kMobileNetV2LevelBlock.end());
  for (const auto& [h, wd] : {std::pair{128, 128}, std::pair{67, 45}}) {
    const std::string key = std::to_string(h) + "x" + std::to_string(wd);
    const nn::Tensor& x = arena.tensor("x" + key, 3, h, wd);
    nets::upload_chw(sched, pair.get("in." + key, {3, h, wd}), x);
    vk::Recorder rec = sched.record();
    const auto levels = net.record(rec, x, arena, taps, key + ".");
    sched.run(rec);
    for (size_t k = 0; k < taps.size(); ++k) {
      const int st = nets::kMobileNetV2LevelStride[k], c = nets::kMobileNetV2LevelDim[k];
      const auto& want = pair.get("out." + key + ".block" + std::to_string(taps[k]), {c, (h + st - 1) / st, (wd + st - 1) / st});
      const auto got = nets::download_chw(sched, *levels[k]);
      ASSERT_EQ(got.size(), want.size());
      double err = 0, lo = want[0], hi = want[0];
      for (size_t i = 0; i < want.size(); ++i) err = std::max(err, double(std::abs(got[i] - want[i]))), lo = std::min(lo, double(want[i])), hi = std::max(hi, double(want[i]));
      EXPECT_LE(err, 1e-4 * (hi - lo)) << key << " block " << taps[k];
      std::printf("MobileNetV2 %s block %d: max abs error %.3g over a range of %.3g\n", key.c_str(), taps[k], err, hi - lo);
    }
  }
}

}  // namespace
}  // namespace osop::test
