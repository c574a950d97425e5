// Kernel tiles chosen per device by timing, not hard-wired.
//
// The best register tile depends on the device (lavapipe keeps 32 x 8 GEMM accumulators
// per invocation, a GPU wants workgroups of 64+ and small tiles), so the first time the
// pipeline runs on a device osop times a few candidates of the GEMM (NT and NN) and of
// conv2d and keeps the winners, per device and driver, in the cache folder
// (tiles-<vendor>-<device>-<driver>-<uuid>.bin beside the pipeline cache, osop's checked
// file format: a corrupt file, or one naming a tile this build does not offer, is tuned
// again). Every candidate must reproduce the default tile's output bit for bit (each
// output sums its products in the same order whatever the tile), so the choice changes
// speed only. The chosen tiles go to vk/tile_store.hpp, where the kernels look.
//
// OSOP_TUNE=0 turns tuning and the tile file off (the built-in tiles are used).
#pragma once

#include <string>
#include <vector>

#include "vk/fwd.hpp"
#include "vk/tile_store.hpp"

namespace osop {

// The kernels that are tuned, in file order.
inline const std::vector<std::string> kTunedKernels = {"gemm_nt", "gemm_nn", "conv2d"};

struct TileTiming {
  vk::Tile tile{};
  double gflops = 0;  // 0: rejected (its output differed from the default tile's)
};

struct KernelTiles {
  std::vector<std::string> kernels;  // kTunedKernels
  std::vector<vk::Tile> tiles;       // one per kernel
  bool tuned = false;                // false: the built-in tiles
  std::string path;                  // the tile file ("" when there is none)
  std::vector<std::vector<TileTiming>> timings;  // per kernel, when tuned in this process
  // "gemm_nt 16x32x8, gemm_nn 16x32x2, conv2d 16x8x12"
  std::string summary() const;
};

// The tiles tried for `kernel` (the built-in one first). gpu: the candidates of a GPU
// (workgroups of 64-256), also on lavapipe, where the tests run them.
std::vector<vk::Tile> tile_candidates(const vk::Context& ctx, const std::string& kernel, bool gpu);

// Times every candidate of `kernel` (best of `reps`) and checks its output against the
// built-in tile's.
std::vector<TileTiming> time_tiles(vk::Context& ctx, vk::Scheduler& sched, const std::string& kernel,
                                   const std::vector<vk::Tile>& candidates, int reps = 5);

// The tile a tuning keeps: the built-in one (timed.front()) unless a candidate is at least
// `min_gain` times as fast. Timings on a loaded machine differ by a few per cent between
// runs, and every change of tile makes the driver compile new shader variants, so a tile
// must win clearly to replace the default (docs/lavapipe.md).
constexpr double kMinTileGain = 1.05;
const TileTiming& choose_tile(const std::vector<TileTiming>& timed, double min_gain = kMinTileGain);

// The tile file's tiles when it is valid (tuned = true), else the built-in ones.
KernelTiles read_tiles(const vk::Context& ctx);

// Tunes every kernel now, saves the file (when a cache folder is known) and publishes the
// tiles to vk/tile_store.hpp.
KernelTiles tune_tiles(vk::Context& ctx, vk::Scheduler& sched);

// First use: with tuning on, the file's tiles when valid, else tuned now (a few seconds,
// one line on stderr); published to vk/tile_store.hpp. Cheap after the first call.
KernelTiles ensure_tiles(vk::Context& ctx, vk::Scheduler& sched);

// "16x32x8"
std::string describe(const vk::Tile& t);

}  // namespace osop
