// Images (io/image.cpp, OpenImageIO underneath): the RGB reader and the 16-bit depth
// reader on the same bytes.
#include "fuzz_input.hpp"
#include "io/image.hpp"

// OpenImageIO leaks a string on some malformed PNGs (tests/sanitize/lsan.supp says why). The
// suppression names its function, which the fast unwinder never reaches (libstdc++ has no
// frame pointers), so this harness records full allocation stacks.
extern "C" const char* __asan_default_options() { return "fast_unwind_on_malloc=0"; }

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = osop::fuzz::write_input(data, size, "image.png");
  osop::fuzz::refuse_or_read([&] { osop::to_rgb(osop::read_image8(path)); });
  osop::fuzz::refuse_or_read([&] {
    int w = 0, h = 0;
    osop::read_image16(path, &w, &h);
  });
  return 0;
}
