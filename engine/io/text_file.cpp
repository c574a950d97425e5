#include "io/text_file.hpp"

#include <filesystem>
#include <fstream>
#include <stdexcept>

namespace osop {

void write_text_atomic(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream o(tmp);
    o << text;
    if (!o) throw std::runtime_error("cannot write '" + path + "'");
  }
  std::filesystem::rename(tmp, path);
}

}  // namespace osop
