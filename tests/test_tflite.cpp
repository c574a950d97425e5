// The TFLite import: the reader's refusals (hand-built FlatBuffers, truncated and
// byte-flipped copies of the real files), the operators MobileNetV2 needs against double
// references on odd sizes (depthwise, TF SAME padding, ReLU6), and the pretrained files
// end to end: ImageNet top-1 on the check photos and DeepLab's dog mask.
#include <flatbuffers/flatbuffers.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>

#include "nets/arch.hpp"
#include "nets/layers.hpp"
#include "nets/mobilenet_v2.hpp"
#include "nets/tflite_net.hpp"
#include "nn/conv2d.hpp"
#include "nn/tflite.hpp"
#include "vk/error.hpp"
#include "vk/recorder.hpp"
#include "tflite_tiny_model.hpp"
#include "vk_fixture.hpp"

namespace osop::test {
namespace {

namespace tfl = nn::tflite;
const std::string kPretrained = std::string(OSOP_SHARED_DATA) + "/pretrained/";

#define SKIP_WITHOUT_PRETRAINED()                                                                     \
  if (!std::filesystem::exists(kPretrained + "mobilenet_v2_1.0_224_quant.tflite"))                    \
  GTEST_SKIP() << "no pretrained networks in " << kPretrained << " (../shared/data absent): skipped"

class TfliteTest : public VkTest {};

// ---- operators against double references ------------------------------------------------

using A = nn::ConvShape::Activation;


std::vector<float> random_values(size_t n, uint32_t seed, float lo, float hi) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(lo, hi);
  std::vector<float> v(n);
  for (float& x : v) x = u(rng);
  return v;
}

double max_error(const std::vector<float>& got, const std::vector<double>& want) {
  double e = 0;
  for (size_t i = 0; i < got.size(); ++i) e = std::max(e, std::abs(got[i] - want[i]));
  return e;
}

struct DwCase {
  int c, h, w, k, stride, dilation;
  bool same;   // TF SAME; else VALID (or explicit pads below)
  int pad;     // explicit symmetric pad when >= 0 (and !same)
  A act;
};

TEST_F(TfliteTest, DepthwiseMatchesDoubleReference) {
  const std::vector<DwCase> cases = {
      {5, 13, 17, 3, 1, 1, true, -1, A::ReLU6},  {7, 16, 12, 3, 2, 1, true, -1, A::ReLU6},  // even size, stride 2: pad 0 top, 1 bottom
      {9, 15, 11, 3, 2, 1, true, -1, A::None},   {6, 19, 21, 3, 1, 2, true, -1, A::ReLU6},  // odd stride 2; dilation 2
      {3, 9, 10, 3, 1, 1, false, -1, A::None},   {11, 14, 9, 3, 2, 1, false, -1, A::ReLU},  // VALID
      {4, 12, 13, 5, 1, 1, false, 2, A::ReLU6},  {1, 3, 3, 3, 1, 1, true, -1, A::None},     // 5x5 explicit pad; tiny
  };
  for (const DwCase& d : cases) {
    nn::ConvShape s;
    s.in_c = s.out_c = s.groups = d.c, s.kh = s.kw = d.k, s.stride_y = s.stride_x = d.stride;
    s.dilation_y = s.dilation_x = d.dilation, s.tf_same = d.same, s.activation = d.act;
    if (d.pad >= 0) s.pad_y = s.pad_x = d.pad;
    const auto x = random_values(size_t(d.c) * d.h * d.w, 11u + d.c, -2.f, 2.f);
    const auto w = random_values(size_t(d.c) * d.k * d.k, 23u + d.h, -1.f, 1.f), b = random_values(size_t(d.c), 5u, -1.f, 1.f);
    const int oh = s.out_h(d.h), ow = s.out_w(d.w);
    if (d.same) {
      EXPECT_EQ(oh, (d.h + d.stride - 1) / d.stride);
    }
    nn::DepthwiseConv2d dw(ctx(), sched(), s, w, b);
    nn::Tensor tx = nn::make_tensor(ctx(), d.c, d.h, d.w), ty = nn::make_tensor(ctx(), d.c, oh, ow);
    nets::upload_chw(sched(), x, tx);
    vk::Recorder rec = sched().record();
    dw.record(rec, tx, ty);
    sched().run(rec);
    const auto got = nets::download_chw(sched(), ty);
    EXPECT_LT(max_error(got, conv_reference(x, d.c, d.h, d.w, s, w, b)), 1e-5) << d.c << "x" << d.h << "x" << d.w << " k" << d.k << " s" << d.stride;
  }
}

TEST_F(TfliteTest, Conv2dTfSamePaddingAndRelu6) {
  // The extra row / column of TF SAME goes at the bottom / right: stride 2 on an even size
  // pads nothing above. 1x1 pointwise (the GEMM-shaped bulk of MobileNetV2) too.
  struct C { int ic, oc, h, w, k, stride; A act; };
  for (const C& c : {C{3, 9, 16, 14, 3, 2, A::ReLU6}, C{5, 7, 15, 13, 3, 2, A::ReLU6}, C{17, 6, 11, 9, 1, 1, A::None},
                     C{6, 13, 10, 12, 3, 1, A::ReLU6},
                     // fewer pixels than lanes (the lanes then take output channels): a
                     // fully connected layer on a 1x1 map, and a 3x3 window on a 2x3 map
                     C{37, 29, 1, 1, 1, 1, A::ReLU6}, C{9, 21, 2, 3, 3, 1, A::None}}) {
    nn::ConvShape s;
    s.in_c = c.ic, s.out_c = c.oc, s.kh = s.kw = c.k, s.stride_y = s.stride_x = c.stride, s.tf_same = true, s.activation = c.act;
    const auto x = random_values(size_t(c.ic) * c.h * c.w, 3u + c.h, -2.f, 2.f);
    const auto w = random_values(size_t(c.oc) * c.ic * c.k * c.k, 7u + c.w, -1.f, 1.f), b = random_values(size_t(c.oc), 9u, -1.f, 1.f);
    const nn::ConvShape::Pads p = s.pads(c.h, c.w);
    if (c.k == 3 && c.stride == 2 && c.h % 2 == 0) {
      EXPECT_EQ(p.top, 0);
      EXPECT_EQ(p.bottom, 1);
    }
    nn::Conv2d conv(ctx(), sched(), s, w, b);
    nn::Tensor tx = nn::make_tensor(ctx(), c.ic, c.h, c.w), ty = nn::make_tensor(ctx(), c.oc, s.out_h(c.h), s.out_w(c.w));
    nets::upload_chw(sched(), x, tx);
    vk::Recorder rec = sched().record();
    conv.record(rec, tx, ty);
    sched().run(rec);
    EXPECT_LT(max_error(nets::download_chw(sched(), ty), conv_reference(x, c.ic, c.h, c.w, s, w, b)), 1e-4) << c.ic << "->" << c.oc;
  }
}

TEST_F(TfliteTest, BatchedConvolutionsEqualOneImageAtATime) {
  // Three images stacked along the height run in one dispatch; each must equal its own
  // double reference (no window may reach into the neighbouring image).
  const int B = 3, c = 6, h = 11, w = 9;
  for (const bool depthwise : {false, true})
    for (const int stride : {1, 2}) {
      nn::ConvShape s;
      s.in_c = c, s.out_c = depthwise ? c : 10, s.groups = depthwise ? c : 1, s.kh = s.kw = 3, s.stride_y = s.stride_x = stride;
      s.tf_same = true, s.activation = A::ReLU6;
      const auto x = random_values(size_t(c) * h * B * w, 31u + stride, -2.f, 2.f);
      const auto wt = random_values(size_t(s.out_c) * (c / s.groups) * 9, 37u, -1.f, 1.f), b = random_values(size_t(s.out_c), 41u, -1.f, 1.f);
      const int oh = s.out_h(h), ow = s.out_w(w);
      nn::Tensor tx = nn::make_tensor(ctx(), c, h * B, w), ty = nn::make_tensor(ctx(), s.out_c, oh * B, ow);
      nets::upload_chw(sched(), x, tx);
      vk::Recorder rec = sched().record();
      std::unique_ptr<nn::Conv2d> conv;
      std::unique_ptr<nn::DepthwiseConv2d> dw;
      if (depthwise) dw = std::make_unique<nn::DepthwiseConv2d>(ctx(), sched(), s, wt, b), dw->record(rec, tx, ty, B);
      else conv = std::make_unique<nn::Conv2d>(ctx(), sched(), s, wt, b), conv->record(rec, tx, ty, B);
      sched().run(rec);
      const auto got = nets::download_chw(sched(), ty);
      for (int n = 0; n < B; ++n) {
        std::vector<float> xn(size_t(c) * h * w), gn(size_t(s.out_c) * oh * ow);
        for (int ch = 0; ch < c; ++ch) std::copy_n(x.begin() + long((size_t(ch) * h * B + size_t(n) * h) * w), size_t(h) * w, xn.begin() + long(size_t(ch) * h * w));
        for (int ch = 0; ch < s.out_c; ++ch)
          std::copy_n(got.begin() + long((size_t(ch) * oh * B + size_t(n) * oh) * ow), size_t(oh) * ow, gn.begin() + long(size_t(ch) * oh * ow));
        EXPECT_LT(max_error(gn, conv_reference(xn, c, h, w, s, wt, b)), 1e-4) << (depthwise ? "depthwise" : "conv") << " stride " << stride << " image " << n;
      }
    }
}

// ---- the reader's refusals, on hand-built FlatBuffers ------------------------------------

std::string parse_error(const TinyModel& m) {
  const auto bytes = m.bytes();
  try {
    tfl::parse(bytes.data(), bytes.size(), "tiny.tflite");
  } catch (const tfl::Error& e) {
    return e.what();
  }
  return "";
}

TEST(TfliteReader, HandBuiltModelLoadsAndRuns) {
  const auto bytes = TinyModel{}.bytes();
  const tfl::Model m = tfl::parse(bytes.data(), bytes.size(), "tiny.tflite");
  ASSERT_EQ(m.ops.size(), 1u);
  EXPECT_EQ(m.ops[0].code, tfl::OpCode::Relu);
  EXPECT_EQ(m.tensors[0].shape, (std::vector<int>{1, 4, 4, 3}));
}

// A model whose bytes start at 4 mod 8 in memory puts its int64 zero points at 4 mod 8:
// read byte-wise they come out right; a typed load there was undefined behaviour, which
// the sanitizer pass reports (found by fuzz_tflite).
TEST(TfliteReader, MisalignedInt64VectorsAreReadByteWise) {
  TinyModel q;
  q.scales = {0.5f, 0.25f, 0.125f};
  const auto bytes = q.bytes();
  std::vector<uint64_t> storage(bytes.size() / 8 + 2);
  uint8_t* shifted = reinterpret_cast<uint8_t*>(storage.data()) + 4;
  std::memcpy(shifted, bytes.data(), bytes.size());
  const tfl::Model m = tfl::parse(shifted, bytes.size(), "shifted.tflite");
  EXPECT_EQ(m.tensors[0].quant.scale, (std::vector<float>{0.5f, 0.25f, 0.125f}));
  EXPECT_EQ(m.tensors[0].quant.zero_point, (std::vector<int64_t>{0, 0, 0}));
}

TEST(TfliteReader, RefusalsNameTheOperatorOrTensor) {
  TinyModel unknown_op;
  unknown_op.op_code = 99;  // SQUARED_DIFFERENCE
  EXPECT_NE(parse_error(unknown_op).find("operator 0: builtin operator 99 is not an operator osop runs"), std::string::npos)
      << parse_error(unknown_op);
  TinyModel string_tensor;
  string_tensor.type = 5;
  EXPECT_NE(parse_error(string_tensor).find("tensor 0 'x': tensor type STRING"), std::string::npos) << parse_error(string_tensor);
  TinyModel bad_scales;
  bad_scales.type = 3, bad_scales.scales = {0.1f, 0.2f};  // 2 scales along an axis of 3
  EXPECT_NE(parse_error(bad_scales).find("tensor 0 'x': 2 per-channel scales do not match quantized dimension 3"), std::string::npos)
      << parse_error(bad_scales);
  TinyModel negative_scale;
  negative_scale.type = 3, negative_scale.scales = {-1.f};
  EXPECT_NE(parse_error(negative_scale).find("quantization scale"), std::string::npos) << parse_error(negative_scale);
  TinyModel bad_index;
  bad_index.input_index = 7;
  EXPECT_NE(parse_error(bad_index).find("operator 0 (RELU): tensor index 7 out of range (2 tensors)"), std::string::npos)
      << parse_error(bad_index);
  const std::vector<uint8_t> not_tflite(64, 7);
  EXPECT_THROW(tfl::parse(not_tflite.data(), not_tflite.size(), "junk"), tfl::Error);
  EXPECT_THROW(tfl::load("/no/such/model.tflite"), tfl::Error);
}

std::vector<uint8_t> read_file(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

// Parses `bytes`, and builds the engine graph when it parses: either step may refuse with
// an error; neither may crash. Returns 0 parsed and built, 1 refused by the reader, 2 by
// the graph builder.
int load_outcome(vk::Context& ctx, vk::Scheduler& sched, const std::vector<uint8_t>& bytes) {
  tfl::Model m;
  try {
    m = tfl::parse(bytes.data(), bytes.size(), "corrupt.tflite");
  } catch (const tfl::Error&) {
    return 1;
  }
  try {
    nets::TfliteNet net(ctx, sched, m);
  } catch (const tfl::Error&) {
    return 2;
  } catch (const vk::Error&) {
    return 2;
  }
  return 0;
}

TEST_F(TfliteTest, TruncatedAndByteFlippedFilesNeverCrash) {
  SKIP_WITHOUT_PRETRAINED();
  const auto good = read_file(kPretrained + "mobilenet_v2_1.0_224_quant.tflite");
  int counts[3] = {0, 0, 0};
  // Truncations: the reader must refuse every one that cuts into the FlatBuffer. (This
  // file carries a ZIP of its labels after the FlatBuffer — TFLite metadata — so cutting
  // its last byte leaves the model whole: that copy loads, with every operator.)
  for (size_t len : {size_t(0), size_t(3), size_t(7), size_t(100), size_t(4096), good.size() / 3, good.size() / 2, good.size() * 9 / 10}) {
    const std::vector<uint8_t> cut(good.begin(), good.begin() + long(len));
    EXPECT_EQ(load_outcome(ctx(), sched(), cut), 1) << "truncated to " << len << " bytes";
  }
  const std::vector<uint8_t> tail_cut(good.begin(), good.end() - 1);
  EXPECT_EQ(tfl::parse(tail_cut.data(), tail_cut.size(), "cut").ops.size(), 66u);
  // Byte flips anywhere, a few at a time: refused or loaded, never a crash.
  std::mt19937 rng(2026);
  std::uniform_int_distribution<size_t> pos(0, good.size() - 1);
  std::uniform_int_distribution<int> byte(0, 255), count(1, 8);
  for (int trial = 0; trial < 60; ++trial) {
    std::vector<uint8_t> bad = good;
    for (int k = count(rng); k > 0; --k) bad[pos(rng)] = uint8_t(byte(rng));
    ++counts[load_outcome(ctx(), sched(), bad)];
  }
  // Flips in the header region (the tables, not the weights) are refused more often.
  for (int trial = 0; trial < 60; ++trial) {
    std::vector<uint8_t> bad = good;
    std::uniform_int_distribution<size_t> head(0, 4095);
    for (int k = count(rng); k > 0; --k) bad[head(rng)] = uint8_t(byte(rng));
    ++counts[load_outcome(ctx(), sched(), bad)];
  }
  std::printf("byte flips: %d loaded, %d refused by the reader, %d by the graph builder\n", counts[0], counts[1], counts[2]);
  EXPECT_EQ(counts[0] + counts[1] + counts[2], 120);
}

// ---- the pretrained files end to end ------------------------------------------------------

struct Check {
  const char* image;
  int top1;           // ImageNet class (1001-way, 0 = background)
  double reference;   // the reference runtime's top-1 probability (pretrained/README.md)
};

void classify(vk::Context& ctx, vk::Scheduler& sched, const std::string& file, const std::vector<Check>& checks) {
  const tfl::Model m = tfl::load(kPretrained + file);
  nets::TfliteNet net(ctx, sched, m);
  nn::Arena arena(ctx);
  const nn::Tensor& x = arena.tensor("input", 3, net.input_height(), net.input_width());
  for (const Check& c : checks) {
    const Image8 img = resize_bilinear_pil(read_image8(kPretrained + c.image, 3), net.input_width(), net.input_height());
    nets::upload_chw(sched, net.input_from_rgb(img), x);
    vk::Recorder rec = sched.record();
    const auto outs = net.record(rec, x, arena);
    sched.run(rec);
    const auto p = nets::download_chw(sched, *outs[0]);
    ASSERT_EQ(p.size(), 1001u);
    const int top = int(std::max_element(p.begin(), p.end()) - p.begin());
    EXPECT_EQ(top, c.top1) << file << " " << c.image;
    EXPECT_NEAR(p[size_t(top)], c.reference, 0.06) << file << " " << c.image;
    std::printf("%s %s: class %d p %.4f (reference %.3f)\n", file.c_str(), c.image, top, p[size_t(top)], c.reference);
  }
}

TEST_F(TfliteTest, ImageNetUint8PerTensorTop1) {
  SKIP_WITHOUT_PRETRAINED();
  classify(ctx(), sched(), "mobilenet_v2_1.0_224_quant.tflite", {{"cat.bmp", 286, 0.773}, {"grace_hopper.bmp", 653, 0.926}, {"bird.bmp", 20, 0.984}});
}

TEST_F(TfliteTest, ImageNetInt8PerChannelTop1) {
  SKIP_WITHOUT_PRETRAINED();
  classify(ctx(), sched(), "tf2_mobilenet_v2_1.0_224_ptq.tflite", {{"cat.bmp", 286, 0.613}, {"grace_hopper.bmp", 653, 0.730}, {"bird.bmp", 20, 0.797}});
}

TEST_F(TfliteTest, DeepLabDogMask) {
  SKIP_WITHOUT_PRETRAINED();
  const tfl::Model m = tfl::load(kPretrained + "deeplabv3_mnv2_pascal_quant.tflite");
  nets::TfliteNet net(ctx(), sched(), m);
  const Image8 dog = read_image8(kPretrained + "dog_segmentation.bmp", 3);
  const Image8 in = resize_bilinear_pil(dog, net.input_width(), net.input_height());
  nn::Arena arena(ctx());
  const nn::Tensor& x = arena.tensor("input", 3, net.input_height(), net.input_width());
  nets::upload_chw(sched(), net.input_from_rgb(in), x);
  vk::Recorder rec = sched().record();
  const auto outs = net.record(rec, x, arena);
  sched().run(rec);
  const auto label = nets::download_chw(sched(), *outs[0]);  // class per pixel at 513 x 513
  ASSERT_EQ(label.size(), size_t(513) * 513);
  // The trimap: 0 the dog, 1 background, 2 its boundary (left out of the score). The
  // prediction at the mask's 128 x 128 grid: the nearest 513-grid pixel.
  const Image8 trimap = read_image8(kPretrained + "dog_segmentation_mask.bmp", 1);
  int inter = 0, uni = 0;
  for (int y = 0; y < trimap.height; ++y)
    for (int xx = 0; xx < trimap.width; ++xx) {
      const int t = trimap.at(xx, y)[0];
      if (t == 2) continue;
      const int sy = std::min(512, int((y + 0.5) * 513.0 / trimap.height)), sx = std::min(512, int((xx + 0.5) * 513.0 / trimap.width));
      const bool pred = label[size_t(sy) * 513 + sx] == 12.0f;  // PASCAL VOC "dog"
      const bool gt = t == 0;
      inter += pred && gt, uni += pred || gt;
    }
  const double iou = double(inter) / std::max(1, uni);
  std::printf("DeepLab dog IoU %.4f (%d / %d)\n", iou, inter, uni);
  EXPECT_GE(iou, 0.85);
}

// The architecture-table network (nets/arch.hpp, weights imported from the file) against
// the file's own graph, at OSOP's levels: the same values. Then at other input sizes.
void mobilenet_parity(vk::Context& ctx, vk::Scheduler& sched, const std::string& file, bool dilated) {
  const tfl::Model m = tfl::load(kPretrained + file);
  std::vector<int> outputs;
  const nn::WeightFile w = nets::import_mobilenet_v2(m, 17, &outputs);
  ASSERT_EQ(outputs.size(), 17u);
  nets::MobileNetV2 net(ctx, sched, w);
  EXPECT_EQ(net.blocks(), 17);
  EXPECT_EQ(net.dilated(), dilated);
  const std::vector<int> taps{nets::kMobileNetV2LevelBlock[0], nets::kMobileNetV2LevelBlock[1], nets::kMobileNetV2LevelBlock[2], 16};
  std::vector<int> keep;
  int last_op = 0;
  for (int b : taps) keep.push_back(outputs[size_t(b)]);
  for (const auto& op : m.ops)
    if (op.outputs[0] == keep.back()) last_op = op.index;
  nets::TfliteNet ref(ctx, sched, m, last_op, keep);
  const Image8 img = resize_bilinear_pil(read_image8(kPretrained + "cat.bmp", 3), ref.input_width(), ref.input_height());
  nn::Arena arena(ctx);
  const nn::Tensor& x_ref = arena.tensor("x_ref", 3, ref.input_height(), ref.input_width());
  nets::upload_chw(sched, ref.input_from_rgb(img), x_ref);  // the same input for both
  vk::Recorder rec = sched.record();
  const auto a = ref.record(rec, x_ref, arena);
  const auto b = net.record(rec, x_ref, arena, taps);
  sched.run(rec);
  for (size_t k = 0; k < taps.size(); ++k) {
    ASSERT_EQ(a[k]->shape(), b[k]->shape());
    const auto va = nets::download_chw(sched, *a[k]), vb = nets::download_chw(sched, *b[k]);
    double err = 0, mag = 0;
    for (size_t i = 0; i < va.size(); ++i) err = std::max(err, double(std::abs(va[i] - vb[i]))), mag = std::max(mag, double(std::abs(va[i])));
    EXPECT_LT(err, 1e-4 * mag) << file << " block " << taps[k] << " (" << a[k]->shape() << ")";
  }
  // Any input size: TF SAME padding follows it (ceil(size / stride) at every level).
  for (const auto& [h, wd] : {std::pair{128, 96}, std::pair{67, 45}}) {
    const nn::Tensor& xs = arena.tensor("xs", 3, h, wd);
    nets::upload_chw(sched, std::vector<float>(size_t(3) * h * wd, 0.25f), xs);
    vk::Recorder r2 = sched.record();
    const auto lv = net.record(r2, xs, arena, taps, "sized.");
    sched.run(r2);
    for (size_t k = 0; k < 3; ++k) {
      const int st = nets::kMobileNetV2LevelStride[k];
      EXPECT_EQ(lv[k]->channels, nets::kMobileNetV2LevelDim[k]);
      EXPECT_EQ(lv[k]->height, (h + st - 1) / st);
      EXPECT_EQ(lv[k]->width, (wd + st - 1) / st);
    }
  }
}

TEST_F(TfliteTest, MobileNetV2FromArchMatchesTheFileGraph) {
  SKIP_WITHOUT_PRETRAINED();
  mobilenet_parity(ctx(), sched(), "mobilenet_v2_1.0_224_quant.tflite", false);
  mobilenet_parity(ctx(), sched(), "tf2_mobilenet_v2_1.0_224_ptq.tflite", false);
  mobilenet_parity(ctx(), sched(), "deeplabv3_mnv2_pascal_quant.tflite", true);
}

TEST_F(TfliteTest, ImportRefusesAnotherNetwork) {
  SKIP_WITHOUT_PRETRAINED();
  tfl::Model m = tfl::load(kPretrained + "mobilenet_v2_1.0_224_quant.tflite");
  m.ops[4].stride_h = m.ops[4].stride_w = 1;  // block 1's depthwise no longer strides
  try {
    nets::import_mobilenet_v2(m);
    FAIL() << "imported a graph that is not MobileNetV2";
  } catch (const tfl::Error& e) {
    EXPECT_NE(std::string(e.what()).find("operator 4 (DEPTHWISE_CONV_2D) (mnv2.block1.dw)"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace osop::test
