// Submits recorded work to the device's compute queue and waits for it. Many dispatches
// go into one Recorder, so one submit carries a whole network or benchmark loop; each
// submit signals a timeline semaphore value (a fence where timeline semaphores are
// missing), which is the ticket to wait on. Upload and download are synchronous: they wait
// for all submitted work, then copy (directly into mapped memory when the device memory is
// host-visible, through a staging buffer otherwise).
// A Scheduler is used from one host thread.
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <span>
#include <vector>

#include "vk/buffer.hpp"
#include "vk/recorder.hpp"

namespace osop::vk {

class Context;

class Scheduler {
 public:
  explicit Scheduler(Context& ctx);
  ~Scheduler();
  Scheduler(const Scheduler&) = delete;
  Scheduler& operator=(const Scheduler&) = delete;

  Context& context() { return ctx_; }

  // A fresh recorder, optionally measuring its work with timestamp queries.
  Recorder record(Profiling profiling = Profiling::Off);
  // Ends and submits; the recorder is empty afterwards. Returns the ticket.
  uint64_t submit(Recorder& rec);
  void wait(uint64_t ticket);
  bool finished(uint64_t ticket);
  void wait_idle();
  void run(Recorder& rec) { wait(submit(rec)); }

  void upload(const Buffer& dst, const void* src, size_t bytes, size_t offset = 0);
  void download(const Buffer& src, void* dst, size_t bytes, size_t offset = 0);
  template <class T>
  void upload(const Buffer& dst, std::span<const T> data, size_t offset = 0) {
    upload(dst, data.data(), data.size_bytes(), offset);
  }
  template <class T>
  std::vector<T> download(const Buffer& src, size_t count, size_t offset = 0) {
    std::vector<T> out(count);
    download(src, out.data(), count * sizeof(T), offset);
    return out;
  }

 private:
  struct InFlight {
    uint64_t ticket;
    VkFence fence;  // VK_NULL_HANDLE with timeline semaphores
    std::unique_ptr<Recorder::State> state;
  };
  void retire(uint64_t up_to);
  uint64_t completed_value();

  Context& ctx_;
  VkCommandPool pool_ = VK_NULL_HANDLE;
  VkSemaphore timeline_ = VK_NULL_HANDLE;
  uint64_t next_ticket_ = 1;
  uint64_t retired_ = 0;
  std::deque<InFlight> in_flight_;
  std::vector<VkCommandBuffer> free_cmds_;
};

// The shortest of `reps` device times (timestamp queries, Profiling::Total) of the work
// `record` records, in seconds: how osop-bench and the tile tuner time a kernel.
double best_device_seconds(Scheduler& s, int reps, const std::function<void(Recorder&)>& record);

}  // namespace osop::vk
