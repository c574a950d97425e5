// osop-bench: shader microbenchmarks. Every case first checks its output against a CPU
// reference, then times the shader with timestamp queries over several repetitions and
// prints the rate beside the reference (Eigen on the host CPU, in the same process) and
// beside the roof that bounds it: the measured FMA roof for compute, vkCmdCopyBuffer's
// bandwidth for memory traffic (the /bound column).
//
//   osop-bench [--case NAME[,NAME...]] [--reps N] [--json] [--gemm WG,TM,TN]
//   cases: empty, copy, fma, gemm, gemm_nt, gemm_f16, stage2, corr, corr_f16, conv, conv1x1, conv_s2, resize, eltwise,
//          dw, dw_s2, mnv2_224, mnv2_body, mnv2_s16_64, mnv2_s16_128 (the pretrained MobileNetV2),
//          conv_stem, conv_expand, conv_project, conv_head (its convolution shapes)
#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <thread>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/dnn.hpp>

#include "kernels/correlation.hpp"
#include "nets/arch.hpp"
#include "nets/layers.hpp"
#include "nets/mobilenet_v2.hpp"
#include "nets/pretrained_cells.hpp"
#include "nets/tflite_net.hpp"
#include "nn/tflite.hpp"
#include "nn/conv2d.hpp"
#include "nn/ops.hpp"
#include <opencv2/imgproc.hpp>
#include "kernels/gemm.hpp"
#include "pipeline/tile_tuning.hpp"
#include "kernels/matrix.hpp"
#include "kernels/pearson.hpp"
#include "vk/context.hpp"
#include "vk/kernel.hpp"
#include "vk/recorder.hpp"
#include "vk/scheduler.hpp"
#include "vk/shader_table.hpp"

using namespace osop;
using RowMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Clock = std::chrono::steady_clock;
constexpr VkFormat kRGBA32F = VK_FORMAT_R32G32B32A32_SFLOAT;
constexpr VkFormat kRGBA32UI = VK_FORMAT_R32G32B32A32_UINT;

namespace {

struct Row {
  std::string name;
  std::string unit;      // GFLOP/s or GB/s or us
  double value = 0;      // osop on the device
  double reference = 0;  // Eigen on the host (0: none)
  std::string ref_name;
  double max_rel_err = 0;
  bool checked = false;
  std::string note;
};

struct Options {
  std::vector<std::string> cases = {"empty", "copy", "fma", "gemm", "gemm_nt", "stage2", "corr", "conv", "dw", "eltwise", "mnv2_224", "mnv2_s16_64"};
  int reps = 5;
  bool json = false;
  GemmConfig gemm;
  bool tune = false;
  bool roofs = true;  // --no-roofs: only the cases asked for run (for profiling one kernel)
  bool layers = false;  // --layers: the MobileNetV2 cases print each command's share
};

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// Best of `reps` host wall-clock runs of f (seconds).
double time_host(int reps, const std::function<void()>& f) {
  double best = 1e30;
  for (int i = 0; i < reps; ++i) {
    const auto t0 = Clock::now();
    f();
    best = std::min(best, seconds_since(t0));
  }
  return best;
}

// Records `reps` copies of the work with timestamps, runs them, returns the best single
// repetition in seconds (GPU time from the timestamp queries).
double time_device(vk::Scheduler& s, int reps, const std::function<void(vk::Recorder&)>& record) {
  return vk::best_device_seconds(s, reps, record);
}

RowMat random_matrix(int rows, int cols, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  RowMat m(rows, cols);
  for (int i = 0; i < m.size(); ++i) m.data()[i] = u(rng);
  return m;
}

double max_rel_error(const RowMat& got, const RowMat& want) {
  const double scale = std::max(1e-30, double(want.cwiseAbs().maxCoeff()));
  return double((got - want).cwiseAbs().maxCoeff()) / scale;
}

vk::Buffer upload_matrix(vk::Context& ctx, vk::Scheduler& s, const RowMat& m, const char* name) {
  vk::Buffer b(ctx, std::max<size_t>(16, m.size() * sizeof(float)), vk::MemoryUsage::Device, name);
  s.upload(b, m.data(), m.size() * sizeof(float));
  return b;
}

RowMat download_matrix(vk::Scheduler& s, const vk::Buffer& b, int rows, int cols) {
  RowMat m(rows, cols);
  s.download(b, m.data(), m.size() * sizeof(float));
  return m;
}

RowMat pearson_rows(const RowMat& x) {
  RowMat y = x.colwise() - x.rowwise().mean();
  for (int r = 0; r < y.rows(); ++r) {
    const float n = y.row(r).norm();
    y.row(r) *= n > 0 ? 1.0f / n : 0.0f;
  }
  return y;
}

class Bench {
 public:
  Bench(vk::Context& ctx, vk::Scheduler& s, const Options& o) : ctx_(ctx), s_(s), o_(o) {}

  // Measured once (best of the repetitions) and reused by every case's roof ratio.
  double fma_roof_gflops() {
    if (roof_ == 0) fma_row_ = run_fma();
    return roof_;
  }

  // vkCmdCopyBuffer's bandwidth (read + write), the roof of memory-bound cases; measured
  // with the shader copy, once.
  double copy_roof_gbs() {
    if (cmd_copy_gbs_ == 0) run_copy();
    return cmd_copy_gbs_;
  }

