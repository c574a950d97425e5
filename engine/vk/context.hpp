// The Vulkan instance, the selected device and its compute queue, plus the objects that
// live as long as the device: the memory allocator and the kernel (pipeline) cache.
//
// Device choice: a discrete GPU, then an integrated GPU, then a virtual GPU, then a CPU
// device (lavapipe). OSOP_DEVICE=<index> or OSOP_DEVICE=<name substring> overrides.
// OSOP_VALIDATION=1 turns on VK_LAYER_KHRONOS_validation with synchronization validation;
// every warning or error it reports is printed and counted (tests fail on any).
#pragma once

#include <vulkan/vulkan.h>

#include <atomic>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "vk/capabilities.hpp"

namespace osop::vk {

class Allocator;
class KernelCache;

struct ContextOptions {
  // Device by index or case-insensitive name substring; empty: $OSOP_DEVICE, else automatic.
  std::string device;
  // -1: from $OSOP_VALIDATION; 0: off; 1: validation layer + synchronization validation.
  int validation = -1;
  // Print each validation message to stderr as it arrives.
  bool print_validation = true;
};

struct DeviceInfo {
  uint32_t index = 0;
  Capabilities caps;
};

// Every Vulkan device the loader sees, in enumeration order (the OSOP_DEVICE index).
std::vector<DeviceInfo> list_devices();

class Context {
 public:
  explicit Context(const ContextOptions& options = {});
  ~Context();
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;

  VkInstance instance() const { return instance_; }
  VkPhysicalDevice physical_device() const { return physical_; }
  VkDevice device() const { return device_; }
  VkQueue queue() const { return queue_; }
  uint32_t queue_family() const { return queue_family_; }
  const Capabilities& caps() const { return caps_; }
  uint32_t device_index() const { return device_index_; }
  bool validation_enabled() const { return validation_; }

  Allocator& allocator() { return *allocator_; }
  KernelCache& kernels() { return *kernels_; }

  // Validation messages of warning or error severity reported so far, and the last text.
  uint64_t validation_messages() const { return validation_count_.load(); }
  std::string last_validation_message() const;

  // Called by the debug messenger; public only so the C callback can reach it.
  void on_validation_message(const char* text);

 private:
  void create_instance();
  void pick_device(const std::string& request);
  void create_device();
  void release();

  VkInstance instance_ = VK_NULL_HANDLE;
  VkDebugUtilsMessengerEXT messenger_ = VK_NULL_HANDLE;
  VkPhysicalDevice physical_ = VK_NULL_HANDLE;
  VkDevice device_ = VK_NULL_HANDLE;
  VkQueue queue_ = VK_NULL_HANDLE;
  uint32_t queue_family_ = 0;
  uint32_t device_index_ = 0;
  Capabilities caps_;
  bool validation_ = false;
  bool print_validation_ = true;
  std::atomic<uint64_t> validation_count_{0};
  mutable std::mutex message_mutex_;
  std::string last_message_;
  std::unique_ptr<Allocator> allocator_;
  std::unique_ptr<KernelCache> kernels_;
};

}  // namespace osop::vk
