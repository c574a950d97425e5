// Wavefront OBJ models (render/mesh_obj.cpp) through load_mesh.
#include "fuzz_input.hpp"
#include "render/mesh.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = osop::fuzz::write_input(data, size, "model.obj");
  osop::fuzz::refuse_or_read([&] { osop::load_mesh(path); });
  return 0;
}