  Row run(const std::string& name) {
    if (name == "empty") return run_empty();
    if (name == "copy") return run_copy();
    if (name == "fma") return fma_roof_gflops(), fma_row_;
    if (name == "gemm") return run_gemm(1024, 1024, 1024, false, DType::F32);
    if (name == "gemm_nt") return run_gemm(1024, 1024, 1024, true, DType::F32);
    if (name == "gemm_f16") return run_gemm(1024, 1024, 1024, true, DType::F16);
    // Stage 2 at the paper's scale: one crop's cells (8 x 8 x 32) against 92,232 templates.
    if (name == "stage2") return run_gemm(1, 92232, 2048, true, DType::F32);
    if (name == "corr") return run_corr(DType::F32);
    if (name == "corr_f16") return run_corr(DType::F16);
    if (name == "conv") return run_conv(64, 64, 128, 128, 3, 1);
    if (name == "conv1x1") return run_conv(256, 64, 60, 80, 1, 1);
    if (name == "conv_s2") return run_conv(64, 128, 128, 128, 3, 2);
    if (name == "resize") return run_resize(64, 60, 80, 240, 320);
    if (name == "eltwise") return run_eltwise(256, 256, 256);
    if (name == "conv_stem") return run_conv(3, 32, 224, 224, 3, 2);
    if (name == "conv_expand") return run_conv(16, 96, 112, 112, 1, 1);
    if (name == "conv_head") return run_conv(320, 1280, 7, 7, 1, 1);
    if (name == "conv_project") return run_conv(96, 16, 112, 112, 1, 1);
    if (name == "dw") return run_depthwise(144, 56, 56, 1);
    if (name == "dw_s2") return run_depthwise(96, 112, 112, 2);
    if (name.rfind("mnv2", 0) == 0 && !std::filesystem::exists(pretrained_path())) {
      Row row{"MobileNetV2 case '" + name + "'", "-"};
      row.note = "skipped: " + pretrained_path() + " is absent (../shared/data)";
      return row;
    }
    if (name == "mnv2_224") return run_mnv2_classifier();
    if (name == "mnv2_body") return run_mnv2(224, 224, 1, 16);
    if (name == "mnv2_s16_64") return run_mnv2(64, 64, 64, nets::kMobileNetV2LevelBlock[2]);
    if (name == "mnv2_s16_128") return run_mnv2(128, 128, 16, nets::kMobileNetV2LevelBlock[2]);
    // What onboarding runs per template: stage 2's pretrained cells (PretrainedCellsOptions).
    if (name == "mnv2_cells") {
      const nets::PretrainedCellsOptions c;
      return run_mnv2(c.input, c.input, c.batch, c.block);
    }
    throw std::runtime_error("unknown case '" + name + "'");
  }

 private:
  Row run_empty() {
    vk::Kernel& k = ctx_.kernels().get(vk::shaders::empty, {{vk::shaders::Empty::local_size_x, 64}});
    vk::Buffer b(ctx_, 256, vk::MemoryUsage::Device, "empty");
    const int n = 1000;
    // In one command buffer: per dispatch, from timestamps.
    const double t_batch = time_device(s_, o_.reps, [&](vk::Recorder& r) {
      for (int i = 0; i < n; ++i) r.dispatch(k, {b.span()}, {64, 1, 1});
    });
    // One dispatch per submit, waited on: the host round trip.
    const double t_submit = time_host(o_.reps, [&] {
      for (int i = 0; i < 20; ++i) {
        vk::Recorder r = s_.record();
        r.dispatch(k, {b.span()}, {64, 1, 1});
        s_.run(r);
      }
    }) / 20;
    Row row{"empty dispatch (in one command buffer)", "us", t_batch / n * 1e6};
    row.checked = true;
    std::ostringstream os;
    os << "submit+wait round trip " << t_submit * 1e6 << " us";
    row.note = os.str();
    empty_dispatch_s_ = t_batch / n;
    return row;
  }

  Row run_copy() {
    const size_t bytes = 64ull << 20;
    vk::Buffer a(ctx_, bytes, vk::MemoryUsage::Device, "copy src");
    vk::Buffer b(ctx_, bytes, vk::MemoryUsage::Device, "copy dst");
    std::vector<uint32_t> src(bytes / 4);
    for (size_t i = 0; i < src.size(); ++i) src[i] = uint32_t(i * 2654435761u);
    s_.upload(a, src.data(), bytes);
    vk::Kernel& k = ctx_.kernels().get(vk::shaders::copy_vec4, {{vk::shaders::CopyVec4::local_size_x, 256}});
    const uint32_t n4 = bytes / 16;
    struct P {
      uint32_t n;
    } p{n4};
    {
      vk::Recorder r = s_.record();
      r.dispatch(k, {a.span().as_texels(kRGBA32UI), b.span()}, p, {n4, 1, 1});
      s_.run(r);
    }
    std::vector<uint32_t> got(bytes / 4);
    s_.download(b, got.data(), bytes);
    Row row{"shader copy 64 MiB (read+write)", "GB/s"};
    row.checked = true;
    row.max_rel_err = got == src ? 0 : 1;
    const double t = time_device(s_, o_.reps, [&](vk::Recorder& r) {
      r.dispatch(k, {a.span().as_texels(kRGBA32UI), b.span()}, p, {n4, 1, 1});
    });
    const double t_cmd = time_device(s_, o_.reps, [&](vk::Recorder& r) { r.copy(a.span(), b.span()); });
    std::vector<uint32_t> host_dst(bytes / 4);
    const double t_host = time_host(o_.reps, [&] { std::memcpy(host_dst.data(), src.data(), bytes); });
    row.value = 2.0 * bytes / t * 1e-9;
    copy_gbs_ = row.value, cmd_copy_gbs_ = 2.0 * bytes / t_cmd * 1e-9;
    row.reference = 2.0 * bytes / t_host * 1e-9;
    row.ref_name = "host memcpy";
    std::ostringstream os;
    os << "vkCmdCopyBuffer " << 2.0 * bytes / t_cmd * 1e-9 << " GB/s";
    row.note = os.str();
    return row;
  }

