#include "kernels/gemm_tuning.hpp"

#include <nlohmann/json.hpp>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <mutex>
#include <random>

#include "io/stopwatch.hpp"
#include "vk/buffer.hpp"
#include "vk/context.hpp"
#include "vk/pipeline_cache.hpp"
#include "vk/recorder.hpp"
#include "vk/scheduler.hpp"

namespace osop {
namespace {

constexpr int kTileFileVersion = 1;
constexpr uint32_t kTuneSize = 512;  // M = N = K of the timed product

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

nlohmann::json to_json(const GemmConfig& c) { return {{"workgroup", c.workgroup}, {"tm", c.tm}, {"tn", c.tn}}; }

GemmConfig from_json(const nlohmann::json& j) {
  return {j.at("workgroup").get<uint32_t>(), j.at("tm").get<uint32_t>(), j.at("tn").get<uint32_t>()};
}

bool is_candidate(const vk::Context& ctx, bool nt, const GemmConfig& c) {
  for (const GemmConfig& k : gemm_tile_candidates(ctx, nt))
    if (k.workgroup == c.workgroup && k.tm == c.tm && k.tn == c.tn) return true;
  return false;
}

// The tile file's tiles, or nothing when it is absent, corrupt, of another version or
// names a tile this build does not offer (then it is tuned again).
bool read_tiles(const vk::Context& ctx, const std::string& path, GemmTiles& out) {
  if (path.empty()) return false;
  bool corrupt = false;
  const std::vector<uint8_t> data = vk::read_pipeline_cache(path, &corrupt);
  if (corrupt) std::fprintf(stderr, "osop: the tile file '%s' is corrupt; tuning again\n", path.c_str());
  if (data.empty()) return false;
  try {
    const auto j = nlohmann::json::parse(data.begin(), data.end());
    if (j.at("version").get<int>() != kTileFileVersion) return false;
    GemmTiles t;
    t.nt = from_json(j.at("gemm_nt"));
    t.nn = from_json(j.at("gemm_nn"));
    if (!is_candidate(ctx, true, t.nt) || !is_candidate(ctx, false, t.nn)) return false;
    t.tuned = true;
    t.path = path;
    out = t;
    return true;
  } catch (const std::exception&) {
    std::fprintf(stderr, "osop: the tile file '%s' is not valid; tuning again\n", path.c_str());
    return false;
  }
}

std::mutex g_mutex;
std::map<VkPhysicalDevice, GemmTiles> g_tiles;  // per process and device

GemmTiles defaults(const vk::Context& ctx) {
  GemmTiles t;
  t.nt = default_gemm_config(ctx, true);
  t.nn = default_gemm_config(ctx, false);
  return t;
}

std::vector<float> random_values(size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  std::vector<float> v(n);
  for (auto& e : v) e = u(rng);
  return v;
}

}  // namespace

std::string describe(const GemmConfig& c) {
  return std::to_string(c.workgroup) + "x" + std::to_string(c.tm) + "x" + std::to_string(c.tn);
}

std::vector<GemmConfig> gemm_tile_candidates(const vk::Context& ctx, bool b_transposed) {
  std::vector<GemmConfig> c = {default_gemm_config(ctx, b_transposed)};
  const auto& caps = ctx.caps();
  const uint32_t w = caps.subgroup_size;
  if (caps.is_cpu) {
    // One workgroup = one SIMD vector; the tile is what LLVM keeps (docs/lavapipe.md).
    if (b_transposed)
      for (GemmConfig k : {GemmConfig{w, 32, 8}, GemmConfig{w, 32, 6}, GemmConfig{w, 32, 4}, GemmConfig{w, 16, 8}})
        c.push_back(k);
    else
      for (GemmConfig k : {GemmConfig{w, 8, 2}, GemmConfig{w, 16, 2}, GemmConfig{w, 16, 4}, GemmConfig{w, 32, 2}})
        c.push_back(k);
  } else {
    for (uint32_t wg : {64u, 128u, 256u})
      for (GemmConfig k : b_transposed ? std::vector<GemmConfig>{{wg, 4, 4}, {wg, 8, 4}, {wg, 4, 2}}
                                       : std::vector<GemmConfig>{{wg, 4, 1}, {wg, 8, 1}, {wg, 4, 2}})
        c.push_back(k);
  }
  // The default is first; drop its repeats.
  std::vector<GemmConfig> out;
  for (const GemmConfig& k : c) {
    bool seen = false;
    for (const GemmConfig& o : out) seen = seen || (o.workgroup == k.workgroup && o.tm == k.tm && o.tn == k.tn);
    if (!seen) out.push_back(k);
  }
  return out;
}

std::vector<TileTiming> time_gemm_tiles(vk::Context& ctx, vk::Scheduler& sched, bool nt, int reps) {
  const uint32_t n = kTuneSize;
  const size_t elems = size_t(n) * n;
  vk::Buffer a(ctx, elems * 4, vk::MemoryUsage::Device, "tune A"), b(ctx, elems * 4, vk::MemoryUsage::Device, "tune B"),
      c(ctx, elems * 4, vk::MemoryUsage::Device, "tune C");
  sched.upload(a, random_values(elems, 1).data(), elems * 4);
  sched.upload(b, random_values(elems, 2).data(), elems * 4);
  const MatrixView av = matrix(a, n, n), bv = matrix(b, n, n), cv = matrix(c, n, n);
  std::vector<float> reference;
  std::vector<TileTiming> out;
  for (const GemmConfig& cfg : gemm_tile_candidates(ctx, nt)) {
    TileTiming t{cfg, 0};
    {
      vk::Recorder r = sched.record();
      gemm(ctx, r, av, bv, cv, nt, 1.0f, 0.0f, cfg);
      sched.run(r);
    }
    const std::vector<float> got = sched.download<float>(c, elems);
    if (reference.empty()) reference = got;
    if (std::memcmp(got.data(), reference.data(), elems * 4) == 0) {
      double best = 1e30;
      for (int i = 0; i < reps; ++i) {
        vk::Recorder r = sched.record(vk::Profiling::Total);
        gemm(ctx, r, av, bv, cv, nt, 1.0f, 0.0f, cfg);
        auto prof = r.profile();
        sched.run(r);
        best = std::min(best, prof->total_ms * 1e-3);
      }
      t.gflops = 2.0 * n * n * double(n) / best * 1e-9;
    }
    out.push_back(t);
  }
  return out;
}

GemmTiles read_gemm_tiles(const vk::Context& ctx) {
  GemmTiles t = defaults(ctx);
  read_tiles(ctx, tile_path(ctx), t);
  return t;
}

GemmTiles current_gemm_tiles(vk::Context& ctx) {
  std::lock_guard<std::mutex> lock(g_mutex);
  auto it = g_tiles.find(ctx.physical_device());
  if (it != g_tiles.end()) return it->second;
  const GemmTiles t = read_gemm_tiles(ctx);
  g_tiles[ctx.physical_device()] = t;
  return t;
}

TuneReport tune_gemm_tiles(vk::Context& ctx, vk::Scheduler& sched) {
  TuneReport report;
  GemmTiles& t = report.tiles;
  t = defaults(ctx);
  nlohmann::json timings;
  for (bool nt : {true, false}) {
    std::vector<TileTiming>& timed = nt ? report.nt : report.nn;
    timed = time_gemm_tiles(ctx, sched, nt);
    const TileTiming* best = &timed.front();
    for (const TileTiming& k : timed) {
      if (k.gflops > best->gflops) best = &k;
      timings[nt ? "gemm_nt" : "gemm_nn"].push_back({{"tile", describe(k.cfg)}, {"gflops", k.gflops}});
    }
    (nt ? t.nt : t.nn) = best->cfg;
  }
  t.tuned = true;
  t.path = tile_path(ctx);
  if (!t.path.empty()) {
    const nlohmann::json j = {{"version", kTileFileVersion},
                              {"device", ctx.caps().device_name},
                              {"size", kTuneSize},
                              {"gemm_nt", to_json(t.nt)},
                              {"gemm_nn", to_json(t.nn)},
                              {"timings", timings}};
    const std::string text = j.dump(2);
    try {
      vk::write_pipeline_cache(t.path, std::vector<uint8_t>(text.begin(), text.end()), "tile file");
    } catch (const std::exception& e) {
      std::fprintf(stderr, "osop: cannot save the tuned tiles: %s\n", e.what());
      t.path.clear();
    }
  }
  std::lock_guard<std::mutex> lock(g_mutex);
  g_tiles[ctx.physical_device()] = t;
  return report;
}

GemmTiles ensure_gemm_tiles(vk::Context& ctx, vk::Scheduler& sched) {
  const GemmTiles t = current_gemm_tiles(ctx);
  if (t.tuned || !tuning_enabled() || tile_path(ctx).empty()) return t;
  std::fprintf(stderr, "osop: choosing GEMM tiles for %s (once per device; saved in %s)\n",
               ctx.caps().device_name.c_str(), tile_path(ctx).c_str());
  const Stopwatch clock;
  const GemmTiles tuned = tune_gemm_tiles(ctx, sched).tiles;
  std::fprintf(stderr, "osop: GEMM tiles NT %s, NN %s (%.1f s)\n", describe(tuned.nt).c_str(), describe(tuned.nn).c_str(),
               clock.seconds());
  return tuned;
}

}  // namespace osop
