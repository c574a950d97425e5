#include "vk/spirv_reflect.hpp"

#include <algorithm>
#include <functional>
#include <map>
#include <unordered_map>

#include "vk/error.hpp"

namespace osop::vk {
namespace {

// SPIR-V opcodes, decorations and enums used here (SPIR-V spec, section 3).
enum : uint32_t {
  OpName = 5,
  OpExecutionMode = 16,
  OpTypeInt = 21,
  OpTypeFloat = 22,
  OpTypeVector = 23,
  OpTypeImage = 25,
  OpTypeSampledImage = 27,
  OpTypeMatrix = 24,
  OpTypeArray = 28,
  OpTypeRuntimeArray = 29,
  OpTypeStruct = 30,
  OpTypePointer = 32,
  OpTypeBool = 20,
  OpSpecConstantTrue = 48,
  OpSpecConstantFalse = 49,
  OpConstant = 43,
  OpConstantComposite = 44,
  OpSpecConstant = 50,
  OpSpecConstantComposite = 51,
  OpVariable = 59,
  OpDecorate = 71,
  OpMemberDecorate = 72,
};
enum : uint32_t {
  DecSpecId = 1,
  DecBlock = 2,
  DecBufferBlock = 3,
  DecArrayStride = 6,
  DecBuiltIn = 11,
  DecNonWritable = 24,
  DecNonReadable = 25,
  DecBinding = 33,
  DecDescriptorSet = 34,
  DecOffset = 35,
};
constexpr uint32_t kBuiltInWorkgroupSize = 25;
constexpr uint32_t kModeLocalSize = 17;
constexpr uint32_t kStorageUniformConstant = 0, kStorageUniform = 2, kStoragePushConstant = 9, kStorageStorageBuffer = 12;

struct Type {
  uint32_t op = 0;
  std::vector<uint32_t> args;  // operands after the result id
};

}  // namespace

Reflection reflect_spirv(std::span<const uint32_t> w) {
  if (w.size() < 5 || w[0] != 0x07230203u) throw Error("not a SPIR-V module (bad magic number)");
  std::unordered_map<uint32_t, Type> types;
  std::unordered_map<uint32_t, uint32_t> constants, spec_ids, builtins, bindings, sets;
  std::unordered_map<uint32_t, std::string> names;
  std::unordered_map<uint32_t, std::vector<uint32_t>> composites;
  std::unordered_map<uint32_t, bool> block_buffer;  // struct id -> BufferBlock decorated
  std::map<std::pair<uint32_t, uint32_t>, uint32_t> member_offset;
  std::unordered_map<uint32_t, uint32_t> array_stride;
  std::unordered_map<uint32_t, bool> nonwritable, nonreadable;  // id (var or struct)
  std::vector<std::pair<uint32_t, uint32_t>> variables;          // (id, pointer type)
  std::array<uint32_t, 3> mode_local{1, 1, 1};
  std::vector<std::pair<uint32_t, uint32_t>> spec_scalars;  // (result id, result type) of scalar spec constants
  std::unordered_map<uint32_t, bool> spec_bools;           // bool spec constant id -> default

  for (size_t i = 5; i < w.size();) {
    const uint32_t op = w[i] & 0xffffu, n = w[i] >> 16;
    if (n == 0 || i + n > w.size()) throw Error("truncated SPIR-V instruction");
    const uint32_t* a = &w[i + 1];
    switch (op) {
      case OpName:
        names[a[0]] = reinterpret_cast<const char*>(a + 1);
        break;
      case OpExecutionMode:
        if (a[1] == kModeLocalSize) mode_local = {a[2], a[3], a[4]};
        break;
      case OpTypeBool:
      case OpTypeInt:
      case OpTypeFloat:
      case OpTypeVector:
      case OpTypeMatrix:
      case OpTypeArray:
      case OpTypeRuntimeArray:
      case OpTypeStruct:
      case OpTypePointer:
      case OpTypeImage:
      case OpTypeSampledImage:
        types[a[0]] = {op, std::vector<uint32_t>(a + 1, a + n - 1)};
        break;
      case OpSpecConstant:
        spec_scalars.emplace_back(a[1], a[0]);
        [[fallthrough]];
      case OpConstant:
        constants[a[1]] = a[2];
        break;
      case OpSpecConstantTrue:
      case OpSpecConstantFalse:
        spec_scalars.emplace_back(a[1], a[0]);
        spec_bools[a[1]] = op == OpSpecConstantTrue;
        break;
      case OpConstantComposite:
      case OpSpecConstantComposite:
        composites[a[1]] = std::vector<uint32_t>(a + 2, a + n - 1);
        break;
      case OpVariable:
        variables.emplace_back(a[1], a[0]);
        break;
      case OpDecorate:
        switch (a[1]) {
          case DecSpecId: spec_ids[a[0]] = a[2]; break;
          case DecBuiltIn: builtins[a[0]] = a[2]; break;
          case DecBinding: bindings[a[0]] = a[2]; break;
          case DecDescriptorSet: sets[a[0]] = a[2]; break;
          case DecBufferBlock: block_buffer[a[0]] = true; break;
          case DecArrayStride: array_stride[a[0]] = a[2]; break;
          case DecNonWritable: nonwritable[a[0]] = true; break;
          case DecNonReadable: nonreadable[a[0]] = true; break;
          default: break;
        }
        break;
      case OpMemberDecorate:
        if (a[2] == DecOffset) member_offset[{a[0], a[1]}] = a[3];
        // glslang marks the members of a `readonly` / `writeonly` block; one marked member
        // makes the block read-only (write-only) for barrier purposes.
        if (a[2] == DecNonWritable) nonwritable[a[0] | 0x80000000u] = true;
        if (a[2] == DecNonReadable) nonreadable[a[0] | 0x80000000u] = true;
        break;
      default:
        break;
    }
    i += n;
  }

  Reflection r;
  // Workgroup size: the WorkgroupSize builtin (spec-constant composite) overrides LocalSize.
  r.local_size = mode_local;
  for (const auto& [id, b] : builtins) {
    if (b != kBuiltInWorkgroupSize) continue;
    const auto it = composites.find(id);
    if (it == composites.end() || it->second.size() != 3) continue;
    for (int d = 0; d < 3; ++d) {
      const uint32_t c = it->second[d];
      if (constants.count(c)) r.local_size[d] = constants[c];
      if (spec_ids.count(c)) r.local_size_spec_id[d] = static_cast<int>(spec_ids[c]);
    }
  }

  // Specialization constants: every scalar one with a SpecId, named by OpName (glslang
  // names constant_id ones) or by the workgroup dimension it sets.
  for (const auto& [cid, tid] : spec_scalars) {
    const auto sid = spec_ids.find(cid);
    if (sid == spec_ids.end()) continue;
    SpecConstant c;
    c.id = sid->second;
    const Type& t = types.at(tid);
    c.type = t.op == OpTypeBool    ? SpecConstant::Type::Bool
             : t.op == OpTypeFloat ? SpecConstant::Type::Float
             : (t.op == OpTypeInt && t.args.size() > 1 && t.args[1]) ? SpecConstant::Type::Int
                                                                     : SpecConstant::Type::Uint;
    c.default_value = c.type == SpecConstant::Type::Bool ? uint32_t(spec_bools[cid]) : constants[cid];
    for (int d = 0; d < 3; ++d)
      if (r.local_size_spec_id[d] == int(c.id)) c.name = std::string("local_size_") + char('x' + d);
    if (c.name.empty()) c.name = names.count(cid) ? names[cid] : "constant_" + std::to_string(c.id);
    r.spec_constants.push_back(c);
  }
  std::sort(r.spec_constants.begin(), r.spec_constants.end(), [](const auto& x, const auto& y) { return x.id < y.id; });
  for (size_t i = 1; i < r.spec_constants.size(); ++i)
    if (r.spec_constants[i].id == r.spec_constants[i - 1].id)
      throw Error("SPIR-V reflection: specialization constant id " + std::to_string(r.spec_constants[i].id) + " is declared twice");

  // Byte size of a type laid out with explicit offsets (std430 / push-constant rules).
  std::function<uint32_t(uint32_t)> size_of = [&](uint32_t tid) -> uint32_t {
    const auto it = types.find(tid);
    if (it == types.end()) throw Error("SPIR-V reflection: unknown type id");
    const Type& t = it->second;
    switch (t.op) {
      case OpTypeInt:
      case OpTypeFloat:
        return t.args[0] / 8;
      case OpTypeVector:
        return size_of(t.args[0]) * t.args[1];
      case OpTypeMatrix:
        return size_of(t.args[0]) * t.args[1];
      case OpTypeArray: {
        const uint32_t len = constants.count(t.args[1]) ? constants[t.args[1]] : 0;
        const uint32_t stride = array_stride.count(tid) ? array_stride[tid] : size_of(t.args[0]);
        return len * stride;
      }
      case OpTypeStruct: {
        uint32_t end = 0;
        for (uint32_t m = 0; m < t.args.size(); ++m) {
          const auto off = member_offset.find({tid, m});
          const uint32_t o = off == member_offset.end() ? 0 : off->second;
          end = std::max(end, o + size_of(t.args[m]));
        }
        return end;
      }
      default:
        throw Error("SPIR-V reflection: unsupported type in a push-constant block");
    }
  };

  for (const auto& [var, ptr_type] : variables) {
    const Type& ptr = types.at(ptr_type);
    const uint32_t storage = ptr.args[0], pointee = ptr.args[1];
    if (storage == kStoragePushConstant) {
      r.push_constant_size = size_of(pointee);
      continue;
    }
    if (storage != kStorageStorageBuffer && storage != kStorageUniform &&
        storage != kStorageUniformConstant)
      continue;
    if (!bindings.count(var)) continue;
    ReflectedBinding b;
    b.set = sets.count(var) ? sets[var] : 0;
    b.binding = bindings[var];
    b.name = names.count(var) ? names[var] : std::string();
    if (storage == kStorageUniformConstant) {
      // samplerBuffer: OpTypeSampledImage of a Buffer image; imageBuffer: OpTypeImage with
      // Sampled = 2. Anything else (samplers, 2D images) is not used by osop kernels.
      uint32_t img = pointee;
      const bool sampled = types.at(img).op == OpTypeSampledImage;
      if (sampled) img = types.at(img).args[0];
      const Type& it = types.at(img);
      constexpr uint32_t kDimBuffer = 5;
      if (it.op != OpTypeImage || it.args[1] != kDimBuffer)
        throw Error("SPIR-V reflection: binding " + std::to_string(b.binding) +
                    " is an image or sampler that is not a texel buffer");
      b.kind = sampled ? BindingKind::UniformTexelBuffer : BindingKind::StorageTexelBuffer;
      b.writable = !sampled && !nonwritable.count(var);
      b.readable = !nonreadable.count(var);
      r.bindings.push_back(b);
      continue;
    }
    const bool legacy_buffer = block_buffer.count(pointee) > 0;
    b.kind = (storage == kStorageStorageBuffer || legacy_buffer) ? BindingKind::StorageBuffer
                                                                 : BindingKind::UniformBuffer;
    b.writable = b.kind == BindingKind::StorageBuffer && !nonwritable.count(var) &&
                 !nonwritable.count(pointee | 0x80000000u);
    b.readable = !nonreadable.count(var) && !nonreadable.count(pointee | 0x80000000u);
    if (b.name.empty() && names.count(pointee)) b.name = names[pointee];
    if (b.set != 0) throw Error("SPIR-V reflection: osop kernels use descriptor set 0 only");
    r.bindings.push_back(b);
  }
  std::sort(r.bindings.begin(), r.bindings.end(),
            [](const auto& x, const auto& y) { return x.binding < y.binding; });
  // Several variables on one binding (a buffer seen as float[] and as uint64_t[]) are one
  // descriptor: merged when their kinds agree.
  std::vector<ReflectedBinding> merged;
  for (const ReflectedBinding& b : r.bindings) {
    if (!merged.empty() && merged.back().binding == b.binding) {
      if (merged.back().kind != b.kind)
        throw Error("SPIR-V reflection: binding " + std::to_string(b.binding) + " is declared as two kinds of descriptor");
      merged.back().readable = merged.back().readable || b.readable;
      merged.back().writable = merged.back().writable || b.writable;
      continue;
    }
    merged.push_back(b);
  }
  r.bindings = std::move(merged);
  for (size_t i = 0; i < r.bindings.size(); ++i)
    if (r.bindings[i].binding != i)
      throw Error("SPIR-V reflection: bindings must be numbered 0..n-1 without gaps");
  return r;
}

const SpecConstant* Reflection::spec_constant(uint32_t id) const {
  for (const auto& c : spec_constants)
    if (c.id == id) return &c;
  return nullptr;
}

}  // namespace osop::vk