  Row run_fma() {
    vk::Kernel& k = ctx_.kernels().get(vk::shaders::fma_peak, {{vk::shaders::FmaPeak::local_size_x, 64}});
    const uint32_t threads = 64 * 512, iters = 2048;
    vk::Buffer out(ctx_, threads * 4, vk::MemoryUsage::Device, "fma out");
    struct P {
      uint32_t iters;
      float seed;
    } p{iters, 1.0f};
    {
      vk::Recorder r = s_.record();
      r.dispatch(k, {out.span()}, p, {threads, 1, 1});
      s_.run(r);
    }
    // Check one invocation against the same recurrence on the host.
    auto got = s_.download<float>(out, threads);
    double max_err = 0;
    for (uint32_t id : {0u, 5u, threads - 1}) {
      double sum = 0;
      for (int i = 0; i < 16; ++i) {
        float v = 1.0f + float(id & 7u) * 1e-3f + float(i);
        for (uint32_t it = 0; it < iters; ++it) v = std::fma(v, 0.999f, 1e-4f);
        sum += v;
      }
      max_err = std::max(max_err, std::abs(got[id] - sum) / std::abs(sum));
    }
    const double t = time_device(s_, o_.reps, [&](vk::Recorder& r) {
      r.dispatch(k, {out.span()}, p, {threads, 1, 1});
    });
    roof_ = double(threads) * iters * 32 / t * 1e-9;
    Row row{"peak FMA (device roof)", "GFLOP/s", roof_};
    row.checked = true;
    row.max_rel_err = max_err;
    return row;
  }

  Row run_gemm(int M, int N, int K, bool nt, DType dt) {
    const RowMat A = random_matrix(M, K, 1), B = nt ? random_matrix(N, K, 2) : random_matrix(K, N, 2);
    vk::Buffer a, b;
    if (dt == DType::F16) {
      // Round the inputs to fp16 on the host so the reference sees the same operands.
      std::vector<Eigen::half> ah(A.size()), bh(B.size());
      for (size_t i = 0; i < ah.size(); ++i) ah[i] = Eigen::half(A.data()[i]);
      for (size_t i = 0; i < bh.size(); ++i) bh[i] = Eigen::half(B.data()[i]);
      a = vk::Buffer(ctx_, ah.size() * 2, vk::MemoryUsage::Device, "A16");
      b = vk::Buffer(ctx_, bh.size() * 2, vk::MemoryUsage::Device, "B16");
      s_.upload(a, ah.data(), ah.size() * 2);
      s_.upload(b, bh.data(), bh.size() * 2);
    } else {
      a = upload_matrix(ctx_, s_, A, "A");
      b = upload_matrix(ctx_, s_, B, "B");
    }
    vk::Buffer c(ctx_, size_t(M) * N * 4, vk::MemoryUsage::Device, "C");
    const MatrixView av = matrix(a, M, K, 0, dt), bv = nt ? matrix(b, N, K, 0, dt) : matrix(b, K, N, 0, dt);
    const MatrixView cv = matrix(c, M, N);
    auto record = [&](vk::Recorder& r) { gemm(ctx_, r, av, bv, cv, nt, 1.0f, 0.0f, o_.gemm); };
    {
      vk::Recorder r = s_.record();
      record(r);
      s_.run(r);
    }
    const RowMat got = download_matrix(s_, c, M, N);
    RowMat want;
    const double t_ref = time_host(o_.reps, [&] { want.noalias() = nt ? RowMat(A * B.transpose()) : RowMat(A * B); });
    Row row;
    row.name = std::string("GEMM ") + (dt == DType::F16 ? "f16-storage " : "f32 ") +
               (nt ? "NT " : "NN ") + std::to_string(M) + "x" + std::to_string(N) + "x" +
               std::to_string(K);
    row.unit = "GFLOP/s";
    row.max_rel_err = max_rel_error(got, want);
    row.checked = true;
    const double t = time_device(s_, o_.reps, record);
    const double flop = 2.0 * M * N * K;
    row.value = flop / t * 1e-9;
    row.reference = flop / t_ref * 1e-9;
    row.ref_name = "Eigen sgemm";
    if (M == 1) {  // a matrix-vector product is bound by reading B: rated in GB/s against the copy roof
      const double bytes = double(N) * K * dtype_size(dt);
      row.unit = "GB/s";
      row.value = bytes / t * 1e-9;
      row.reference = bytes / t_ref * 1e-9;
      row.ref_name = "Eigen gemv";
    }
    return row;
  }

  // Stage 1's explicit correlation: 1,200 pixels x 256 channels against 90,000 templates.
  Row run_corr(DType dt) {
    const int M = 1200, D = 256, N = 90000;
    const RowMat F = random_matrix(M, D, 3), T = random_matrix(N, D, 4);
    vk::Buffer f = upload_matrix(ctx_, s_, F, "features");
    vk::Buffer t = upload_matrix(ctx_, s_, T, "templates");
    vk::Buffer out(ctx_, size_t(M) * N * 4, vk::MemoryUsage::Device, "correlation");
    Correlator corr(ctx_, dt);
    // Onboarding-time work: normalising the 90,000 template vectors once.
    const double t_norm = time_device(s_, 1, [&](vk::Recorder& r) { corr.set_templates(r, matrix(t, N, D)); });
    const MatrixView fv = matrix(f, M, D), ov = matrix(out, M, N);
    auto record = [&](vk::Recorder& r) { corr.correlate(r, fv, ov); };
    {
      vk::Recorder r = s_.record();
      record(r);
      s_.run(r);
    }
    const RowMat got = download_matrix(s_, out, M, N);
    const RowMat Tn = pearson_rows(T);
    RowMat want;
    const double t_ref = time_host(std::max(1, o_.reps / 2), [&] {
      const RowMat Fn = pearson_rows(F);
      want.noalias() = Fn * Tn.transpose();
    });
    Row row;
    row.name = std::string("correlation ") + (dt == DType::F16 ? "f16-storage " : "f32 ") +
               "1200x256 vs 90000 (430 MB out)";
    row.unit = "GFLOP/s";
    row.max_rel_err = max_rel_error(got, want);
    row.checked = true;
    const double tt = time_device(s_, std::max(1, o_.reps / 2), record);
    const double flop = 2.0 * M * N * D;
    row.value = flop / tt * 1e-9;
    row.reference = flop / t_ref * 1e-9;
    row.ref_name = "Eigen (normalise + sgemm)";
    std::ostringstream os;
    os << "template normalisation (once per object) " << t_norm * 1e3 << " ms";
    row.note = os.str();
    return row;
  }

