#include "vk/recorder.hpp"

#include <algorithm>
#include <cstring>
#include <sstream>

#include "vk/context.hpp"
#include "vk/error.hpp"
#include "vk/kernel.hpp"
#include "vk/recorder_state.hpp"

namespace osop::vk {

Recorder::Recorder(std::unique_ptr<State> s) : s_(std::move(s)) {}
Recorder::Recorder(Recorder&&) noexcept = default;
Recorder& Recorder::operator=(Recorder&&) noexcept = default;
Recorder::~Recorder() {
  if (s_) s_->release();  // never submitted
}

size_t Recorder::dispatch_count() const { return s_ ? s_->dispatches : 0; }
size_t Recorder::barrier_count() const { return s_ ? s_->barriers : 0; }
bool Recorder::empty() const { return !s_ || s_->commands == 0; }
std::shared_ptr<const Profile> Recorder::profile() const { return s_ ? s_->profile : nullptr; }

void Recorder::State::release() {
  for (auto p : descriptor_pools) vkDestroyDescriptorPool(ctx->device(), p, nullptr);
  for (auto q : query_pools) vkDestroyQueryPool(ctx->device(), q, nullptr);
  for (auto v : views) vkDestroyBufferView(ctx->device(), v, nullptr);
  views.clear();
  descriptor_pools.clear();
  query_pools.clear();
  keep.clear();  // the buffers this recording used may go now (their owners may be gone)
  staging.clear();
}

void Recorder::State::read_profile() {
  if (!profile || labels.empty()) return;
  std::vector<uint64_t> ts(labels.size());
  size_t at = 0;
  for (size_t p = 0; p < query_pools.size(); ++p) {
    const uint32_t n =
        p + 1 == query_pools.size() ? queries_in_last_pool : State::kQueriesPerPool;
    OSOP_VK_CHECK(vkGetQueryPoolResults(ctx->device(), query_pools[p], 0, n, n * sizeof(uint64_t),
                                        ts.data() + at, sizeof(uint64_t),
                                        VK_QUERY_RESULT_64_BIT | VK_QUERY_RESULT_WAIT_BIT));
    at += n;
  }
  const uint32_t bits = ctx->caps().timestamp_valid_bits;
  const uint64_t mask = bits >= 64 ? ~0ull : ((1ull << bits) - 1);
  const double period = ctx->caps().timestamp_period_ns;
  auto delta_ms = [&](uint64_t a, uint64_t b) { return double((b - a) & mask) * period * 1e-6; };
  profile->entries.clear();
  for (size_t i = 1; i < ts.size(); ++i)
    profile->entries.push_back({labels[i], delta_ms(ts[i - 1], ts[i])});
  profile->total_ms = delta_ms(ts.front(), ts.back());
  profile->ready = true;
}

void Recorder::timestamp(const char* label) {
  State& s = *s_;
  if (s.query_pools.empty() || s.queries_in_last_pool == State::kQueriesPerPool) {
    VkQueryPoolCreateInfo qi{VK_STRUCTURE_TYPE_QUERY_POOL_CREATE_INFO};
    qi.queryType = VK_QUERY_TYPE_TIMESTAMP;
    qi.queryCount = State::kQueriesPerPool;
    VkQueryPool pool;
    OSOP_VK_CHECK(vkCreateQueryPool(s.ctx->device(), &qi, nullptr, &pool));
    s.query_pools.push_back(pool);
    s.queries_in_last_pool = 0;
    vkCmdResetQueryPool(s.cmd, pool, 0, State::kQueriesPerPool);
  }
  vkCmdWriteTimestamp(s.cmd, VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT, s.query_pools.back(),
                      s.queries_in_last_pool++);
  s.labels.push_back(label ? label : "");
}

// Inserts one global memory barrier when the new access conflicts with an access recorded
// since the last barrier; a barrier orders everything before it, so the list restarts.
void Recorder::track(BufferSpan span, bool read, bool write) {
  State& s = *s_;
  const VkDeviceSize b = span.offset, e = span.offset + span.size;
  bool hazard = false;
  for (const auto& a : s.pending) {
    if (a.buffer != span.buffer || a.end <= b || e <= a.begin) continue;
    if (a.write || write) {  // RAW, WAW or WAR
      hazard = true;
      break;
    }
  }
  if (hazard) {
    VkMemoryBarrier mb{VK_STRUCTURE_TYPE_MEMORY_BARRIER};
    mb.srcAccessMask = VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_TRANSFER_WRITE_BIT;
    mb.dstAccessMask = VK_ACCESS_SHADER_READ_BIT | VK_ACCESS_SHADER_WRITE_BIT |
                       VK_ACCESS_TRANSFER_READ_BIT | VK_ACCESS_TRANSFER_WRITE_BIT;
    const VkPipelineStageFlags stages =
        VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_TRANSFER_BIT;
    vkCmdPipelineBarrier(s.cmd, stages, stages, 0, 1, &mb, 0, nullptr, 0, nullptr);
    ++s.barriers;
    s.pending.clear();
  }
  s.pending.push_back({span.buffer, b, e, write});
  if (span.buffer) {
    std::shared_ptr<const void> life = span.buffer->lifetime();
    if (s.keep.empty() || s.keep.back() != life) s.keep.push_back(std::move(life));
  }
  (void)read;
}

// Bytes per texel of the formats osop binds as texel buffers (0: not one of them).
static uint32_t format_bytes(VkFormat f) {
  switch (f) {
    case VK_FORMAT_R32G32B32A32_SFLOAT:
    case VK_FORMAT_R32G32B32A32_UINT:
      return 16;
    case VK_FORMAT_R16G16B16A16_SFLOAT:
    case VK_FORMAT_R32G32_SFLOAT:
      return 8;
    case VK_FORMAT_R32_SFLOAT:
    case VK_FORMAT_R32_UINT:
    case VK_FORMAT_R8G8B8A8_UNORM:
    case VK_FORMAT_R16G16_SFLOAT:
      return 4;
    case VK_FORMAT_R16_SFLOAT:
      return 2;
    default:
      return 0;
  }
}

// The byte range of a texel view of `b`: its whole texels, and on a CPU device (lavapipe)
// possibly more.
// Mesa 22.3's llvmpipe builds a kernel's variant key from the bound views and reads a
// "mip level" field out of a buffer view's union, which aliases bits of the view's byte size:
// bits 8-15 for a uniform texel buffer (sampler view), bits 0-7 for a storage one (image
// view). Views of different sizes thus gave one kernel several keys, whose disk-cache names
// drift between processes (docs/lavapipe.md). Setting those bits the same way for every view
// keeps one key per kernel: a view whose bits are zero reaches a little past its tensor
// (256 bytes, or one texel), into the slack every Buffer has; kernels never index that far.
static VkDeviceSize texel_view_range(const BufferSpan& b, uint32_t texel, bool storage, const Capabilities& caps) {
  const VkDeviceSize range = b.size / texel * texel;
  if (!caps.is_cpu) return range;
  const bool bits_zero = storage ? (range & 0xFF) == 0 : ((range >> 8) & 0xFF) == 0;
  if (!bits_zero) return range;
  static_assert(Buffer::kTexelViewSlack >= 256, "a uniform view may grow by 256 bytes");
  const VkDeviceSize wider = range + (storage ? texel : 256);  // sets bit 8, or a low bit
  if (b.offset + wider > b.buffer->allocated_size() || wider / texel > caps.max_texel_buffer_elements) return range;
  return wider;
}

static std::string describe(const Kernel& k, size_t i) {
  const auto& b = k.reflection().bindings;
  std::ostringstream os;
  os << "kernel '" << k.name() << "' binding " << i;
  if (i < b.size() && !b[i].name.empty()) os << " (" << b[i].name << ")";
  return os.str();
}

void Recorder::dispatch_raw(Kernel& k, const BufferSpan* bindings, size_t n_bindings,
                            const void* params, size_t params_size, Grid threads,
                            const char* label) {
  if (!s_) throw Error("Recorder used after submit");
  State& s = *s_;
  const Reflection& r = k.reflection();
  const Capabilities& caps = s.ctx->caps();
  if (n_bindings != r.bindings.size())
    throw Error("kernel '" + k.name() + "' takes " + std::to_string(r.bindings.size()) +
                " buffers, dispatch passed " + std::to_string(n_bindings));
  if (params_size != r.push_constant_size)
    throw Error("kernel '" + k.name() + "' has a " + std::to_string(r.push_constant_size) +
                "-byte push-constant block, dispatch passed " + std::to_string(params_size) +
                " bytes");
  // Groups per dimension; beyond the device's limit the grid is cut into pieces run by
  // vkCmdDispatchBase (gl_WorkGroupID and gl_GlobalInvocationID still count from the
  // grid's origin, so shaders need not know).
  uint32_t groups[3];
  const uint32_t t[3] = {threads.x, threads.y, threads.z};
  for (int d = 0; d < 3; ++d)
    groups[d] = static_cast<uint32_t>((uint64_t(t[d]) + k.local_size()[d] - 1) / k.local_size()[d]);
  if (groups[0] == 0 || groups[1] == 0 || groups[2] == 0) return;  // nothing to do

  std::vector<VkDescriptorBufferInfo> infos(n_bindings);
  std::vector<VkBufferView> views(n_bindings, VK_NULL_HANDLE);
  std::vector<BufferSpan> reached(bindings, bindings + n_bindings);  // what each binding's view covers
  for (size_t i = 0; i < n_bindings; ++i) {
    const BufferSpan& b = bindings[i];
    const BindingKind kind = r.bindings[i].kind;
    if (!b.buffer || !b.buffer->valid()) throw Error(describe(k, i) + ": no buffer bound");
    if (b.size == 0) throw Error(describe(k, i) + ": empty range");
    if (kind == BindingKind::UniformTexelBuffer || kind == BindingKind::StorageTexelBuffer) {
      const uint32_t texel = format_bytes(b.format);
      if (!texel)
        throw Error(describe(k, i) + " is a texel buffer: bind it with BufferSpan::as_texels");
      if (b.size / texel > caps.max_texel_buffer_elements)
        throw Error(describe(k, i) + ": " + std::to_string(b.size / texel) +
                    " texels exceed maxTexelBufferElements (" +
                    std::to_string(caps.max_texel_buffer_elements) +
                    "); the kernel must split this tensor");
      if (b.offset % caps.min_texel_buffer_offset_alignment)
        throw Error(describe(k, i) + ": offset " + std::to_string(b.offset) +
                    " is not a multiple of minTexelBufferOffsetAlignment");
      VkBufferViewCreateInfo vi{VK_STRUCTURE_TYPE_BUFFER_VIEW_CREATE_INFO};
      vi.buffer = b.buffer->handle();
      vi.format = b.format;
      vi.offset = b.offset;
      vi.range = texel_view_range(b, texel, kind == BindingKind::StorageTexelBuffer, caps);
      reached[i].size = vi.range;
      OSOP_VK_CHECK(vkCreateBufferView(s.ctx->device(), &vi, nullptr, &views[i]));
      s.views.push_back(views[i]);
      continue;
    }
    const bool storage = kind == BindingKind::StorageBuffer;
    const uint64_t max_range = storage ? caps.max_storage_buffer_range : caps.max_uniform_buffer_range;
    if (b.size > max_range)
      throw Error(describe(k, i) + ": range of " + std::to_string(b.size) + " bytes exceeds " +
                  (storage ? "maxStorageBufferRange (" : "maxUniformBufferRange (") +
                  std::to_string(max_range) + "); the kernel must split this tensor");
    if (b.offset % caps.min_storage_buffer_offset_alignment)
      throw Error(describe(k, i) + ": offset " + std::to_string(b.offset) +
                  " is not a multiple of minStorageBufferOffsetAlignment");
    infos[i] = {b.buffer->handle(), b.offset, b.size};
  }

  // Barriers first (they must precede the dispatch), reads then writes of each binding, over
  // all that its view covers (the validation layer checks that range).
  for (size_t i = 0; i < n_bindings; ++i)
    track(reached[i], r.bindings[i].readable, r.bindings[i].writable);

  VkDescriptorSet set = VK_NULL_HANDLE;
  VkDescriptorSetLayout layout = k.set_layout();
  for (int attempt = 0; attempt < 2 && !set; ++attempt) {
    if (attempt == 1 || s.descriptor_pools.empty()) {
      const VkDescriptorPoolSize sizes[] = {
          {VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, State::kSetsPerPool * 8},
          {VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER, State::kSetsPerPool * 2},
          {VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER, State::kSetsPerPool * 4},
          {VK_DESCRIPTOR_TYPE_STORAGE_TEXEL_BUFFER, State::kSetsPerPool * 2}};
      VkDescriptorPoolCreateInfo pi{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
      pi.maxSets = State::kSetsPerPool;
      pi.poolSizeCount = 4;
      pi.pPoolSizes = sizes;
      VkDescriptorPool pool;
      OSOP_VK_CHECK(vkCreateDescriptorPool(s.ctx->device(), &pi, nullptr, &pool));
      s.descriptor_pools.push_back(pool);
    }
    VkDescriptorSetAllocateInfo ai{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO};
    ai.descriptorPool = s.descriptor_pools.back();
    ai.descriptorSetCount = 1;
    ai.pSetLayouts = &layout;
    VkResult res = vkAllocateDescriptorSets(s.ctx->device(), &ai, &set);
    if (res == VK_ERROR_OUT_OF_POOL_MEMORY || res == VK_ERROR_FRAGMENTED_POOL) {
      set = VK_NULL_HANDLE;
      continue;
    }
    OSOP_VK_CHECK(res);
  }
  if (!set) throw Error("descriptor set allocation failed for kernel '" + k.name() + "'");
  std::vector<VkWriteDescriptorSet> writes(n_bindings);
  for (size_t i = 0; i < n_bindings; ++i) {
    writes[i] = {VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET};
    writes[i].dstSet = set;
    writes[i].dstBinding = static_cast<uint32_t>(i);
    writes[i].descriptorCount = 1;
    writes[i].descriptorType = descriptor_type(r.bindings[i].kind);
    if (views[i])
      writes[i].pTexelBufferView = &views[i];
    else
      writes[i].pBufferInfo = &infos[i];
  }
  vkUpdateDescriptorSets(s.ctx->device(), static_cast<uint32_t>(writes.size()), writes.data(), 0,
                         nullptr);

  if (s.profile && s.labels.empty()) timestamp("begin");
  if (s.bound_pipeline != k.pipeline()) {
    vkCmdBindPipeline(s.cmd, VK_PIPELINE_BIND_POINT_COMPUTE, k.pipeline());
    s.bound_pipeline = k.pipeline();
  }
  vkCmdBindDescriptorSets(s.cmd, VK_PIPELINE_BIND_POINT_COMPUTE, k.layout(), 0, 1, &set, 0,
                          nullptr);
  if (params_size)
    vkCmdPushConstants(s.cmd, k.layout(), VK_SHADER_STAGE_COMPUTE_BIT, 0,
                       static_cast<uint32_t>(params_size), params);
  const uint32_t* lim = caps.max_workgroup_count;
  if (groups[0] <= lim[0] && groups[1] <= lim[1] && groups[2] <= lim[2]) {
    vkCmdDispatch(s.cmd, groups[0], groups[1], groups[2]);
  } else {
    for (uint32_t z = 0; z < groups[2]; z += lim[2])
      for (uint32_t y = 0; y < groups[1]; y += lim[1])
        for (uint32_t x = 0; x < groups[0]; x += lim[0])
          vkCmdDispatchBase(s.cmd, x, y, z, std::min(lim[0], groups[0] - x), std::min(lim[1], groups[1] - y),
                            std::min(lim[2], groups[2] - z));
  }
  ++s.dispatches;
  ++s.commands;
  if (s.per_command) timestamp(label ? label : k.name().c_str());
}

void Recorder::copy(BufferSpan src, BufferSpan dst) {
  if (!s_) throw Error("Recorder used after submit");
  if (src.size != dst.size)
    throw Error("copy: source range (" + std::to_string(src.size) +
                " bytes) and destination range (" + std::to_string(dst.size) + " bytes) differ");
  if (src.size == 0) return;
  State& s = *s_;
  track(src, true, false);
  track(dst, false, true);
  if (s.profile && s.labels.empty()) timestamp("begin");
  VkBufferCopy region{src.offset, dst.offset, src.size};
  vkCmdCopyBuffer(s.cmd, src.buffer->handle(), dst.buffer->handle(), 1, &region);
  ++s.commands;
  if (s.per_command) timestamp("copy");
}

void Recorder::upload(BufferSpan dst, const void* data, size_t bytes) {
  if (!s_) throw Error("Recorder used after submit");
  if (!dst.buffer || bytes != dst.size)
    throw Error("upload: " + std::to_string(bytes) + " bytes for a destination range of " + std::to_string(dst.size));
  if (bytes == 0) return;
  State& s = *s_;
  // The bytes are copied now into a host-visible buffer this recording owns; the copy into
  // `dst` runs in order with the recorded work (after what reads `dst` before it).
  s.staging.emplace_back(*s.ctx, bytes, MemoryUsage::Upload, "recorded upload");
  const Buffer& st = s.staging.back();
  if (!st.mapped()) throw Error("upload: the staging memory is not host-visible");
  std::memcpy(st.mapped(), data, bytes);
  copy(st.span(0, bytes), dst);
}

void Recorder::fill(BufferSpan dst, uint32_t word) {
  if (!s_) throw Error("Recorder used after submit");
  if (dst.offset % 4 || dst.size % 4) throw Error("fill: offset and size must be multiples of 4");
  if (dst.size == 0) return;
  State& s = *s_;
  track(dst, false, true);
  if (s.profile && s.labels.empty()) timestamp("begin");
  vkCmdFillBuffer(s.cmd, dst.buffer->handle(), dst.offset, dst.size, word);
  ++s.commands;
  if (s.per_command) timestamp("fill");
}

}  // namespace osop::vk
