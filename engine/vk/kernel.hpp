// A compute kernel: one embedded SPIR-V variant specialised with constants, turned into a
// pipeline with its descriptor-set and pipeline layouts derived from reflection.
// Specialization constants 0, 1, 2 are the workgroup size (local_size_{x,y,z}_id) by
// convention; kernels declare further constants from id 3 on.
#pragma once

#include <vulkan/vulkan.h>

#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "vk/shader_registry.hpp"
#include "vk/spirv_reflect.hpp"

namespace osop::vk {

class Context;

inline VkDescriptorType descriptor_type(BindingKind k) {
  switch (k) {
    case BindingKind::StorageBuffer: return VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
    case BindingKind::UniformBuffer: return VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER;
    case BindingKind::UniformTexelBuffer: return VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER;
    case BindingKind::StorageTexelBuffer: return VK_DESCRIPTOR_TYPE_STORAGE_TEXEL_BUFFER;
  }
  return VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
}

// (specialization constant id, 32-bit value) pairs.
using SpecConstants = std::vector<std::pair<uint32_t, uint32_t>>;

class Kernel {
 public:
  Kernel(Context& ctx, const std::string& variant, const SpecConstants& spec);
  ~Kernel();
  Kernel(const Kernel&) = delete;
  Kernel& operator=(const Kernel&) = delete;

  const std::string& name() const { return name_; }
  const Reflection& reflection() const { return refl_; }
  // The workgroup size after specialization.
  const std::array<uint32_t, 3>& local_size() const { return local_size_; }
  VkPipeline pipeline() const { return pipeline_; }
  VkPipelineLayout layout() const { return layout_; }
  VkDescriptorSetLayout set_layout() const { return set_layout_; }

 private:
  void release();
  Context& ctx_;
  std::string name_;
  Reflection refl_;
  std::array<uint32_t, 3> local_size_{1, 1, 1};
  VkShaderModule module_ = VK_NULL_HANDLE;
  VkDescriptorSetLayout set_layout_ = VK_NULL_HANDLE;
  VkPipelineLayout layout_ = VK_NULL_HANDLE;
  VkPipeline pipeline_ = VK_NULL_HANDLE;
};

// Pipelines are created once per (variant, constants) and live as long as the Context,
// through a VkPipelineCache kept on disk between processes (vk/pipeline_cache.hpp).
class KernelCache {
 public:
  explicit KernelCache(Context& ctx);
  ~KernelCache();
  // A variant of the generated table (vk/shader_table.hpp) with constants by its ids, e.g.
  //   get(shaders::gemm_nt, {{shaders::Gemm::local_size_x, 64}, {shaders::Gemm::tm, 8}})
  Kernel& get(const Shader& shader, const SpecConstants& spec = {});
  VkPipelineCache pipeline_cache() const { return cache_; }
  const std::string& pipeline_cache_file() const { return path_; }  // "" when not persisted

 private:
  Context& ctx_;
  VkPipelineCache cache_ = VK_NULL_HANDLE;
  std::string path_;
  size_t created_ = 0;
  std::map<std::pair<std::string, SpecConstants>, std::unique_ptr<Kernel>> kernels_;
};

}  // namespace osop::vk
