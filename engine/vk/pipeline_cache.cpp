#include "vk/pipeline_cache.hpp"

#include <xxhash.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "io/text_file.hpp"

namespace osop::vk {
namespace {

constexpr char kMagic[8] = {'O', 'S', 'O', 'P', 'P', 'I', 'P', '1'};
struct FileHeader {
  char magic[8];
  uint64_t payload_bytes;
  uint64_t payload_hash;  // XXH3-64
};

std::string cache_dir() {
  if (const char* d = std::getenv("OSOP_CACHE_DIR"); d && *d) return d;
  if (const char* x = std::getenv("XDG_CACHE_HOME"); x && *x) return std::string(x) + "/osop";
  if (const char* h = std::getenv("HOME"); h && *h) return std::string(h) + "/.cache/osop";
  return "";
}

}  // namespace

std::string device_cache_path(const VkPhysicalDeviceProperties& props, const std::string& prefix) {
  const std::string dir = cache_dir();
  if (dir.empty()) return "";
  char name[160];
  int n = std::snprintf(name, sizeof name, "%s-%04x-%04x-%08x-", prefix.c_str(), props.vendorID, props.deviceID,
                        props.driverVersion);
  for (uint8_t b : props.pipelineCacheUUID) n += std::snprintf(name + n, sizeof name - size_t(n), "%02x", b);
  std::snprintf(name + n, sizeof name - size_t(n), ".bin");
  return (std::filesystem::path(dir) / name).string();
}

std::string pipeline_cache_path(const VkPhysicalDeviceProperties& props) {
  if (const char* v = std::getenv("OSOP_PIPELINE_CACHE"); v && std::strcmp(v, "0") == 0) return "";
  return device_cache_path(props, "pipelines");
}

std::vector<uint8_t> read_pipeline_cache(const std::string& path, bool* corrupt) {
  if (corrupt) *corrupt = false;
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  if (ec) return {};
  const auto bad = [&] {
    if (corrupt) *corrupt = true;
    return std::vector<uint8_t>{};
  };
  FileHeader h{};
  std::ifstream in(path, std::ios::binary);
  if (!in.read(reinterpret_cast<char*>(&h), sizeof h) || std::memcmp(h.magic, kMagic, 8) != 0 ||
      h.payload_bytes != size - sizeof h)
    return bad();
  std::vector<uint8_t> data(h.payload_bytes);
  if (!in.read(reinterpret_cast<char*>(data.data()), std::streamsize(data.size())) ||
      XXH3_64bits(data.data(), data.size()) != h.payload_hash)
    return bad();
  return data;
}

void write_pipeline_cache(const std::string& path, const std::vector<uint8_t>& data, const char* what) {
  std::filesystem::create_directories(std::filesystem::path(path).parent_path());
  FileHeader h{};
  std::memcpy(h.magic, kMagic, 8);
  h.payload_bytes = data.size();
  h.payload_hash = XXH3_64bits(data.data(), data.size());
  write_file_atomic(path, [&](std::ostream& out) {
    out.write(reinterpret_cast<const char*>(&h), sizeof h);
    out.write(reinterpret_cast<const char*>(data.data()), std::streamsize(data.size()));
  }, what);
}

}  // namespace osop::vk