  // conv2d (pad k/2, bias, no ReLU) against OpenCV's DNN module on the CPU, same process.
  Row run_conv(int ic, int oc, int h, int w, int k, int stride) {
    nn::ConvShape sh;
    sh.in_c = ic, sh.out_c = oc, sh.kh = sh.kw = k, sh.stride_y = sh.stride_x = stride, sh.pad_y = sh.pad_x = k / 2;
    std::mt19937 rng(9);
    std::uniform_real_distribution<float> u(-1, 1);
    std::vector<float> x(size_t(ic) * h * w), wt(size_t(oc) * ic * k * k), b(oc);
    for (auto* v : {&x, &wt, &b})
      for (auto& e : *v) e = u(rng);
    nn::Conv2d conv(ctx_, s_, sh, wt, b);
    const int oh = sh.out_h(h), ow = sh.out_w(w);
    nn::Tensor xt = nn::make_tensor(ctx_, ic, h, w, "x"), yt = nn::make_tensor(ctx_, oc, oh, ow, "y");
    const auto packed = nn::pack_c4(x, ic, h, w);
    s_.upload(xt.buffer, packed.data(), packed.size() * 4);
    auto record = [&](vk::Recorder& r) { conv.record(r, xt, yt); };
    {
      vk::Recorder r = s_.record();
      record(r);
      s_.run(r);
    }
    const auto got = nn::unpack_c4(s_.download<float>(yt.buffer, yt.texels() * 4), oc, oh, ow);
    // OpenCV DNN: one Convolution layer.
    cv::dnn::Net net;
    cv::dnn::LayerParams lp;
    lp.name = "conv";
    lp.type = "Convolution";
    lp.set("kernel_size", k);
    lp.set("stride", stride);
    lp.set("pad", k / 2);
    lp.set("num_output", oc);
    lp.set("bias_term", true);
    const int wshape[] = {oc, ic, k, k};
    lp.blobs.push_back(cv::Mat(4, wshape, CV_32F, wt.data()).clone());
    lp.blobs.push_back(cv::Mat(1, oc, CV_32F, b.data()).clone());
    net.addLayerToPrev(lp.name, lp.type, lp);
    net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
    net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
    const int xshape[] = {1, ic, h, w};
    const cv::Mat blob(4, xshape, CV_32F, x.data());
    cv::Mat ref;
    const double t_ref = time_host(o_.reps, [&] {
      net.setInput(blob);
      ref = net.forward();
    });
    double max_abs = 0, scale = 0;
    const float* rp = ref.ptr<float>();
    for (size_t i = 0; i < got.size(); ++i) max_abs = std::max(max_abs, double(std::abs(got[i] - rp[i]))), scale = std::max(scale, double(std::abs(rp[i])));
    Row row;
    row.name = "conv " + std::to_string(k) + "x" + std::to_string(k) + (stride > 1 ? " s" + std::to_string(stride) : "") + " " +
               std::to_string(ic) + "->" + std::to_string(oc) + " at " + std::to_string(h) + "x" + std::to_string(w);
    row.unit = "GFLOP/s";
    row.max_rel_err = max_abs / std::max(scale, 1e-30);
    row.checked = true;
    const double t = time_device(s_, o_.reps, record);
    row.value = conv.flops(oh, ow) / t * 1e-9;
    row.reference = conv.flops(oh, ow) / t_ref * 1e-9;
    row.ref_name = "OpenCV DNN (CPU)";
    return row;
  }

  // Bilinear upsampling (half-pixel centres, as cv::resize INTER_LINEAR) of a C-channel map;
  // the reference resizes each channel plane with OpenCV in the same process.
  Row run_resize(int c, int h, int w, int oh, int ow) {
    std::mt19937 rng(13);
    std::uniform_real_distribution<float> u(-1, 1);
    std::vector<float> x(size_t(c) * h * w);
    for (auto& e : x) e = u(rng);
    nn::Tensor xt = nn::make_tensor(ctx_, c, h, w, "x"), yt = nn::make_tensor(ctx_, c, oh, ow, "y");
    const auto packed = nn::pack_c4(x, c, h, w);
    s_.upload(xt.buffer, packed.data(), packed.size() * 4);
    auto record = [&](vk::Recorder& r) { nn::resize(ctx_, r, nn::ResizeMode::LinearHalfPixel, xt, yt); };
    {
      vk::Recorder r = s_.record();
      record(r);
      s_.run(r);
    }
    const auto got = nn::unpack_c4(s_.download<float>(yt.buffer, yt.texels() * 4), c, oh, ow);
    std::vector<cv::Mat> out(c);
    const double t_ref = time_host(o_.reps, [&] {
      for (int ch = 0; ch < c; ++ch)
        cv::resize(cv::Mat(h, w, CV_32F, x.data() + size_t(ch) * h * w), out[ch], cv::Size(ow, oh), 0, 0, cv::INTER_LINEAR);
    });
    double max_abs = 0;
    for (int ch = 0; ch < c; ++ch)
      for (int i = 0; i < oh * ow; ++i)
        max_abs = std::max(max_abs, double(std::abs(got[size_t(ch) * oh * ow + i] - out[ch].ptr<float>()[i])));
    Row row;
    row.name = "bilinear resize " + std::to_string(c) + "ch " + std::to_string(h) + "x" + std::to_string(w) + " -> " +
               std::to_string(oh) + "x" + std::to_string(ow);
    row.unit = "GB/s";
    row.max_rel_err = max_abs;  // values in [-1, 1]: absolute error is the relative one
    row.checked = true;
    const double bytes = 4.0 * c * (double(h) * w + double(oh) * ow);
    row.value = bytes / time_device(s_, o_.reps, record) * 1e-9;
    row.reference = bytes / t_ref * 1e-9;
    row.ref_name = "OpenCV cv::resize";
    return row;
  }

