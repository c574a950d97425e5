// GEMM tiles chosen per device by timing, not hard-wired.
//
// The best register tile depends on the device (lavapipe keeps 32 x 8 accumulators per
// invocation, a GPU wants workgroups of 64+ and small tiles), so osop times a few candidates
// on first use and keeps the winner per device and driver in the cache folder
// (tiles-<vendor>-<device>-<driver>-<uuid>.bin beside the pipeline cache, osop's checked
// file format: a corrupt file is ignored and tuned again). Every candidate must reproduce
// the default tile's output bit for bit (each output sums its products in the same order
// whatever the tile), so the choice changes speed only, never results.
//
// OSOP_TUNE=0 turns tuning and the tile file off (the built-in defaults are used).
#pragma once

#include <string>
#include <vector>

#include "kernels/gemm.hpp"
#include "vk/fwd.hpp"

namespace osop {

struct GemmTiles {
  GemmConfig nt, nn;
  bool tuned = false;  // false: the built-in defaults
  std::string path;    // the tile file ("" when there is none)
};

struct TileTiming {
  GemmConfig cfg;
  double gflops = 0;  // 0: rejected (its output differed from the default tile's)
};

// The tiles tried on this device for a layout (the default first).
std::vector<GemmConfig> gemm_tile_candidates(const vk::Context& ctx, bool b_transposed);

// Times every candidate on a 512^3 product (best of `reps`) and checks each one's output
// against the default tile's.
std::vector<TileTiming> time_gemm_tiles(vk::Context& ctx, vk::Scheduler& sched, bool b_transposed, int reps = 3);

// The tile file's tiles when it is valid (tuned = true), else the defaults; reads the file
// every call (a corrupt one is reported on stderr).
GemmTiles read_gemm_tiles(const vk::Context& ctx);

// The tiles gemm() uses on this device when its GemmConfig is zero: read_gemm_tiles, once
// per process and device (or what this process tuned). Never tunes.
GemmTiles current_gemm_tiles(vk::Context& ctx);

// First use: when tuning is on and no valid tile file exists, tunes now (a few seconds,
// one line on stderr), saves the file and returns the result; else current_gemm_tiles.
GemmTiles ensure_gemm_tiles(vk::Context& ctx, vk::Scheduler& sched);

struct TuneReport {
  GemmTiles tiles;
  std::vector<TileTiming> nt, nn;  // every candidate's timing
};

// Tunes again whatever the file holds, saves it (when a cache folder is known) and returns
// the tiles with every candidate's timing.
TuneReport tune_gemm_tiles(vk::Context& ctx, vk::Scheduler& sched);

// "WGxTMxTN", e.g. "16x32x8".
std::string describe(const GemmConfig& cfg);

}  // namespace osop
