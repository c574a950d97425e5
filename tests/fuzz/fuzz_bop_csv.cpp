// BOP results files (io/bop.cpp read_results): the CSV `osop eval` reads.
#include "fuzz_input.hpp"
#include "io/bop.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = osop::fuzz::write_input(data, size, "results.csv");
  osop::fuzz::refuse_or_read([&] { osop::bop::read_results(path); });
  return 0;
}