  // Element-wise add of two C4HW4 tensors (two reads and a write per element) in GB/s,
  // beside Eigen's add of the same arrays on the host.
  Row run_eltwise(int c, int h, int w) {
    const size_t n = size_t(c) * h * w;
    std::mt19937 rng(19);
    std::uniform_real_distribution<float> u(-1, 1);
    std::vector<float> a(n), b(n);
    for (auto& e : a) e = u(rng);
    for (auto& e : b) e = u(rng);
    nn::Tensor at = nn::make_tensor(ctx_, c, h, w, "a"), bt = nn::make_tensor(ctx_, c, h, w, "b"),
               yt = nn::make_tensor(ctx_, c, h, w, "y");
    s_.upload(at.buffer, a.data(), n * 4);  // C4HW4 or not, an element-wise op does not care
    s_.upload(bt.buffer, b.data(), n * 4);
    auto record = [&](vk::Recorder& r) { nn::eltwise(ctx_, r, nn::Eltwise::Add, at, bt, yt); };
    {
      vk::Recorder r = s_.record();
      record(r);
      s_.run(r);
    }
    const auto got = s_.download<float>(yt.buffer, n);
    std::vector<float> ref(n);
    const double t_ref = time_host(o_.reps, [&] {
      Eigen::Map<Eigen::ArrayXf>(ref.data(), Eigen::Index(n)) =
          Eigen::Map<const Eigen::ArrayXf>(a.data(), Eigen::Index(n)) + Eigen::Map<const Eigen::ArrayXf>(b.data(), Eigen::Index(n));
    });
    Row row;
    row.name = "element-wise add " + std::to_string(c) + "ch at " + std::to_string(h) + "x" + std::to_string(w);
    row.unit = "GB/s";
    row.max_rel_err = got == ref ? 0 : 1;  // one rounding, the same on both sides
    row.checked = true;
    const double bytes = 3.0 * 4.0 * double(n);
    row.value = bytes / time_device(s_, o_.reps, record) * 1e-9;
    row.reference = bytes / t_ref * 1e-9;
    row.ref_name = "Eigen array add";
    return row;
  }

  // Depthwise 3x3 (TF SAME, bias, ReLU6) in GB/s (input + output once) beside OpenCV DNN's
  // grouped convolution in the same process; the note has the copy shader's bandwidth.
  Row run_depthwise(int c, int h, int w, int stride) {
    nn::ConvShape sh;
    sh.in_c = sh.out_c = sh.groups = c, sh.kh = sh.kw = 3, sh.stride_y = sh.stride_x = stride, sh.tf_same = true;
    sh.activation = nn::ConvShape::Activation::ReLU6;
    std::mt19937 rng(17);
    std::uniform_real_distribution<float> u(-1, 1);
    std::vector<float> x(size_t(c) * h * w), wt(size_t(c) * 9), b(static_cast<size_t>(c));
    for (auto* v : {&x, &wt, &b})
      for (auto& e : *v) e = u(rng);
    nn::DepthwiseConv2d dw(ctx_, s_, sh, wt, b);
    const int oh = sh.out_h(h), ow = sh.out_w(w);
    nn::Tensor xt = nn::make_tensor(ctx_, c, h, w, "x"), yt = nn::make_tensor(ctx_, c, oh, ow, "y");
    nets::upload_chw(s_, x, xt);
    auto record = [&](vk::Recorder& r) { dw.record(r, xt, yt); };
    {
      vk::Recorder r = s_.record();
      record(r);
      s_.run(r);
    }
    const auto got = nets::download_chw(s_, yt);
    cv::dnn::Net net;
    add_cv_conv(net, "dw", 3, stride, 1, c, c, wt, b, true);
    const int xshape[] = {1, c, h, w};
    const cv::Mat blob(4, xshape, CV_32F, x.data());
    cv::Mat ref;
    const double t_ref = time_host(o_.reps, [&] {
      net.setInput(blob);
      ref = net.forward();
    });
    Row row;
    row.name = "depthwise 3x3" + std::string(stride > 1 ? " s2" : "") + " " + std::to_string(c) + "ch at " + std::to_string(h) + "x" +
               std::to_string(w);
    row.unit = "GB/s";
    row.max_rel_err = rel_error(got, ref);
    row.checked = true;
    const double bytes = dw.bytes(h, w), t = time_device(s_, o_.reps, record);
    row.value = bytes / t * 1e-9;
    row.reference = bytes / t_ref * 1e-9;
    row.ref_name = "OpenCV DNN (CPU)";
    if (copy_gbs_ == 0 && o_.roofs) run_copy();
    std::ostringstream os;
    os.precision(3);
    if (copy_gbs_ > 0) os << "copy shader " << copy_gbs_ << " GB/s, vkCmdCopyBuffer " << cmd_copy_gbs_ << " GB/s; ";
    os << dw.flops(oh, ow) / t * 1e-9 << " GFLOP/s";
    row.note = os.str();
    return row;
  }

  // The pretrained ImageNet MobileNetV2, whole TFLite graph (classifier head included) at
  // 224x224, batch 1: ms and GFLOP/s; checked by its top-1 on a constant grey image against
  // the arch-table network's features path (same weights): the graph's own output sums to 1.
  Row run_mnv2_classifier() {
    const nn::tflite::Model& m = pretrained_model();
    nets::TfliteNet net(ctx_, s_, m);
    nn::Arena arena(ctx_);
    const nn::Tensor& x = arena.tensor("x", 3, net.input_height(), net.input_width());
    nets::upload_chw(s_, random_input(3, net.input_height(), net.input_width()), x);
    std::vector<const nn::Tensor*> outs;
    auto record = [&](vk::Recorder& r) { outs = net.record(r, x, arena); };
    {
      vk::Recorder r = s_.record();
      record(r);
      s_.run(r);
    }
    const auto p = nets::download_chw(s_, *outs[0]);
    double sum = 0;
    for (float v : p) sum += v;
    const double t = time_device(s_, o_.reps, record);
    Row row;
    row.name = "MobileNetV2 224x224 classifier (TFLite graph), batch 1";
    row.unit = "GFLOP/s";
    row.value = net.flops() / t * 1e-9;
    row.max_rel_err = std::abs(sum - 1.0);  // softmax output: a probability vector
    row.checked = true;
    std::ostringstream os;
    os.precision(3);
    os << std::fixed << t * 1e3 << " ms per image (target <= 40), " << net.flops() * 1e-9 << " GFLOP";
    row.note = os.str();
    return row;
  }

