// The device's pipeline cache on disk, so a second process does not compile again what an
// earlier one compiled: $OSOP_CACHE_DIR, else $XDG_CACHE_HOME/osop, else ~/.cache/osop,
// one file per device and driver:
//   pipelines-<vendor>-<device>-<driver version>-<pipelineCacheUUID>.bin
// The file is osop's header (magic, payload size, XXH3-64 of the payload) around the bytes
// vkGetPipelineCacheData returned; a file whose check fails is ignored (and replaced at
// exit), never handed to the driver. Written atomically (temporary + rename), so
// processes that exit together leave one whole file. OSOP_PIPELINE_CACHE=0 turns it off.
// Note: lavapipe (Mesa 22.3) returns only the 32-byte Vulkan header from
// vkGetPipelineCacheData; it keeps compiled shaders in Mesa's own disk cache instead.
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <string>
#include <vector>

namespace osop::vk {

// osop's cache file for this device and driver, named <prefix>-<vendor>-<device>-<driver
// version>-<pipelineCacheUUID>.bin in the cache folder ("" when no folder is known). The
// pipeline cache and the tuned kernel tiles (pipeline/tile_tuning.hpp) use it.
std::string device_cache_path(const VkPhysicalDeviceProperties& props, const std::string& prefix);

// The pipeline cache file for this device ("" when persistence is off or no cache folder
// is known).
std::string pipeline_cache_path(const VkPhysicalDeviceProperties& props);

// The payload of a valid cache file; empty when it is absent. A corrupt file (bad magic,
// size or checksum) gives empty and sets *corrupt.
std::vector<uint8_t> read_pipeline_cache(const std::string& path, bool* corrupt = nullptr);

// Writes `data` (vkGetPipelineCacheData's bytes, or any payload) with osop's header,
// atomically; throws on failure naming `what`.
void write_pipeline_cache(const std::string& path, const std::vector<uint8_t>& data,
                          const char* what = "pipeline cache");

}  // namespace osop::vk
