// Writing a text file atomically: to a temporary name beside it, then renamed into place,
// so that an interrupted write never leaves half a file (results, detections, JSON).
#pragma once

#include <string>

namespace osop {

// Throws std::runtime_error naming the file when it cannot be written.
void write_text_atomic(const std::string& path, const std::string& text);

}  // namespace osop
