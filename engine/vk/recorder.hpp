// Records compute work into one command buffer. Every dispatch goes through one call that
// checks the bindings and push constants against the kernel's reflection and the grid
// against the device's group-count limits; barriers are inserted from each buffer range's
// last access since the previous barrier (read-after-write, write-after-read,
// write-after-write), so callers never place them by hand.
//
//   Recorder rec = scheduler.record();
//   rec.dispatch(kernel, {a, b, out}, params, {n_threads_x, n_threads_y});
//   scheduler.run(rec);
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <initializer_list>
#include <memory>
#include <string>
#include <vector>

#include "vk/buffer.hpp"

namespace osop::vk {

class Context;
class Kernel;

// Number of invocations along x, y, z; the dispatch divides by the workgroup size (rounding
// up), so kernels guard against the excess.
struct Grid {
  uint32_t x = 1, y = 1, z = 1;
};

// What a recorder measures with timestamp queries.
enum class Profiling {
  Off,
  Total,        // one timestamp before the first and one after the last command
  PerCommand,   // plus one after every command (finer, but it serialises some drivers)
};

// GPU times from timestamp queries, filled in when the work completes.
struct Profile {
  struct Entry {
    std::string label;
    double ms = 0;
  };
  std::vector<Entry> entries;
  double total_ms = 0;  // first to last timestamp
  bool ready = false;
};

class Recorder {
 public:
  Recorder(Recorder&&) noexcept;
  Recorder& operator=(Recorder&&) noexcept;
  ~Recorder();

  template <class Params>
  void dispatch(Kernel& k, std::initializer_list<BufferSpan> bindings, const Params& params,
                Grid threads, const char* label = nullptr) {
    dispatch_raw(k, bindings.begin(), bindings.size(), &params, sizeof(Params), threads, label);
  }
  void dispatch(Kernel& k, std::initializer_list<BufferSpan> bindings, Grid threads,
                const char* label = nullptr) {
    dispatch_raw(k, bindings.begin(), bindings.size(), nullptr, 0, threads, label);
  }
  void dispatch_raw(Kernel& k, const BufferSpan* bindings, size_t n_bindings, const void* params,
                    size_t params_size, Grid threads, const char* label);

  void copy(BufferSpan src, BufferSpan dst);
  // `bytes` of host data into dst (whose size must be `bytes`), in the command stream: the
  // data is staged now, so the caller's memory may change at once, and the copy is ordered
  // after earlier recorded work on dst, like any other write (Scheduler::upload instead
  // waits for all submitted work and writes at once).
  void upload(BufferSpan dst, const void* data, size_t bytes);
  void fill(BufferSpan dst, uint32_t word);  // dst.offset and dst.size multiples of 4

  size_t dispatch_count() const;
  size_t barrier_count() const;
  bool empty() const;
  // Null unless recorded with profiling; complete once the scheduler has waited for it.
  std::shared_ptr<const Profile> profile() const;

 private:
  friend class Scheduler;
  struct State;
  explicit Recorder(std::unique_ptr<State> s);
  void track(BufferSpan s, bool read, bool write);
  void timestamp(const char* label);
  std::unique_ptr<State> s_;
};

}  // namespace osop::vk
