#include "vk/scheduler.hpp"

#include <algorithm>
#include <cstring>
#include <limits>

#include "vk/context.hpp"
#include "vk/error.hpp"
#include "vk/recorder_state.hpp"

namespace osop::vk {
namespace {

constexpr VkPipelineStageFlags kWorkStages =
    VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_TRANSFER_BIT;
constexpr VkAccessFlags kWorkAccess = VK_ACCESS_SHADER_READ_BIT | VK_ACCESS_SHADER_WRITE_BIT |
                                      VK_ACCESS_TRANSFER_READ_BIT | VK_ACCESS_TRANSFER_WRITE_BIT;

}  // namespace

Scheduler::Scheduler(Context& ctx) : ctx_(ctx) {
  VkCommandPoolCreateInfo ci{VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO};
  ci.flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT;
  ci.queueFamilyIndex = ctx.queue_family();
  OSOP_VK_CHECK(vkCreateCommandPool(ctx.device(), &ci, nullptr, &pool_));
  if (ctx.caps().timeline_semaphore) {
    VkSemaphoreTypeCreateInfo ti{VK_STRUCTURE_TYPE_SEMAPHORE_TYPE_CREATE_INFO};
    ti.semaphoreType = VK_SEMAPHORE_TYPE_TIMELINE;
    ti.initialValue = 0;
    VkSemaphoreCreateInfo si{VK_STRUCTURE_TYPE_SEMAPHORE_CREATE_INFO};
    si.pNext = &ti;
    VkResult r = vkCreateSemaphore(ctx.device(), &si, nullptr, &timeline_);
    if (r != VK_SUCCESS) {
      vkDestroyCommandPool(ctx.device(), pool_, nullptr);
      OSOP_VK_CHECK(r);
    }
  }
}

Scheduler::~Scheduler() {
  try {
    wait_idle();
  } catch (...) {
    vkDeviceWaitIdle(ctx_.device());
  }
  for (auto& f : in_flight_) {
    if (f.fence) vkDestroyFence(ctx_.device(), f.fence, nullptr);
    f.state->release();
  }
  if (timeline_) vkDestroySemaphore(ctx_.device(), timeline_, nullptr);
  if (pool_) vkDestroyCommandPool(ctx_.device(), pool_, nullptr);
}

Recorder Scheduler::record(Profiling profiling) {
  const bool profile = profiling != Profiling::Off;
  auto s = std::make_unique<Recorder::State>();
  s->ctx = &ctx_;
  if (!free_cmds_.empty()) {
    s->cmd = free_cmds_.back();
    free_cmds_.pop_back();
    OSOP_VK_CHECK(vkResetCommandBuffer(s->cmd, 0));
  } else {
    VkCommandBufferAllocateInfo ai{VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO};
    ai.commandPool = pool_;
    ai.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
    ai.commandBufferCount = 1;
    OSOP_VK_CHECK(vkAllocateCommandBuffers(ctx_.device(), &ai, &s->cmd));
  }
  if (profile && !ctx_.caps().timestamps)
    throw Error("profiling requested but '" + ctx_.caps().device_name +
                "' has no compute-queue timestamps");
  if (profile) s->profile = std::make_shared<Profile>();
  s->per_command = profiling == Profiling::PerCommand;
  VkCommandBufferBeginInfo bi{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
  bi.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
  OSOP_VK_CHECK(vkBeginCommandBuffer(s->cmd, &bi));
  // Order this submission after everything submitted before it (queue submissions are
  // not memory-ordered by themselves).
  VkMemoryBarrier mb{VK_STRUCTURE_TYPE_MEMORY_BARRIER};
  mb.srcAccessMask = VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_TRANSFER_WRITE_BIT;
  mb.dstAccessMask = kWorkAccess;
  vkCmdPipelineBarrier(s->cmd, kWorkStages, kWorkStages, 0, 1, &mb, 0, nullptr, 0, nullptr);
  return Recorder(std::move(s));
}

uint64_t Scheduler::submit(Recorder& rec) {
  if (!rec.s_) throw Error("Recorder submitted twice");
  if (rec.s_->profile && !rec.s_->per_command && !rec.s_->labels.empty()) rec.timestamp("end");
  std::unique_ptr<Recorder::State> s = std::move(rec.s_);
  // Make shader and transfer writes visible to host reads of mapped memory.
  VkMemoryBarrier mb{VK_STRUCTURE_TYPE_MEMORY_BARRIER};
  mb.srcAccessMask = VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_TRANSFER_WRITE_BIT;
  mb.dstAccessMask = VK_ACCESS_HOST_READ_BIT | VK_ACCESS_HOST_WRITE_BIT;
  vkCmdPipelineBarrier(s->cmd, kWorkStages, VK_PIPELINE_STAGE_HOST_BIT, 0, 1, &mb, 0, nullptr, 0,
                       nullptr);
  OSOP_VK_CHECK(vkEndCommandBuffer(s->cmd));

  const uint64_t ticket = next_ticket_++;
  VkSubmitInfo si{VK_STRUCTURE_TYPE_SUBMIT_INFO};
  si.commandBufferCount = 1;
  si.pCommandBuffers = &s->cmd;
  VkTimelineSemaphoreSubmitInfo ti{VK_STRUCTURE_TYPE_TIMELINE_SEMAPHORE_SUBMIT_INFO};
  VkFence fence = VK_NULL_HANDLE;
  if (timeline_) {
    ti.signalSemaphoreValueCount = 1;
    ti.pSignalSemaphoreValues = &ticket;
    si.pNext = &ti;
    si.signalSemaphoreCount = 1;
    si.pSignalSemaphores = &timeline_;
  } else {
    VkFenceCreateInfo fi{VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
    OSOP_VK_CHECK(vkCreateFence(ctx_.device(), &fi, nullptr, &fence));
  }
  VkResult r = vkQueueSubmit(ctx_.queue(), 1, &si, fence);
  if (r != VK_SUCCESS) {
    if (fence) vkDestroyFence(ctx_.device(), fence, nullptr);
    s->release();
    free_cmds_.push_back(s->cmd);
    OSOP_VK_CHECK(r);
  }
  in_flight_.push_back({ticket, fence, std::move(s)});
  return ticket;
}

uint64_t Scheduler::completed_value() {
  if (timeline_) {
    uint64_t v = 0;
    OSOP_VK_CHECK(vkGetSemaphoreCounterValue(ctx_.device(), timeline_, &v));
    return v;
  }
  uint64_t done = retired_;
  for (const auto& f : in_flight_) {
    if (vkGetFenceStatus(ctx_.device(), f.fence) != VK_SUCCESS) break;
    done = f.ticket;
  }
  return done;
}

bool Scheduler::finished(uint64_t ticket) {
  if (ticket <= retired_) return true;
  const uint64_t done = completed_value();
  if (done >= ticket) retire(done);
  return done >= ticket;
}

void Scheduler::wait(uint64_t ticket) {
  if (ticket <= retired_) return;
  if (ticket >= next_ticket_) throw Error("wait: ticket " + std::to_string(ticket) + " was never submitted");
  if (timeline_) {
    VkSemaphoreWaitInfo wi{VK_STRUCTURE_TYPE_SEMAPHORE_WAIT_INFO};
    wi.semaphoreCount = 1;
    wi.pSemaphores = &timeline_;
    wi.pValues = &ticket;
    OSOP_VK_CHECK(vkWaitSemaphores(ctx_.device(), &wi, std::numeric_limits<uint64_t>::max()));
  } else {
    for (const auto& f : in_flight_) {
      if (f.ticket > ticket) break;
      OSOP_VK_CHECK(vkWaitForFences(ctx_.device(), 1, &f.fence, VK_TRUE,
                                    std::numeric_limits<uint64_t>::max()));
    }
  }
  retire(ticket);
}

void Scheduler::wait_idle() {
  if (next_ticket_ > 1) wait(next_ticket_ - 1);
}

void Scheduler::retire(uint64_t up_to) {
  while (!in_flight_.empty() && in_flight_.front().ticket <= up_to) {
    InFlight& f = in_flight_.front();
    if (f.fence) vkDestroyFence(ctx_.device(), f.fence, nullptr);
    f.state->read_profile();
    f.state->release();
    free_cmds_.push_back(f.state->cmd);
    retired_ = f.ticket;
    in_flight_.pop_front();
  }
}

static void check_transfer(const char* what, const Buffer& b, size_t bytes, size_t offset) {
  if (offset > b.size() || bytes > b.size() - offset)
    throw Error(std::string(what) + " of " + std::to_string(bytes) + " bytes at offset " +
                std::to_string(offset) + " overflows buffer '" + b.name() + "' (" +
                std::to_string(b.size()) + " bytes)");
}

void Scheduler::upload(const Buffer& dst, const void* src, size_t bytes, size_t offset) {
  check_transfer("upload", dst, bytes, offset);
  if (bytes == 0) return;
  wait_idle();
  if (dst.mapped()) {
    std::memcpy(static_cast<char*>(dst.mapped()) + offset, src, bytes);
    return;
  }
  Buffer staging(ctx_, bytes, MemoryUsage::Upload, "upload staging");
  std::memcpy(staging.mapped(), src, bytes);
  Recorder rec = record();
  rec.copy(staging.span(), dst.span(offset, bytes));
  run(rec);
}

void Scheduler::download(const Buffer& src, void* dst, size_t bytes, size_t offset) {
  check_transfer("download", src, bytes, offset);
  if (bytes == 0) return;
  wait_idle();
  if (src.mapped()) {
    std::memcpy(dst, static_cast<const char*>(src.mapped()) + offset, bytes);
    return;
  }
  Buffer staging(ctx_, bytes, MemoryUsage::Readback, "download staging");
  Recorder rec = record();
  rec.copy(src.span(offset, bytes), staging.span());
  run(rec);
  std::memcpy(dst, staging.mapped(), bytes);
}

double best_device_seconds(Scheduler& s, int reps, const std::function<void(Recorder&)>& record) {
  double best = 1e30;
  for (int i = 0; i < reps; ++i) {
    Recorder rec = s.record(Profiling::Total);
    record(rec);
    auto prof = rec.profile();
    s.run(rec);
    best = std::min(best, prof->total_ms * 1e-3);
  }
  return best;
}

}  // namespace osop::vk