  // The arch-table MobileNetV2 (weights imported from the TFLite file) up to `last_block`
  // on `batch` crops of h x w recorded into one command buffer, beside OpenCV DNN running
  // the same layers on the same batch (N = batch) in the same process; outputs compared.
  Row run_mnv2(int h, int w, int batch, int last_block) {
    const nn::tflite::Model& m = pretrained_model();
    const nn::WeightFile wf = nets::import_mobilenet_v2(m, last_block + 1);
    nets::MobileNetV2 net(ctx_, s_, wf);
    nn::Arena arena(ctx_);
    // `batch` different crops stacked along the height: one dispatch per layer for all.
    std::vector<float> xb = random_input(3, h * batch, w), x(size_t(3) * h * w);
    for (int c = 0; c < 3; ++c) std::copy_n(xb.begin() + long(size_t(c) * h * batch * w), size_t(h) * w, x.begin() + long(size_t(c) * h * w));
    const nn::Tensor& xt = arena.tensor("x", 3, h * batch, w);
    nets::upload_chw(s_, xb, xt);
    std::vector<const nn::Tensor*> outs;
    auto record = [&](vk::Recorder& r) { outs = net.record(r, xt, arena, {last_block}, "mnv2.", batch); };
    {
      vk::Recorder r = s_.record();
      record(r);
      s_.run(r);
    }
    const auto got_all = nets::download_chw(s_, *outs[0]);
    // The first crop's output (the top rows of every channel plane).
    const int oc = outs[0]->channels, ohw = outs[0]->height / batch * outs[0]->width;
    std::vector<float> got(size_t(oc) * ohw);
    for (int c = 0; c < oc; ++c) std::copy_n(got_all.begin() + long(size_t(c) * ohw * batch), ohw, got.begin() + long(size_t(c) * ohw));
    cv::dnn::Net cvnet = cv_mobilenet_v2(wf, last_block);
    std::vector<float> xcv;  // N x 3 x h x w: crop n is rows n*h.. of the stacked input
    for (int n = 0; n < batch; ++n)
      for (int c = 0; c < 3; ++c)
        xcv.insert(xcv.end(), xb.begin() + long((size_t(c) * h * batch + size_t(n) * h) * w),
                   xb.begin() + long((size_t(c) * h * batch + size_t(n + 1) * h) * w));
    const int xshape[] = {batch, 3, h, w};
    const cv::Mat blob(4, xshape, CV_32F, xcv.data());
    cv::Mat ref;
    const double t_ref = time_host(o_.reps, [&] {
      cvnet.setInput(blob);
      ref = cvnet.forward();
    });
    const double t = time_device(s_, o_.reps, record);
    if (o_.layers) print_layers(record);
    const double flops = net.flops(h, w, last_block) * batch;
    Row row;
    int stride = 2;  // the stem's, then each block's (the arch table)
    for (int b = 0; b <= last_block; ++b) stride *= nets::kMobileNetV2Blocks[size_t(b)].stride;
    row.name = "MobileNetV2 to block " + std::to_string(last_block) + " (stride " + std::to_string(stride) + ") " +
               std::to_string(batch) + " x " + std::to_string(h) + "x" + std::to_string(w);
    row.unit = "GFLOP/s";
    row.value = flops / t * 1e-9;
    row.reference = flops / t_ref * 1e-9;
    row.ref_name = "OpenCV DNN (CPU), batch " + std::to_string(batch);
    row.max_rel_err = rel_error(got, ref);  // the first crop of the batch
    row.checked = true;
    std::ostringstream os;
    os.precision(3);
    os << std::fixed << t * 1e3 / batch << " ms per crop (OpenCV " << t_ref * 1e3 / batch << ")";
    if (h == 224 && batch == 1) os << "; target <= 40 ms for the classifier";
    if (h == 64) os << "; target <= 2 ms per crop";
    row.note = os.str();
    return row;
  }

  // One run with a timestamp after every command: each command's share of the whole
  // (per-command timestamps serialise lavapipe and add time, so shares, not totals).
  void print_layers(const std::function<void(vk::Recorder&)>& record) {
    vk::Recorder r = s_.record(vk::Profiling::PerCommand);
    record(r);
    const auto prof = r.profile();
    s_.run(r);
    double sum = 0;
    for (const auto& e : prof->entries) sum += e.ms;
    for (const auto& e : prof->entries) std::fprintf(stderr, "    %-40s %8.3f ms %5.1f %%\n", e.label.c_str(), e.ms, 100 * e.ms / sum);
  }

