// The SPIR-V modules compiled from shaders/ and embedded at build time
// (shaders/CMakeLists.txt declares them; cmake/EmbedSpirv.cmake writes the table).
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace osop::vk {

namespace detail {
struct ShaderBlob {
  const char* name;
  const uint32_t* words;
  size_t word_count;
};
extern const ShaderBlob k_shader_blobs[];
extern const size_t k_shader_blob_count;
}  // namespace detail

// A compiled variant, as the generated table names it (vk/shader_table.hpp: one struct per
// shader source with its specialization-constant ids, one constant per variant).
struct Shader {
  const char* name;
};

// The module of variant `name`; throws osop::vk::Error naming the known variants if absent.
std::span<const uint32_t> shader_spirv(const std::string& name);
std::vector<std::string> shader_names();

}  // namespace osop::vk
