#include "vk/tile_store.hpp"

#include <mutex>

#include "vk/context.hpp"

namespace osop::vk {
namespace {
std::mutex g_mutex;
std::map<VkPhysicalDevice, std::map<std::string, Tile>> g_tiles;
}  // namespace

std::optional<Tile> tuned_tile(const Context& ctx, const std::string& kernel) {
  std::lock_guard<std::mutex> lock(g_mutex);
  const auto d = g_tiles.find(ctx.physical_device());
  if (d == g_tiles.end()) return std::nullopt;
  const auto t = d->second.find(kernel);
  if (t == d->second.end()) return std::nullopt;
  return t->second;
}

void set_tuned_tiles(const Context& ctx, const std::map<std::string, Tile>& tiles) {
  std::lock_guard<std::mutex> lock(g_mutex);
  g_tiles[ctx.physical_device()] = tiles;
}

std::map<std::string, Tile> tuned_tiles(const Context& ctx) {
  std::lock_guard<std::mutex> lock(g_mutex);
  const auto d = g_tiles.find(ctx.physical_device());
  return d == g_tiles.end() ? std::map<std::string, Tile>{} : d->second;
}

}  // namespace osop::vk
