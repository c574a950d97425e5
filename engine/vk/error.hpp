// Errors raised by the Vulkan runtime. Setup paths throw osop::vk::Error with the call
// site and the VkResult name; hot recording paths check cheap invariants and throw the
// same type so that a caller sees one kind of failure.
#pragma once

#include <vulkan/vulkan.h>

#include <stdexcept>
#include <string>

namespace osop::vk {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};

const char* result_name(VkResult r);

[[noreturn]] void throw_vk(VkResult r, const char* expr, const char* file, int line);

}  // namespace osop::vk

#define OSOP_VK_CHECK(expr)                                                   \
  do {                                                                        \
    VkResult osop_vk_r_ = (expr);                                             \
    if (osop_vk_r_ != VK_SUCCESS) ::osop::vk::throw_vk(osop_vk_r_, #expr, __FILE__, __LINE__); \
  } while (0)
