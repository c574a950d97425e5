// PLY models (ASCII and binary little-endian; render/mesh_ply.cpp) through load_mesh,
// which also validates and measures the mesh.
#include "fuzz_input.hpp"
#include "render/mesh.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = osop::fuzz::write_input(data, size, "model.ply");
  osop::fuzz::refuse_or_read([&] { osop::load_mesh(path); });
  return 0;
}
