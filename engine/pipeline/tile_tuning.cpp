#include "pipeline/tile_tuning.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <mutex>
#include <random>
#include <stdexcept>

#include "io/stopwatch.hpp"
#include "kernels/gemm.hpp"
#include "kernels/matrix.hpp"
#include "nn/conv2d.hpp"
#include "nn/tensor.hpp"
#include "vk/buffer.hpp"
#include "vk/context.hpp"
#include "vk/pipeline_cache.hpp"
#include "vk/recorder.hpp"
#include "vk/scheduler.hpp"

namespace osop {
namespace {

constexpr int kTileFileVersion = 2;
constexpr uint32_t kGemmSize = 512;                       // M = N = K of the timed GEMM
constexpr int kConvChannels = 64, kConvSide = 64;         // 3x3 64->64 at 64x64

bool tuning_enabled() {
  const char* v = std::getenv("OSOP_TUNE");
  return !(v && std::strcmp(v, "0") == 0);
}

std::string tile_path(const vk::Context& ctx) {
  if (!tuning_enabled()) return "";
  VkPhysicalDeviceProperties props{};
  vkGetPhysicalDeviceProperties(ctx.physical_device(), &props);
  return vk::device_cache_path(props, "tiles");
}

void check_kernel(const std::string& kernel) {
  if (std::find(kTunedKernels.begin(), kTunedKernels.end(), kernel) == kTunedKernels.end())
    throw std::invalid_argument("tile tuning: no kernel '" + kernel + "' (gemm_nt, gemm_nn, conv2d)");
}

vk::Tile builtin(const vk::Context& ctx, const std::string& kernel) {
  check_kernel(kernel);
  if (kernel == "conv2d") {
    const nn::ConvTile t = nn::default_conv_tile(ctx);
    return {t.workgroup, t.tm, t.tn};
  }
  const GemmConfig g = default_gemm_config(ctx, kernel == "gemm_nt");
  return {g.workgroup, g.tm, g.tn};
}

KernelTiles builtin_tiles(const vk::Context& ctx) {
  KernelTiles t;
  t.kernels = kTunedKernels;
  for (const std::string& k : t.kernels) t.tiles.push_back(builtin(ctx, k));
  return t;
}

std::map<std::string, vk::Tile> as_map(const KernelTiles& t) {
  std::map<std::string, vk::Tile> m;
  for (size_t i = 0; i < t.kernels.size(); ++i) m[t.kernels[i]] = t.tiles[i];
  return m;
}

std::vector<float> random_values(size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  std::vector<float> v(n);
  for (auto& e : v) e = u(rng);
  return v;
}

// One timed problem per kernel: `record(rec, tile)` records it with that tile, `output()` reads its result.
struct Problem {
  std::function<void(vk::Recorder&, const vk::Tile&)> record;
  std::function<std::vector<float>()> output;
  double flops = 0;
};

std::mutex g_mutex;
std::map<VkPhysicalDevice, KernelTiles> g_ensured;  // what ensure_tiles found, per device

}  // namespace

std::string describe(const vk::Tile& t) {
  return std::to_string(t[0]) + "x" + std::to_string(t[1]) + "x" + std::to_string(t[2]);
}

std::string KernelTiles::summary() const {
  std::string s;
  for (size_t i = 0; i < kernels.size(); ++i) s += (i ? ", " : "") + kernels[i] + " " + describe(tiles[i]);
  return s;
}

std::vector<vk::Tile> tile_candidates(const vk::Context& ctx, const std::string& kernel, bool gpu) {
  const uint32_t w = ctx.caps().subgroup_size;
  std::vector<vk::Tile> c;
  if (!gpu) {
    // lavapipe: one workgroup = one SIMD vector; the tile is what LLVM keeps in registers
    // (docs/lavapipe.md: GEMM 32x8, conv 8x12 measured best; past ~128-256 accumulators
    // LLVM falls off a cliff). Three each: compiling a candidate costs ~1 s here on a cold
    // shader cache (the whole first-use tune: 14 s with 13 candidates), and 32x4, 16x2,
    // 12x8 and 4x16 never won on this machine.
    if (kernel == "gemm_nt") c = {{w, 32, 8}, {w, 32, 6}, {w, 16, 8}};
    if (kernel == "gemm_nn") c = {{w, 8, 2}, {w, 16, 4}, {w, 32, 2}};
    if (kernel == "conv2d") c = {{w, 8, 12}, {w, 8, 8}, {w, 16, 4}};
  } else {
    for (uint32_t wg : {64u, 128u, 256u}) {
      if (kernel == "gemm_nt") c.insert(c.end(), {{wg, 4, 4}, {wg, 8, 4}, {wg, 4, 2}});
      if (kernel == "gemm_nn") c.insert(c.end(), {{wg, 4, 1}, {wg, 8, 1}, {wg, 4, 2}});
      if (kernel == "conv2d") c.insert(c.end(), {{wg, 8, 2}, {wg, 4, 4}, {wg, 8, 4}});
    }
  }
  // The device's built-in tile first (the reference every candidate must reproduce).
  const vk::Tile b = builtin(ctx, kernel);
  c.erase(std::remove(c.begin(), c.end(), b), c.end());
  c.insert(c.begin(), b);
  return c;
}

std::vector<TileTiming> time_tiles(vk::Context& ctx, vk::Scheduler& sched, const std::string& kernel,
                                   const std::vector<vk::Tile>& candidates, int reps) {
  Problem p;
  // Operands live here for the duration of the timing.
  std::vector<vk::Buffer> keep;
  std::unique_ptr<nn::Conv2d> conv;
  std::unique_ptr<nn::Tensor> x, y;
  if (kernel == "conv2d") {
    const int c = kConvChannels, s = kConvSide;
    nn::ConvShape shape;
    shape.in_c = shape.out_c = c, shape.kh = shape.kw = 3, shape.pad_y = shape.pad_x = 1;
    conv = std::make_unique<nn::Conv2d>(ctx, sched, shape, random_values(size_t(c) * c * 9, 3), random_values(size_t(c), 4));
    x = std::make_unique<nn::Tensor>(nn::make_tensor(ctx, c, s, s, "tune x"));
    y = std::make_unique<nn::Tensor>(nn::make_tensor(ctx, c, s, s, "tune y"));
    const auto packed = nn::pack_c4(random_values(size_t(c) * s * s, 5), c, s, s);
    sched.upload(x->buffer, packed.data(), packed.size() * 4);
    p.record = [&](vk::Recorder& r, const vk::Tile& t) { conv->record(r, *x, *y, 1, {t[0], t[1], t[2]}); };
    p.output = [&] { return sched.download<float>(y->buffer, y->texels() * 4); };
    p.flops = conv->flops(s, s);
  } else {
    const bool nt = kernel == "gemm_nt";
    constexpr uint32_t n = kGemmSize;  // constants: the lambdas below use them without capturing
    constexpr size_t elems = size_t(n) * n;
    for (const char* name : {"tune A", "tune B", "tune C"}) keep.emplace_back(ctx, elems * 4, vk::MemoryUsage::Device, name);
    sched.upload(keep[0], random_values(elems, 1).data(), elems * 4);
    sched.upload(keep[1], random_values(elems, 2).data(), elems * 4);
    p.record = [&, nt](vk::Recorder& r, const vk::Tile& t) {
      gemm(ctx, r, matrix(keep[0], n, n), matrix(keep[1], n, n), matrix(keep[2], n, n), nt, 1.0f, 0.0f, {t[0], t[1], t[2]});
    };
    p.output = [&] { return sched.download<float>(keep[2], elems); };
    p.flops = 2.0 * n * n * double(n);
  }
  std::vector<float> reference;
  std::vector<TileTiming> out;
  for (const vk::Tile& tile : candidates) {
    TileTiming t{tile, 0};
    {
      vk::Recorder r = sched.record();
      p.record(r, tile);
      sched.run(r);
    }
    const std::vector<float> got = p.output();
    if (reference.empty()) reference = got;
    if (got.size() == reference.size() && std::memcmp(got.data(), reference.data(), got.size() * 4) == 0)
      t.gflops = p.flops / vk::best_device_seconds(sched, reps, [&](vk::Recorder& r) { p.record(r, tile); }) * 1e-9;
    out.push_back(t);
  }
  return out;
}

const TileTiming& choose_tile(const std::vector<TileTiming>& timed, double min_gain) {
  if (timed.empty()) throw std::invalid_argument("choose_tile: no timings");
  const TileTiming* best = &timed.front();
  for (const TileTiming& c : timed)
    if (c.gflops > best->gflops) best = &c;
  return best->gflops >= min_gain * timed.front().gflops ? *best : timed.front();
}

KernelTiles read_tiles(const vk::Context& ctx) {
  KernelTiles t = builtin_tiles(ctx);
  t.path = tile_path(ctx);
  if (t.path.empty()) return t;
  bool corrupt = false;
  const std::vector<uint8_t> data = vk::read_pipeline_cache(t.path, &corrupt);
  if (corrupt) std::fprintf(stderr, "osop: the tile file '%s' is corrupt; ignoring it\n", t.path.c_str());
  if (data.empty()) return t;
  try {
    const auto j = nlohmann::json::parse(data.begin(), data.end());
    if (j.at("version").get<int>() != kTileFileVersion) return t;
    KernelTiles f = t;
    for (size_t i = 0; i < f.kernels.size(); ++i) {
      const vk::Tile tile = j.at("tiles").at(f.kernels[i]).get<vk::Tile>();
      const auto cands = tile_candidates(ctx, f.kernels[i], !ctx.caps().is_cpu);
      if (std::find(cands.begin(), cands.end(), tile) == cands.end()) return t;  // not one this build offers
      f.tiles[i] = tile;
    }
    f.tuned = true;
    return f;
  } catch (const std::exception&) {
    std::fprintf(stderr, "osop: the tile file '%s' is not valid; ignoring it\n", t.path.c_str());
    return t;
  }
}

KernelTiles tune_tiles(vk::Context& ctx, vk::Scheduler& sched) {
  KernelTiles t = builtin_tiles(ctx);
  nlohmann::json tiles, timings;
  for (size_t i = 0; i < t.kernels.size(); ++i) {
    const std::string& k = t.kernels[i];
    std::vector<TileTiming> timed = time_tiles(ctx, sched, k, tile_candidates(ctx, k, !ctx.caps().is_cpu));
    for (const TileTiming& c : timed) timings[k].push_back({{"tile", describe(c.tile)}, {"gflops", c.gflops}});
    t.tiles[i] = choose_tile(timed).tile;
    tiles[k] = t.tiles[i];
    t.timings.push_back(std::move(timed));
  }
  t.tuned = true;
  t.path = tile_path(ctx);
  if (!t.path.empty()) {
    const nlohmann::json j = {{"version", kTileFileVersion}, {"device", ctx.caps().device_name}, {"tiles", tiles}, {"timings", timings}};
    const std::string text = j.dump(2);
    try {
      vk::write_pipeline_cache(t.path, std::vector<uint8_t>(text.begin(), text.end()), "tile file");
    } catch (const std::exception& e) {
      std::fprintf(stderr, "osop: cannot save the tuned tiles: %s\n", e.what());
      t.path.clear();
    }
  }
  vk::set_tuned_tiles(ctx, as_map(t));
  std::lock_guard<std::mutex> lock(g_mutex);
  g_ensured[ctx.physical_device()] = t;
  return t;
}

KernelTiles ensure_tiles(vk::Context& ctx, vk::Scheduler& sched) {
  {
    std::lock_guard<std::mutex> lock(g_mutex);
    const auto it = g_ensured.find(ctx.physical_device());
    if (it != g_ensured.end()) return it->second;
  }
  KernelTiles t = read_tiles(ctx);
  if (!t.tuned && !t.path.empty()) {
    std::fprintf(stderr, "osop: choosing kernel tiles for %s (once per device; saved in %s)\n",
                 ctx.caps().device_name.c_str(), t.path.c_str());
    const Stopwatch clock;
    t = tune_tiles(ctx, sched);
    std::fprintf(stderr, "osop: tiles %s (%.1f s)\n", t.summary().c_str(), clock.seconds());
    return t;
  }
  if (t.tuned) vk::set_tuned_tiles(ctx, as_map(t));
  std::lock_guard<std::mutex> lock(g_mutex);
  g_ensured[ctx.physical_device()] = t;
  return t;
}

}  // namespace osop
