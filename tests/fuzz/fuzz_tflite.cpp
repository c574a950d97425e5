// TFLite flatbuffers (nn/tflite.cpp): the reader osop converts the pretrained backbones
// with; parsed from memory, as load() does after reading the file.
#include "fuzz_input.hpp"
#include "nn/tflite.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  osop::fuzz::refuse_or_read([&] { osop::nn::tflite::parse(data, size, "fuzz.tflite"); });
  return 0;
}
