#include "vk/context.hpp"

#include <dlfcn.h>

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <sstream>

#include "vk/capabilities_query.hpp"
#include "vk/error.hpp"
#include "vk/kernel.hpp"
#include "vk/memory.hpp"

namespace osop::vk {
namespace {

constexpr const char* kValidationLayer = "VK_LAYER_KHRONOS_validation";
constexpr const char* kNoDeviceHelp =
    "no Vulkan device found. Install a Vulkan driver: on Debian `apt-get install "
    "mesa-vulkan-drivers libvulkan1` gives the CPU driver lavapipe; for a GPU install its "
    "vendor's Vulkan driver (check with `vulkaninfo --summary`).";

// In sanitizer builds (scripts/sanitize.sh) the validation layer is kept mapped after the
// loader closes it: LeakSanitizer runs at exit, and the layer's own leftover allocations
// (3.9-8.8 KB a process) could otherwise be neither named nor suppressed
// (tests/sanitize/lsan.supp). Debian 12's loader (1.3.239) predates
// VK_LOADER_DISABLE_DYNAMIC_LIBRARY_UNLOADING, which does this in newer loaders.
#if defined(__has_feature)
#if __has_feature(address_sanitizer)
#define OSOP_ADDRESS_SANITIZER 1
#endif
#endif
#if defined(__SANITIZE_ADDRESS__)
#define OSOP_ADDRESS_SANITIZER 1
#endif
void keep_validation_layer_mapped() {
#if defined(OSOP_ADDRESS_SANITIZER)
  dlopen("libVkLayer_khronos_validation.so", RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE);
#endif
}

bool env_flag(const char* name) {
  const char* v = std::getenv(name);
  return v && *v && std::strcmp(v, "0") != 0;
}

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

VKAPI_ATTR VkBool32 VKAPI_CALL debug_callback(VkDebugUtilsMessageSeverityFlagBitsEXT severity,
                                              VkDebugUtilsMessageTypeFlagsEXT,
                                              const VkDebugUtilsMessengerCallbackDataEXT* data,
                                              void* user) {
  if (severity >= VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT)
    static_cast<Context*>(user)->on_validation_message(data->pMessage ? data->pMessage : "");
  return VK_FALSE;
}

bool has_layer(const char* name) {
  uint32_t n = 0;
  vkEnumerateInstanceLayerProperties(&n, nullptr);
  std::vector<VkLayerProperties> layers(n);
  vkEnumerateInstanceLayerProperties(&n, layers.data());
  for (const auto& l : layers)
    if (std::strcmp(l.layerName, name) == 0) return true;
  return false;
}

bool has_instance_extension(const char* layer, const char* ext) {
  uint32_t n = 0;
  vkEnumerateInstanceExtensionProperties(layer, &n, nullptr);
  std::vector<VkExtensionProperties> exts(n);
  vkEnumerateInstanceExtensionProperties(layer, &n, exts.data());
  for (const auto& e : exts)
    if (std::strcmp(e.extensionName, ext) == 0) return true;
  return false;
}

// A bare instance used only to enumerate devices (no validation).
VkInstance make_plain_instance() {
  VkApplicationInfo app{VK_STRUCTURE_TYPE_APPLICATION_INFO};
  app.pApplicationName = "osop";
  app.apiVersion = VK_API_VERSION_1_2;
  VkInstanceCreateInfo ci{VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO};
  ci.pApplicationInfo = &app;
  VkInstance inst = VK_NULL_HANDLE;
  VkResult r = vkCreateInstance(&ci, nullptr, &inst);
  if (r == VK_ERROR_INCOMPATIBLE_DRIVER) throw Error(kNoDeviceHelp);
  OSOP_VK_CHECK(r);
  return inst;
}

std::vector<VkPhysicalDevice> enumerate(VkInstance inst) {
  uint32_t n = 0;
  OSOP_VK_CHECK(vkEnumeratePhysicalDevices(inst, &n, nullptr));
  std::vector<VkPhysicalDevice> pds(n);
  if (n) OSOP_VK_CHECK(vkEnumeratePhysicalDevices(inst, &n, pds.data()));
  return pds;
}

int type_rank(VkPhysicalDeviceType t) {
  switch (t) {
    case VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU:
      return 4;
    case VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU:
      return 3;
    case VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU:
      return 2;
    case VK_PHYSICAL_DEVICE_TYPE_CPU:
      return 1;
    default:
      return 0;
  }
}

// On a CPU that has AVX-512, ask llvmpipe for 16-wide vectors (it defaults to 8): the
// same FMA roof with half the instructions per lane-group (see docs/lavapipe.md). Only set
// when the user has not chosen, and before the driver reads it (instance creation).
void tune_lavapipe_environment() {
  if (std::getenv("LP_NATIVE_VECTOR_WIDTH")) return;
  if (env_flag("OSOP_LP_WIDTH_256")) return;
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx512f")) setenv("LP_NATIVE_VECTOR_WIDTH", "512", 0);
#endif
}

}  // namespace

std::vector<DeviceInfo> list_devices() {
  tune_lavapipe_environment();
  VkInstance inst = make_plain_instance();
  std::vector<DeviceInfo> out;
  try {
    const auto pds = enumerate(inst);
    for (uint32_t i = 0; i < pds.size(); ++i) out.push_back({i, query_capabilities(pds[i])});
  } catch (...) {
    vkDestroyInstance(inst, nullptr);
    throw;
  }
  vkDestroyInstance(inst, nullptr);
  return out;
}

Context::Context(const ContextOptions& options) : print_validation_(options.print_validation) {
  validation_ = options.validation < 0 ? env_flag("OSOP_VALIDATION") : options.validation > 0;
  std::string request = options.device;
  if (request.empty())
    if (const char* v = std::getenv("OSOP_DEVICE")) request = v;
  tune_lavapipe_environment();
  try {
    create_instance();
    pick_device(request);
    create_device();
    allocator_ = std::make_unique<Allocator>(*this);
    kernels_ = std::make_unique<KernelCache>(*this);
  } catch (...) {
    release();
    throw;
  }
}

Context::~Context() { release(); }

void Context::release() {
  if (device_) vkDeviceWaitIdle(device_);
  kernels_.reset();
  allocator_.reset();
  if (device_) vkDestroyDevice(device_, nullptr);
  device_ = VK_NULL_HANDLE;
  if (messenger_) {
    auto destroy = reinterpret_cast<PFN_vkDestroyDebugUtilsMessengerEXT>(
        vkGetInstanceProcAddr(instance_, "vkDestroyDebugUtilsMessengerEXT"));
    if (destroy) destroy(instance_, messenger_, nullptr);
    messenger_ = VK_NULL_HANDLE;
  }
  if (instance_) vkDestroyInstance(instance_, nullptr);
  instance_ = VK_NULL_HANDLE;
}

std::string Context::last_validation_message() const {
  std::lock_guard<std::mutex> lock(message_mutex_);
  return last_message_;
}

void Context::on_validation_message(const char* text) {
  validation_count_.fetch_add(1);
  {
    std::lock_guard<std::mutex> lock(message_mutex_);
    last_message_ = text;
  }
  if (print_validation_) std::fprintf(stderr, "[osop validation] %s\n", text);
}

void Context::create_instance() {
  VkApplicationInfo app{VK_STRUCTURE_TYPE_APPLICATION_INFO};
  app.pApplicationName = "osop";
  app.pEngineName = "osop";
  app.apiVersion = VK_API_VERSION_1_3;

  std::vector<const char*> layers, exts;
  VkValidationFeaturesEXT features{VK_STRUCTURE_TYPE_VALIDATION_FEATURES_EXT};
  const VkValidationFeatureEnableEXT enables[] = {
      VK_VALIDATION_FEATURE_ENABLE_SYNCHRONIZATION_VALIDATION_EXT};
  VkDebugUtilsMessengerCreateInfoEXT dbg{VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT};
  dbg.messageSeverity = VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT |
                        VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT;
  dbg.messageType = VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT |
                    VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT |
                    VK_DEBUG_UTILS_MESSAGE_TYPE_PERFORMANCE_BIT_EXT;
  dbg.pfnUserCallback = debug_callback;
  dbg.pUserData = this;

  VkInstanceCreateInfo ci{VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO};
  ci.pApplicationInfo = &app;
  if (validation_) {
    if (!has_layer(kValidationLayer))
      throw Error(std::string("OSOP_VALIDATION is set but ") + kValidationLayer +
                  " is not installed (Debian: apt-get install vulkan-validationlayers)");
    keep_validation_layer_mapped();
    layers.push_back(kValidationLayer);
    exts.push_back(VK_EXT_DEBUG_UTILS_EXTENSION_NAME);
    if (has_instance_extension(kValidationLayer, VK_EXT_VALIDATION_FEATURES_EXTENSION_NAME)) {
      exts.push_back(VK_EXT_VALIDATION_FEATURES_EXTENSION_NAME);
      features.enabledValidationFeatureCount = 1;
      features.pEnabledValidationFeatures = enables;
      dbg.pNext = &features;
    }
    ci.pNext = &dbg;  // also catches messages from vkCreateInstance itself
  }
  ci.enabledLayerCount = static_cast<uint32_t>(layers.size());
  ci.ppEnabledLayerNames = layers.data();
  ci.enabledExtensionCount = static_cast<uint32_t>(exts.size());
  ci.ppEnabledExtensionNames = exts.data();
  VkResult r = vkCreateInstance(&ci, nullptr, &instance_);
  if (r == VK_ERROR_INCOMPATIBLE_DRIVER) throw Error(kNoDeviceHelp);
  OSOP_VK_CHECK(r);

  if (validation_) {
    auto create = reinterpret_cast<PFN_vkCreateDebugUtilsMessengerEXT>(
        vkGetInstanceProcAddr(instance_, "vkCreateDebugUtilsMessengerEXT"));
    if (!create) throw Error("vkCreateDebugUtilsMessengerEXT is unavailable");
    dbg.pNext = nullptr;
    OSOP_VK_CHECK(create(instance_, &dbg, nullptr, &messenger_));
  }
}

void Context::pick_device(const std::string& request) {
  const auto pds = enumerate(instance_);
  if (pds.empty()) throw Error(kNoDeviceHelp);
  std::vector<Capabilities> caps;
  for (auto pd : pds) caps.push_back(query_capabilities(pd));

  auto describe_all = [&] {
    std::ostringstream os;
    for (size_t i = 0; i < caps.size(); ++i)
      os << "\n  " << i << ": " << caps[i].device_name << " ("
         << device_type_name(caps[i].device_type) << ")";
    return os.str();
  };

  int chosen = -1;
  if (!request.empty()) {
    const bool numeric =
        std::all_of(request.begin(), request.end(), [](unsigned char c) { return std::isdigit(c); });
    if (numeric) {
      const unsigned long idx = std::stoul(request);
      if (idx < caps.size()) chosen = static_cast<int>(idx);
    } else {
      for (size_t i = 0; i < caps.size() && chosen < 0; ++i)
        if (lower(caps[i].device_name).find(lower(request)) != std::string::npos)
          chosen = static_cast<int>(i);
    }
    if (chosen < 0)
      throw Error("OSOP_DEVICE='" + request +
                  "' matches no Vulkan device (give an index or part of a name). Devices:" +
                  describe_all());
  } else {
    int best_rank = -1;
    for (size_t i = 0; i < caps.size(); ++i) {
      if (caps[i].api_version < VK_API_VERSION_1_2) continue;
      const int rank = type_rank(caps[i].device_type);
      if (rank > best_rank) best_rank = rank, chosen = static_cast<int>(i);
    }
    if (chosen < 0)
      throw Error("no Vulkan 1.2 device found (osop needs Vulkan 1.2). Devices:" + describe_all());
  }
  if (caps[chosen].api_version < VK_API_VERSION_1_2)
    throw Error("device '" + caps[chosen].device_name + "' supports only Vulkan " +
                std::to_string(VK_API_VERSION_MAJOR(caps[chosen].api_version)) + "." +
                std::to_string(VK_API_VERSION_MINOR(caps[chosen].api_version)) +
                "; osop needs 1.2");
  physical_ = pds[chosen];
  caps_ = caps[chosen];
  device_index_ = static_cast<uint32_t>(chosen);
}

void Context::create_device() {
  uint32_t nq = 0;
  vkGetPhysicalDeviceQueueFamilyProperties(physical_, &nq, nullptr);
  std::vector<VkQueueFamilyProperties> qf(nq);
  vkGetPhysicalDeviceQueueFamilyProperties(physical_, &nq, qf.data());
  int family = -1;
  for (uint32_t i = 0; i < nq; ++i) {
    if (!(qf[i].queueFlags & VK_QUEUE_COMPUTE_BIT)) continue;
    // Prefer a family with timestamps; among those the first (usually the universal queue).
    if (family < 0 || (qf[family].timestampValidBits == 0 && qf[i].timestampValidBits > 0))
      family = static_cast<int>(i);
  }
  if (family < 0) throw Error("device '" + caps_.device_name + "' has no compute queue");
  queue_family_ = static_cast<uint32_t>(family);
  caps_.timestamp_valid_bits = qf[family].timestampValidBits;
  caps_.timestamps = caps_.timestamp_valid_bits > 0 && caps_.timestamp_period_ns > 0;

  const float priority = 1.0f;
  VkDeviceQueueCreateInfo qci{VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO};
  qci.queueFamilyIndex = queue_family_;
  qci.queueCount = 1;
  qci.pQueuePriorities = &priority;

  VkPhysicalDeviceVulkan12Features f12{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES};
  f12.shaderFloat16 = caps_.shader_float16;
  f12.shaderInt8 = caps_.shader_int8;
  f12.timelineSemaphore = caps_.timeline_semaphore;
  f12.shaderBufferInt64Atomics = caps_.buffer_int64_atomics;
  VkPhysicalDeviceVulkan11Features f11{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_1_FEATURES};
  f11.storageBuffer16BitAccess = caps_.storage_buffer_16bit;
  f11.pNext = &f12;
  VkPhysicalDeviceFeatures2 features{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2};
  features.pNext = &f11;
  vkGetPhysicalDeviceFeatures(physical_, &features.features);
  // Only what the kernels use; robustBufferAccess costs bounds checks on some drivers.
  const VkBool32 int64 = features.features.shaderInt64;
  features.features = VkPhysicalDeviceFeatures{};
  features.features.shaderInt64 = int64;

  VkDeviceCreateInfo dci{VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO};
  dci.pNext = &features;
  dci.queueCreateInfoCount = 1;
  dci.pQueueCreateInfos = &qci;
  OSOP_VK_CHECK(vkCreateDevice(physical_, &dci, nullptr, &device_));
  vkGetDeviceQueue(device_, queue_family_, 0, &queue_);
}

}  // namespace osop::vk
