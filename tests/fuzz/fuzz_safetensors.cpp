// safetensors files (nn/safetensors.cpp): the weights and the per-object feature cache.
#include "fuzz_input.hpp"
#include "nn/safetensors.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = osop::fuzz::write_input(data, size, "weights.safetensors");
  osop::fuzz::refuse_or_read([&] { osop::nn::WeightFile::load(path); });
  return 0;
}
