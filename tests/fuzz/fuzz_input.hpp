// Shared by the libFuzzer harnesses: osop's readers take paths (as users give them), so
// each input is written to one file per process, then read through the real entry point.
// A reader may refuse an input only by throwing std::exception (a clear message for the
// user); anything else (a crash, a sanitizer report, an allocation past -malloc_limit_mb,
// a hang past -timeout) is a finding.
#pragma once

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <exception>
#include <filesystem>
#include <fstream>
#include <string>

namespace osop::fuzz {

// The input's bytes as the file `name` in a folder of this process's own.
inline std::string write_input(const uint8_t* data, size_t size, const std::string& name) {
  static const std::filesystem::path dir = [] {
    const auto d = std::filesystem::temp_directory_path() / ("osop-fuzz-" + std::to_string(getpid()));
    std::filesystem::create_directories(d);
    return d;
  }();
  const std::string path = (dir / name).string();
  std::ofstream(path, std::ios::binary | std::ios::trunc).write(reinterpret_cast<const char*>(data), std::streamsize(size));
  return path;
}

// Runs a reader; a refusal (std::exception) is a correct outcome.
template <class F>
void refuse_or_read(F&& read) {
  try {
    read();
  } catch (const std::exception&) {
  }
}

}  // namespace osop::fuzz
