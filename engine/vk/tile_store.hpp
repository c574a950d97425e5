// The register tiles this process uses per device and kernel ("gemm_nt", "gemm_nn",
// "conv2d"): workgroup size x rows x columns per invocation. Filled by the tuner
// (pipeline/tile_tuning.hpp: timed on the device's first use, kept in a file); a kernel
// asks here first and falls back to its built-in default. Only speed depends on it: every
// tile a tuner may store gives the default tile's results bit for bit.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <optional>
#include <string>

#include "vk/fwd.hpp"

namespace osop::vk {

using Tile = std::array<uint32_t, 3>;  // workgroup, tm, tn

// The tile set for `kernel` on this context's device, if any.
std::optional<Tile> tuned_tile(const Context& ctx, const std::string& kernel);

// Replaces this device's tiles for the rest of the process.
void set_tuned_tiles(const Context& ctx, const std::map<std::string, Tile>& tiles);

// Every tile set for this device (empty when none).
std::map<std::string, Tile> tuned_tiles(const Context& ctx);

}  // namespace osop::vk
