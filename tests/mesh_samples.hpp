// Small model files shared by the mesh tests and the fuzzers' seed corpus.
#pragma once

#include <tiny_gltf.h>

#include <cstdint>
#include <cstring>

namespace osop::test {

// An ASCII PLY header for three vertices (x y z) and one face.
inline constexpr const char* kPlyHeader =
    "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
    "element face 1\nproperty list uchar int vertex_indices\nend_header\n";

// One triangle, translated by (10, 20, 30) by its node; coordinates in metres.
inline tinygltf::Model triangle_gltf() {
  tinygltf::Model g;
  const float pos[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  const uint16_t idx[3] = {0, 1, 2};
  tinygltf::Buffer buf;
  buf.data.resize(sizeof pos + sizeof idx + 2);
  std::memcpy(buf.data.data(), pos, sizeof pos);
  std::memcpy(buf.data.data() + sizeof pos, idx, sizeof idx);
  g.buffers.push_back(buf);
  tinygltf::BufferView pv, iv;
  pv.buffer = 0, pv.byteOffset = 0, pv.byteLength = sizeof pos;
  iv.buffer = 0, iv.byteOffset = sizeof pos, iv.byteLength = sizeof idx;
  g.bufferViews = {pv, iv};
  tinygltf::Accessor pa, ia;
  pa.bufferView = 0, pa.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT, pa.count = 3, pa.type = TINYGLTF_TYPE_VEC3;
  pa.minValues = {0, 0, 0}, pa.maxValues = {1, 1, 0};
  ia.bufferView = 1, ia.componentType = TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, ia.count = 3, ia.type = TINYGLTF_TYPE_SCALAR;
  g.accessors = {pa, ia};
  tinygltf::Primitive prim;
  prim.attributes["POSITION"] = 0;
  prim.indices = 1;
  prim.mode = TINYGLTF_MODE_TRIANGLES;
  prim.material = 0;
  tinygltf::Mesh mesh;
  mesh.primitives.push_back(prim);
  g.meshes.push_back(mesh);
  tinygltf::Material mat;
  mat.pbrMetallicRoughness.baseColorFactor = {0.5, 0.25, 1.0, 1.0};
  g.materials.push_back(mat);
  tinygltf::Node node;
  node.mesh = 0;
  node.translation = {10, 20, 30};
  g.nodes.push_back(node);
  tinygltf::Scene scene;
  scene.nodes = {0};
  g.scenes.push_back(scene);
  g.defaultScene = 0;
  return g;
}

}  // namespace osop::test
