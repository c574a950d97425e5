// Forward declarations of the runtime's classes, for headers that only pass them by
// reference (keeps Vulkan's headers out of every interface).
#pragma once

namespace osop::vk {
class Buffer;
class Context;
class Kernel;
class Recorder;
class Scheduler;
}  // namespace osop::vk
