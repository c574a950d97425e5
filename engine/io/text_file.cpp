#include "io/text_file.hpp"

#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <stdexcept>

namespace osop {

namespace fs = std::filesystem;

void check_output_target(const std::string& path) {
  std::error_code ec;
  const fs::file_status st = fs::symlink_status(path, ec);
  if (ec || !fs::exists(st)) return;
  if (fs::is_symlink(st)) throw std::runtime_error("output '" + path + "' is a symbolic link; give the file it points to, or another name");
  if (!fs::is_regular_file(st)) throw std::runtime_error("output '" + path + "' exists and is not a regular file (a directory, FIFO or device)");
}

std::string unique_temp_path(const std::string& path) {
  static std::atomic<unsigned> counter{0};
  const fs::path p(path);
  std::string name = ".";  // built by appends: GCC 12 warns falsely (-Wrestrict) on "." + string
  name += p.filename().string();
  name += ".tmp";
  name += std::to_string(::getpid());
  name += "_";
  name += std::to_string(counter++);
  name += p.extension().string();
  return (p.parent_path() / name).string();
}

void write_file_atomic(const std::string& path, const std::function<void(std::ostream&)>& write, const std::string& what) {
  check_output_target(path);
  const std::string tmp = unique_temp_path(path);
  try {
    {
      std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
      if (!out) throw std::runtime_error("cannot write " + what + " '" + path + "' (its folder is missing or read-only?)");
      write(out);
      out.flush();
      if (!out) throw std::runtime_error("writing " + what + " '" + path + "' failed (disk full?)");
    }
    fs::rename(tmp, path);
  } catch (...) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw;
  }
}

void check_not_an_input(const std::string& output, const std::vector<std::string>& inputs) {
  std::error_code ec;
  if (output.empty() || !fs::exists(output, ec)) return;
  for (const auto& in : inputs)
    if (!in.empty() && fs::exists(in, ec) && fs::equivalent(output, in, ec))
      throw std::runtime_error("output '" + output + "' is the input '" + in + "': refusing to overwrite it");
}

void write_text_atomic(const std::string& path, const std::string& text) {
  write_file_atomic(path, [&](std::ostream& o) { o << text; }, "file");
}

}  // namespace osop
