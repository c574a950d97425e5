// osop: the command-line tool. Subcommands so far:
//   osop devices   list the Vulkan devices with their limits (OSOP_DEVICE picks one)
#include <cstdio>
#include <cstring>
#include <exception>
#include <string>

#include "vk/capabilities.hpp"
#include "vk/context.hpp"

namespace {

constexpr const char* kUsage =
    "usage: osop <command> [options]\n"
    "\n"
    "commands:\n"
    "  devices    list Vulkan devices and their limits; marks the one osop would use\n"
    "\n"
    "environment:\n"
    "  OSOP_DEVICE=<index|name>   choose a device (default: a GPU if present, else lavapipe)\n"
    "  OSOP_VALIDATION=1          enable the Vulkan validation layer\n";

int cmd_devices() {
  const auto devices = osop::vk::list_devices();
  if (devices.empty()) {
    std::fprintf(stderr, "osop: no Vulkan device found; install mesa-vulkan-drivers\n");
    return 1;
  }
  osop::vk::Context ctx;
  for (const auto& d : devices) {
    std::printf("%s[%u] %s\n", d.index == ctx.device_index() ? "* " : "  ", d.index,
                d.caps.summary().c_str());
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h")) {
    std::fputs(kUsage, argc < 2 ? stderr : stdout);
    return argc < 2 ? 2 : 0;
  }
  const std::string cmd = argv[1];
  try {
    if (cmd == "devices") return cmd_devices();
    std::fprintf(stderr, "osop: unknown command '%s'\n\n%s", cmd.c_str(), kUsage);
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "osop: %s\n", e.what());
    return 1;
  }
}
