// Template banks (render/template_bank.cpp): the header alone, as the cache check reads
// it, then the whole bank.
#include "fuzz_input.hpp"
#include "render/template_bank.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = osop::fuzz::write_input(data, size, "templates.osopbank");
  osop::fuzz::refuse_or_read([&] { osop::TemplateBank::load_header(path); });
  osop::fuzz::refuse_or_read([&] { osop::TemplateBank::load(path); });
  return 0;
}
