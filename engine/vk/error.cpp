#include "vk/error.hpp"

#include <sstream>

namespace osop::vk {

const char* result_name(VkResult r) {
  switch (r) {
#define OSOP_CASE(x) \
  case x:            \
    return #x;
    OSOP_CASE(VK_SUCCESS)
    OSOP_CASE(VK_NOT_READY)
    OSOP_CASE(VK_TIMEOUT)
    OSOP_CASE(VK_EVENT_SET)
    OSOP_CASE(VK_EVENT_RESET)
    OSOP_CASE(VK_INCOMPLETE)
    OSOP_CASE(VK_ERROR_OUT_OF_HOST_MEMORY)
    OSOP_CASE(VK_ERROR_OUT_OF_DEVICE_MEMORY)
    OSOP_CASE(VK_ERROR_INITIALIZATION_FAILED)
    OSOP_CASE(VK_ERROR_DEVICE_LOST)
    OSOP_CASE(VK_ERROR_MEMORY_MAP_FAILED)
    OSOP_CASE(VK_ERROR_LAYER_NOT_PRESENT)
    OSOP_CASE(VK_ERROR_EXTENSION_NOT_PRESENT)
    OSOP_CASE(VK_ERROR_FEATURE_NOT_PRESENT)
    OSOP_CASE(VK_ERROR_INCOMPATIBLE_DRIVER)
    OSOP_CASE(VK_ERROR_TOO_MANY_OBJECTS)
    OSOP_CASE(VK_ERROR_FORMAT_NOT_SUPPORTED)
    OSOP_CASE(VK_ERROR_FRAGMENTED_POOL)
    OSOP_CASE(VK_ERROR_UNKNOWN)
    OSOP_CASE(VK_ERROR_OUT_OF_POOL_MEMORY)
    OSOP_CASE(VK_ERROR_INVALID_EXTERNAL_HANDLE)
    OSOP_CASE(VK_ERROR_FRAGMENTATION)
    OSOP_CASE(VK_ERROR_INVALID_OPAQUE_CAPTURE_ADDRESS)
#undef OSOP_CASE
    default:
      return "VK_RESULT_UNKNOWN";
  }
}

void throw_vk(VkResult r, const char* expr, const char* file, int line) {
  std::ostringstream os;
  os << file << ":" << line << ": " << expr << " failed with " << result_name(r) << " ("
     << static_cast<int>(r) << ")";
  throw Error(os.str());
}

}  // namespace osop::vk
