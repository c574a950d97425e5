// Writing files safely: through a temporary file beside the target with a name unique to
// this process and call, renamed into place on success and removed on failure, so that an
// interrupted or failed write never leaves half a file or a stray temporary, and two
// processes writing one cache never collide. Targets that are not regular files (a
// symlink, a FIFO, a device, a directory) are refused: renaming would replace them.
#pragma once

#include <functional>
#include <ostream>
#include <string>
#include <vector>

namespace osop {

// Throws std::runtime_error naming `path` when it exists and is not a regular file.
void check_output_target(const std::string& path);
// "DIR/.NAME.tmp<pid>_<n>EXT" beside `path` (EXT kept: image writers choose by it).
std::string unique_temp_path(const std::string& path);
// check_output_target, then `write` into a unique temporary (binary stream), then rename.
// Throws std::runtime_error naming the file (and `what` it is) when anything fails; the
// temporary is removed.
void write_file_atomic(const std::string& path, const std::function<void(std::ostream&)>& write, const std::string& what = "file");
// Throws std::runtime_error when `output` is one of `inputs` (the same file, by any path):
// writing a result over the model or image it came from destroys it.
void check_not_an_input(const std::string& output, const std::vector<std::string>& inputs);
// write_file_atomic of a text.
void write_text_atomic(const std::string& path, const std::string& text);

}  // namespace osop
