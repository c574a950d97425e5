// Internal: what a Recorder owns until the Scheduler retires its submission.
#pragma once

#include <vulkan/vulkan.h>

#include <deque>
#include <memory>
#include <string>
#include <vector>

#include "vk/recorder.hpp"

namespace osop::vk {

struct Recorder::State {
  struct Access {
    const Buffer* buffer;
    VkDeviceSize begin, end;
    bool write;
  };
  Context* ctx = nullptr;
  VkCommandBuffer cmd = VK_NULL_HANDLE;
  std::vector<VkDescriptorPool> descriptor_pools;
  std::vector<VkBufferView> views;  // texel-buffer views of this submission
  std::vector<VkQueryPool> query_pools;  // kQueriesPerPool each; the last one is filling
  uint32_t queries_in_last_pool = 0;
  std::vector<std::string> labels;  // one per timestamp written
  std::shared_ptr<Profile> profile;
  bool per_command = false;
  std::vector<Access> pending;  // accesses since the last barrier
  // Every buffer this recording touches, kept alive until it completes (Buffer::lifetime),
  // and the staging buffers of recorded uploads.
  std::vector<std::shared_ptr<const void>> keep;
  std::deque<Buffer> staging;  // a deque: spans of earlier uploads keep pointing at their Buffer
  VkPipeline bound_pipeline = VK_NULL_HANDLE;
  size_t dispatches = 0;
  size_t barriers = 0;
  size_t commands = 0;

  static constexpr uint32_t kQueriesPerPool = 512;
  static constexpr uint32_t kSetsPerPool = 256;

  void release();  // frees pools (the command buffer belongs to the scheduler's pool)
  void read_profile();
};

}  // namespace osop::vk
