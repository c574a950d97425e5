#include "vk/kernel.hpp"

#include <algorithm>
#include <cstdio>

#include "vk/context.hpp"
#include "vk/error.hpp"
#include "vk/pipeline_cache.hpp"
#include "vk/shader_registry.hpp"

namespace osop::vk {
namespace {

// Every id in `spec` must be one the module declares (SPIR-V reflection), once, and a bool
// constant gets 0 or 1; throws osop::vk::Error naming the variant and what it declares.
void check_spec_constants(const std::string& variant, const Reflection& refl, const SpecConstants& spec) {
  auto declared = [&] {
    std::string s;
    for (const auto& c : refl.spec_constants) s += (s.empty() ? "" : ", ") + std::to_string(c.id) + " " + c.name;
    return s.empty() ? std::string("none") : s;
  };
  for (size_t i = 0; i < spec.size(); ++i) {
    const auto [id, value] = spec[i];
    const SpecConstant* c = refl.spec_constant(id);
    if (!c)
      throw Error("kernel '" + variant + "': specialization constant id " + std::to_string(id) +
                  " is not declared by the shader (it declares " + declared() + ")");
    for (size_t j = 0; j < i; ++j)
      if (spec[j].first == id) throw Error("kernel '" + variant + "': specialization constant " + c->name + " is given twice");
    if (c->type == SpecConstant::Type::Bool && value > 1)
      throw Error("kernel '" + variant + "': specialization constant " + c->name + " is a bool, given " + std::to_string(value));
  }
}

}  // namespace

Kernel::Kernel(Context& ctx, const std::string& variant, const SpecConstants& spec)
    : ctx_(ctx), name_(variant) {
  const auto words = shader_spirv(variant);
  refl_ = reflect_spirv(words);
  check_spec_constants(variant, refl_, spec);
  local_size_ = refl_.local_size;
  for (const auto& [id, value] : spec)
    for (int d = 0; d < 3; ++d)
      if (refl_.local_size_spec_id[d] == static_cast<int>(id)) local_size_[d] = value;

  const Capabilities& caps = ctx.caps();
  const uint64_t invocations = uint64_t(local_size_[0]) * local_size_[1] * local_size_[2];
  for (int d = 0; d < 3; ++d)
    if (local_size_[d] == 0 || local_size_[d] > caps.max_workgroup_size[d])
      throw Error("kernel '" + variant + "': workgroup size " + std::to_string(local_size_[d]) +
                  " in dimension " + std::to_string(d) + " exceeds the device limit " +
                  std::to_string(caps.max_workgroup_size[d]));
  if (invocations > caps.max_workgroup_invocations)
    throw Error("kernel '" + variant + "': " + std::to_string(invocations) +
                " invocations per workgroup exceed the device limit " +
                std::to_string(caps.max_workgroup_invocations));
  if (refl_.push_constant_size > caps.max_push_constants)
    throw Error("kernel '" + variant + "': push constants exceed the device limit");

  try {
    VkShaderModuleCreateInfo mci{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
    mci.codeSize = words.size() * sizeof(uint32_t);
    mci.pCode = words.data();
    OSOP_VK_CHECK(vkCreateShaderModule(ctx.device(), &mci, nullptr, &module_));

    std::vector<VkDescriptorSetLayoutBinding> lb;
    for (const auto& b : refl_.bindings) {
      VkDescriptorSetLayoutBinding x{};
      x.binding = b.binding;
      x.descriptorType = descriptor_type(b.kind);
      x.descriptorCount = 1;
      x.stageFlags = VK_SHADER_STAGE_COMPUTE_BIT;
      lb.push_back(x);
    }
    VkDescriptorSetLayoutCreateInfo dci{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO};
    dci.bindingCount = static_cast<uint32_t>(lb.size());
    dci.pBindings = lb.data();
    OSOP_VK_CHECK(vkCreateDescriptorSetLayout(ctx.device(), &dci, nullptr, &set_layout_));

    VkPushConstantRange pcr{VK_SHADER_STAGE_COMPUTE_BIT, 0, refl_.push_constant_size};
    VkPipelineLayoutCreateInfo pci{VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO};
    pci.setLayoutCount = 1;
    pci.pSetLayouts = &set_layout_;
    pci.pushConstantRangeCount = refl_.push_constant_size ? 1 : 0;
    pci.pPushConstantRanges = &pcr;
    OSOP_VK_CHECK(vkCreatePipelineLayout(ctx.device(), &pci, nullptr, &layout_));

    std::vector<VkSpecializationMapEntry> entries;
    std::vector<uint32_t> data;
    for (const auto& [id, value] : spec) {
      entries.push_back({id, static_cast<uint32_t>(data.size() * 4), 4});
      data.push_back(value);
    }
    VkSpecializationInfo si{static_cast<uint32_t>(entries.size()), entries.data(),
                            data.size() * 4, data.data()};
    VkComputePipelineCreateInfo cci{VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO};
    // vkCmdDispatchBase (Vulkan 1.1): the recorder splits a grid beyond the device's
    // group-count limit into several dispatches with a base group, unseen by the shader.
    cci.flags = VK_PIPELINE_CREATE_DISPATCH_BASE_BIT;
    cci.stage.sType = VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO;
    cci.stage.stage = VK_SHADER_STAGE_COMPUTE_BIT;
    cci.stage.module = module_;
    cci.stage.pName = "main";
    cci.stage.pSpecializationInfo = entries.empty() ? nullptr : &si;
    cci.layout = layout_;
    OSOP_VK_CHECK(vkCreateComputePipelines(ctx.device(), ctx.kernels().pipeline_cache(), 1, &cci,
                                           nullptr, &pipeline_));
  } catch (...) {
    release();
    throw;
  }
}

Kernel::~Kernel() { release(); }

void Kernel::release() {
  VkDevice d = ctx_.device();
  if (pipeline_) vkDestroyPipeline(d, pipeline_, nullptr);
  if (layout_) vkDestroyPipelineLayout(d, layout_, nullptr);
  if (set_layout_) vkDestroyDescriptorSetLayout(d, set_layout_, nullptr);
  if (module_) vkDestroyShaderModule(d, module_, nullptr);
  pipeline_ = VK_NULL_HANDLE;
  layout_ = VK_NULL_HANDLE;
  set_layout_ = VK_NULL_HANDLE;
  module_ = VK_NULL_HANDLE;
}

KernelCache::KernelCache(Context& ctx) : ctx_(ctx) {
  VkPhysicalDeviceProperties props{};
  vkGetPhysicalDeviceProperties(ctx.physical_device(), &props);
  path_ = pipeline_cache_path(props);
  bool corrupt = false;
  const std::vector<uint8_t> initial = path_.empty() ? std::vector<uint8_t>{} : read_pipeline_cache(path_, &corrupt);
  if (corrupt) std::fprintf(stderr, "osop: the pipeline cache '%s' is corrupt; ignoring it (it is rewritten at exit)\n", path_.c_str());
  VkPipelineCacheCreateInfo ci{VK_STRUCTURE_TYPE_PIPELINE_CACHE_CREATE_INFO};
  ci.initialDataSize = initial.size();
  ci.pInitialData = initial.empty() ? nullptr : initial.data();
  OSOP_VK_CHECK(vkCreatePipelineCache(ctx.device(), &ci, nullptr, &cache_));
}

KernelCache::~KernelCache() {
  kernels_.clear();
  if (!cache_) return;
  // Saved only when this process compiled something (a process that found every pipeline
  // in the cache leaves the file as it was).
  if (!path_.empty() && created_ > 0) {
    size_t size = 0;
    std::vector<uint8_t> data;
    if (vkGetPipelineCacheData(ctx_.device(), cache_, &size, nullptr) == VK_SUCCESS) {
      data.resize(size);
      if (vkGetPipelineCacheData(ctx_.device(), cache_, &size, data.data()) == VK_SUCCESS) {
        data.resize(size);
        try {
          write_pipeline_cache(path_, data);
        } catch (const std::exception& e) {
          std::fprintf(stderr, "osop: cannot save the pipeline cache: %s\n", e.what());
        }
      }
    }
  }
  vkDestroyPipelineCache(ctx_.device(), cache_, nullptr);
}

Kernel& KernelCache::get(const Shader& shader, const SpecConstants& spec) {
  const std::string variant = shader.name;
  SpecConstants key = spec;
  std::sort(key.begin(), key.end());
  auto it = kernels_.find({variant, key});
  if (it != kernels_.end()) return *it->second;
  auto k = std::make_unique<Kernel>(ctx_, variant, key);
  ++created_;
  Kernel& ref = *k;
  kernels_.emplace(std::make_pair(variant, key), std::move(k));
  return ref;
}

}  // namespace osop::vk
