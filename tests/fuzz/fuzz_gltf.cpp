// glTF 2.0 models (render/mesh_gltf.cpp, tinygltf underneath): binary .glb when the input
// starts with the GLB magic, JSON .gltf otherwise.
#include <cstring>

#include "fuzz_input.hpp"
#include "render/mesh.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const bool glb = size >= 4 && std::memcmp(data, "glTF", 4) == 0;
  const std::string path = osop::fuzz::write_input(data, size, glb ? "model.glb" : "model.gltf");
  osop::fuzz::refuse_or_read([&] { osop::load_mesh(path); });
  return 0;
}
