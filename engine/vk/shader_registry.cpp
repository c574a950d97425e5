#include "vk/shader_registry.hpp"

#include "vk/error.hpp"

namespace osop::vk {

std::span<const uint32_t> shader_spirv(const std::string& name) {
  for (size_t i = 0; i < detail::k_shader_blob_count; ++i)
    if (name == detail::k_shader_blobs[i].name)
      return {detail::k_shader_blobs[i].words, detail::k_shader_blobs[i].word_count};
  std::string known;
  for (const auto& n : shader_names()) known += " " + n;
  throw Error("unknown shader variant '" + name + "'; embedded variants:" + known);
}

std::vector<std::string> shader_names() {
  std::vector<std::string> out;
  for (size_t i = 0; i < detail::k_shader_blob_count; ++i)
    out.push_back(detail::k_shader_blobs[i].name);
  return out;
}

}  // namespace osop::vk
