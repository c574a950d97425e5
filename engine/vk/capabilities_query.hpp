// Internal: reading Capabilities from a physical device (used by Context and list_devices).
#pragma once

#include "vk/capabilities.hpp"

namespace osop::vk {

Capabilities query_capabilities(VkPhysicalDevice pd);
void apply_environment_overrides(Capabilities& c);

}  // namespace osop::vk
