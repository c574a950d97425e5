// Just enough SPIR-V reflection for the dispatch checks: descriptor bindings (with their
// read/write access from NonWritable/NonReadable), the push-constant block size, the
// workgroup size and which specialization constants set it. Written for the modules
// glslang emits for osop's compute shaders (set 0, storage/uniform buffers).
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace osop::vk {

// Texel buffers (GLSL samplerBuffer / imageBuffer) are bound from a BufferSpan with a
// view format; on lavapipe their fetches are vector gathers, much cheaper than SSBO loads.
enum class BindingKind { StorageBuffer, UniformBuffer, UniformTexelBuffer, StorageTexelBuffer };

struct ReflectedBinding {
  uint32_t set = 0;
  uint32_t binding = 0;
  BindingKind kind = BindingKind::StorageBuffer;
  bool readable = true;
  bool writable = true;
  std::string name;  // the block's instance name, for error messages
};

// A specialization constant the module declares (layout(constant_id = N) const T NAME, or
// local_size_{x,y,z}_id, named local_size_x ... here).
struct SpecConstant {
  uint32_t id = 0;
  std::string name;
  enum class Type { Bool, Int, Uint, Float } type = Type::Uint;
  uint32_t default_value = 0;  // the 32-bit pattern the module gives it
};

struct Reflection {
  std::vector<ReflectedBinding> bindings;  // sorted by binding
  uint32_t push_constant_size = 0;         // bytes; 0 when the shader has no block
  std::array<uint32_t, 3> local_size{1, 1, 1};
  std::array<int, 3> local_size_spec_id{-1, -1, -1};  // SpecId that sets each, or -1
  std::vector<SpecConstant> spec_constants;           // sorted by id
  const SpecConstant* spec_constant(uint32_t id) const;  // null when not declared
};

// Throws osop::vk::Error on a module that is not SPIR-V or uses what this does not handle.
Reflection reflect_spirv(std::span<const uint32_t> words);

}  // namespace osop::vk