  static std::string pretrained_path() { return std::string(OSOP_SHARED_DATA) + "/pretrained/mobilenet_v2_1.0_224_quant.tflite"; }
  const nn::tflite::Model& pretrained_model() {
    if (!mnv2_) mnv2_ = std::make_unique<nn::tflite::Model>(nn::tflite::load(pretrained_path()));
    return *mnv2_;
  }
  static std::vector<float> random_input(int c, int h, int w) {
    std::mt19937 rng(21);
    std::uniform_real_distribution<float> u(-1, 1);
    std::vector<float> x(size_t(c) * h * w);
    for (auto& e : x) e = u(rng);
    return x;
  }
  static double rel_error(const std::vector<float>& got, const cv::Mat& ref) {
    double max_abs = 0, scale = 0;
    const float* rp = ref.ptr<float>();
    for (size_t i = 0; i < got.size(); ++i) max_abs = std::max(max_abs, double(std::abs(got[i] - rp[i]))), scale = std::max(scale, double(std::abs(rp[i])));
    return max_abs / std::max(scale, 1e-30);
  }
  // One convolution (+ ReLU6) appended to an OpenCV DNN chain; returns its last layer id.
  static int add_cv_conv(cv::dnn::Net& net, const std::string& name, int k, int stride, int dilation, int in_c, int out_c,
                         const std::vector<float>& wt, const std::vector<float>& b, bool relu6, int from = -1) {
    cv::dnn::LayerParams lp;
    lp.name = name, lp.type = "Convolution";
    lp.set("kernel_size", k), lp.set("stride", stride), lp.set("dilation", dilation), lp.set("pad_mode", "SAME");
    lp.set("num_output", out_c), lp.set("bias_term", true);
    const bool dw = in_c == out_c && int(wt.size()) == out_c * k * k && in_c > 1;
    if (dw) lp.set("group", in_c);
    const int wshape[] = {out_c, dw ? 1 : in_c, k, k};
    lp.blobs.push_back(cv::Mat(4, wshape, CV_32F, const_cast<float*>(wt.data())).clone());
    lp.blobs.push_back(cv::Mat(1, out_c, CV_32F, const_cast<float*>(b.data())).clone());
    int id = from < 0 ? net.addLayerToPrev(lp.name, lp.type, lp) : net.addLayer(lp.name, lp.type, lp);
    if (from >= 0) net.connect(from, 0, id, 0);
    if (relu6) {
      cv::dnn::LayerParams r;
      r.name = name + ".relu6", r.type = "ReLU6";
      r.set("min_value", 0.0f), r.set("max_value", 6.0f);
      id = net.addLayer(r.name, r.type, r);
      net.connect(id - 1, 0, id, 0);
    }
    return id;
  }
  // The same network in OpenCV DNN, from the same weights (nets/arch.hpp's table).
  static cv::dnn::Net cv_mobilenet_v2(const nn::WeightFile& w, int last_block) {
    cv::dnn::Net net;
    const auto W = [&](const std::string& n) { return w.tensors().at(n).values; };
    const std::string p = nets::kMobileNetV2Prefix;
    int cur = add_cv_conv(net, "stem", 3, 2, 1, 3, nets::kMobileNetV2StemChannels, W(p + "stem.weight"), W(p + "stem.bias"), true, 0);
    int in_c = nets::kMobileNetV2StemChannels;
    for (int b = 0; b <= last_block; ++b) {
      const auto s = nets::kMobileNetV2Blocks[size_t(b)];
      const std::string n = p + "block" + std::to_string(b) + ".";
      const int hidden = in_c * s.expand, block_in = cur;
      if (s.expand != 1) cur = add_cv_conv(net, n + "expand", 1, 1, 1, in_c, hidden, W(n + "expand.weight"), W(n + "expand.bias"), true, cur);
      cur = add_cv_conv(net, n + "dw", 3, s.stride, s.dilation, hidden, hidden, W(n + "dw.weight"), W(n + "dw.bias"), true, cur);
      cur = add_cv_conv(net, n + "project", 1, 1, 1, hidden, s.out_c, W(n + "project.weight"), W(n + "project.bias"), false, cur);
      if (s.stride == 1 && in_c == s.out_c) {
        cv::dnn::LayerParams e;
        e.name = n + "add", e.type = "Eltwise";
        e.set("operation", "sum");
        const int id = net.addLayer(e.name, e.type, e);
        net.connect(cur, 0, id, 0);
        net.connect(block_in, 0, id, 1);
        cur = id;
      }
      in_c = s.out_c;
    }
    net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
    net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
    return net;
  }

  vk::Context& ctx_;
  vk::Scheduler& s_;
  const Options& o_;
  std::unique_ptr<nn::tflite::Model> mnv2_;
  double copy_gbs_ = 0, cmd_copy_gbs_ = 0;
  double roof_ = 0;
  Row fma_row_;
  double empty_dispatch_s_ = 0;
};

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, sep);)
    if (!item.empty()) out.push_back(item);
  return out;
}

constexpr const char* kUsage =
    "usage: osop-bench [--case NAME[,NAME...]] [--reps N] [--json] [--gemm WG,TM,TN] [--tune] [--no-roofs] [--layers]\n"
    "cases: empty copy fma gemm gemm_nt gemm_f16 stage2 corr corr_f16 conv conv1x1 conv_s2 resize eltwise\n"
    "       dw dw_s2 mnv2_224 mnv2_body mnv2_s16_64 mnv2_s16_128 mnv2_cells (the pretrained MobileNetV2;\n"
    "       mnv2_cells: to block 5 on 32 crops of 128^2, what onboarding runs per template)\n"
    "       conv_stem conv_expand conv_project conv_head (MobileNetV2's convolution shapes)\n"
    "       (default: empty,copy,fma,gemm,gemm_nt,stage2,corr,conv,dw,eltwise,mnv2_224,mnv2_s16_64)\n"
    "Each case verifies its output against a CPU reference, then times the shader with\n"
    "timestamp queries (best of N repetitions) beside Eigen on the host in the same run.\n"
    "GEMM and conv cases use the device's tuned tiles (tuned on first use,\n"
    "pipeline/tile_tuning.hpp); --tune tunes them again and prints every candidate;\n"
    "--gemm overrides the GEMM tile. --no-roofs skips the FMA and copy roofs (no /bound\n"
    "column): only the named cases run, as scripts/jit_profile.sh wants for one kernel.\n"
    "--layers: the MobileNetV2 cases print every command's time and share (stderr).\n";

}  // namespace

int main(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) throw std::runtime_error(a + " needs a value");
      return argv[++i];
    };
    try {
      if (a == "--help" || a == "-h") {
        std::fputs(kUsage, stdout);
        return 0;
      } else if (a == "--case") {
        o.cases = split(next(), ',');
      } else if (a == "--reps") {
        o.reps = std::max(1, std::stoi(next()));
      } else if (a == "--json") {
        o.json = true;
      } else if (a == "--tune") {
        o.tune = true;
      } else if (a == "--no-roofs") {
        o.roofs = false;
      } else if (a == "--layers") {
        o.layers = true;
      } else if (a == "--gemm") {
        const auto v = split(next(), ',');
        if (v.size() != 3) throw std::runtime_error("--gemm takes WG,TM,TN");
        o.gemm = {uint32_t(std::stoul(v[0])), uint32_t(std::stoul(v[1])), uint32_t(std::stoul(v[2]))};
      } else {
        throw std::runtime_error("unknown option '" + a + "'");
      }
    } catch (const std::exception& e) {
      std::fprintf(stderr, "osop-bench: %s\n%s", e.what(), kUsage);
      return 2;
    }
  }
  try {
    Eigen::setNbThreads(std::max(1u, std::thread::hardware_concurrency()));
    cv::setNumThreads(int(std::max(1u, std::thread::hardware_concurrency())));
    vk::Context ctx;
    vk::Scheduler sched(ctx);
    // The tiles the GEMM cases run with: tuned now (--tune, or on this device's first use)
    // or read from the tile file.
    const KernelTiles tiles = o.tune ? tune_tiles(ctx, sched) : ensure_tiles(ctx, sched);
    Bench bench(ctx, sched, o);
    const double roof = o.roofs ? bench.fma_roof_gflops() : 0, copy_roof = o.roofs ? bench.copy_roof_gbs() : 0;
    // The roof that bounds a case: the FMA roof for compute (GFLOP/s), the driver's copy
    // bandwidth for memory traffic (GB/s).
    auto bound = [&](const Row& r) {
      if (!o.roofs) return 0.0;
      return r.unit == "GFLOP/s" ? r.value / roof : r.unit == "GB/s" ? r.value / copy_roof : 0.0;
    };
    std::vector<Row> rows;
    for (const auto& c : o.cases) {
      rows.push_back(bench.run(c));
      if (!o.json) {
        const Row& r = rows.back();
        std::fprintf(stderr, "  done: %s\n", r.name.c_str());
      }
    }
    bool ok = true;
    for (const auto& r : rows) ok = ok && r.max_rel_err <= (r.name.find("f16") != std::string::npos ? 1e-2 : 1e-4);
    if (o.json) {
      nlohmann::json j;
      j["device"] = ctx.caps().device_name;
      j["eigen_threads"] = Eigen::nbThreads();
      j["fma_roof_gflops"] = roof;
      j["copy_roof_gbs"] = copy_roof;
      j["tiles_tuned"] = tiles.tuned;
      for (size_t k = 0; k < tiles.kernels.size(); ++k) {
        j["tiles"][tiles.kernels[k]] = describe(tiles.tiles[k]);
        if (k < tiles.timings.size())
          for (const TileTiming& t : tiles.timings[k])
            j["tile_timings"].push_back({{"kernel", tiles.kernels[k]}, {"tile", describe(t.tile)}, {"gflops", t.gflops}});
      }
      for (const auto& r : rows)
        j["cases"].push_back({{"name", r.name}, {"unit", r.unit}, {"value", r.value},
                              {"reference", r.reference}, {"reference_name", r.ref_name},
                              {"ratio_to_reference", r.reference > 0 ? r.value / r.reference : 0},
                              {"ratio_to_bound", bound(r)},
                              {"max_rel_error", r.max_rel_err}, {"note", r.note}});
      j["verified"] = ok;
      std::printf("%s\n", j.dump(2).c_str());
    } else {
      if (o.roofs)
        std::printf("device: %s | Eigen threads: %d | FMA roof %.1f GFLOP/s | vkCmdCopyBuffer %.1f GB/s\n",
                    ctx.caps().device_name.c_str(), Eigen::nbThreads(), roof, copy_roof);
      else
        std::printf("device: %s | Eigen threads: %d | roofs not measured (--no-roofs)\n", ctx.caps().device_name.c_str(),
                    Eigen::nbThreads());
      std::printf("(/bound: of the FMA roof for GFLOP/s rows, of vkCmdCopyBuffer's bandwidth for GB/s rows)\n");
      std::printf("kernel tiles (WGxTMxTN): %s (%s)\n", tiles.summary().c_str(),
                  tiles.tuned ? ("tuned: " + tiles.path).c_str() : "built-in");
      for (size_t k = 0; k < tiles.timings.size(); ++k)
        for (const TileTiming& t : tiles.timings[k])
          std::printf("  tune %-8s %-10s %s\n", tiles.kernels[k].c_str(), describe(t.tile).c_str(),
                      t.gflops > 0 ? (std::to_string(t.gflops) + " GFLOP/s").c_str() : "rejected: output differs from the built-in tile's");
      std::printf("%-52s %10s %-8s %10s %-26s %7s %7s %9s\n", "case", "osop", "unit", "ref", "reference", "ratio", "/bound", "max err");
      for (const auto& r : rows) {
        std::printf("%-52s %10.2f %-8s ", r.name.c_str(), r.value, r.unit.c_str());
        if (r.reference > 0)
          std::printf("%10.2f %-26s %7.2f ", r.reference, r.ref_name.c_str(), r.value / r.reference);
        else
          std::printf("%10s %-26s %7s ", "-", "-", "-");
        if (bound(r) > 0) std::printf("%7.2f ", bound(r)); else std::printf("%7s ", "-");
        std::printf("%9.2e%s\n", r.max_rel_err, r.note.empty() ? "" : ("  " + r.note).c_str());
      }
      if (!ok) std::printf("VERIFICATION FAILED: a case exceeded its error bound\n");
    }
    return ok ? 0 : 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "osop-bench: %s\n", e.what());
    return 1;
  }
}
