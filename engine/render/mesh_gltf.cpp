// glTF 2.0 reader through tinygltf: every triangle primitive of every mesh in the default
// scene, with node transforms applied; POSITION, NORMAL, TEXCOORD_0, COLOR_0; the
// base-colour texture (first one found) and factor. Coordinates in the file's units
// (metres, by the glTF convention: pass the unit option).
#include <tiny_gltf.h>

#include <Eigen/Geometry>
#include <functional>

#include "render/mesh.hpp"

namespace osop {
namespace {

// g.<vector>[i], or a MeshError naming the file, what was indexed and the index (a file
// may point anywhere).
template <class T>
const T& pick(const std::vector<T>& v, int i, const char* what, const std::string& file) {
  if (i < 0 || size_t(i) >= v.size())
    throw MeshError("glTF '" + file + "': " + what + " index " + std::to_string(i) + " out of range (the file has " +
                    std::to_string(v.size()) + ")");
  return v[size_t(i)];
}

// Reads accessor element i as up to 4 floats (normalised integers are scaled to [0, 1]).
Eigen::Vector4f read_accessor(const tinygltf::Model& g, const tinygltf::Accessor& a, size_t i, const std::string& file) {
  const tinygltf::BufferView& bv = pick(g.bufferViews, a.bufferView, "bufferView", file);
  const tinygltf::Buffer& buf = pick(g.buffers, bv.buffer, "buffer", file);
  const int comps = tinygltf::GetNumComponentsInType(a.type);
  const int csize = tinygltf::GetComponentSizeInBytes(a.componentType);
  const size_t stride = a.ByteStride(bv) > 0 ? size_t(a.ByteStride(bv)) : size_t(comps * csize);
  const size_t off = bv.byteOffset + a.byteOffset + i * stride;
  if (off + size_t(comps * csize) > buf.data.size()) throw MeshError("glTF '" + file + "': accessor reads past its buffer");
  const unsigned char* p = buf.data.data() + off;
  Eigen::Vector4f out(0, 0, 0, 1);
  for (int c = 0; c < comps && c < 4; ++c) {
    const unsigned char* q = p + c * csize;
    switch (a.componentType) {
      case TINYGLTF_COMPONENT_TYPE_FLOAT: { float v; std::memcpy(&v, q, 4); out[c] = v; break; }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: out[c] = a.normalized ? q[0] / 255.0f : q[0]; break;
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: { uint16_t v; std::memcpy(&v, q, 2); out[c] = a.normalized ? v / 65535.0f : v; break; }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: { uint32_t v; std::memcpy(&v, q, 4); out[c] = float(v); break; }
      default: throw MeshError("glTF '" + file + "': unsupported accessor component type");
    }
  }
  return out;
}

Eigen::Matrix4d node_matrix(const tinygltf::Node& n) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  if (n.matrix.size() == 16) {
    for (int i = 0; i < 16; ++i) m(i % 4, i / 4) = n.matrix[i];  // column-major
    return m;
  }
  Eigen::Affine3d t = Eigen::Affine3d::Identity();
  if (n.translation.size() == 3) t.translate(Eigen::Vector3d(n.translation[0], n.translation[1], n.translation[2]));
  if (n.rotation.size() == 4) t.rotate(Eigen::Quaterniond(n.rotation[3], n.rotation[0], n.rotation[1], n.rotation[2]));
  if (n.scale.size() == 3) t.scale(Eigen::Vector3d(n.scale[0], n.scale[1], n.scale[2]));
  return t.matrix();
}

}  // namespace

Mesh read_gltf(const std::string& path) {
  tinygltf::Model g;
  tinygltf::TinyGLTF loader;
  std::string err, warn;
  const bool binary = path.size() >= 4 && path.substr(path.size() - 4) == ".glb";
  const bool ok = binary ? loader.LoadBinaryFromFile(&g, &err, &warn, path) : loader.LoadASCIIFromFile(&g, &err, &warn, path);
  if (!ok) throw MeshError("cannot read glTF '" + path + "': " + (err.empty() ? warn : err));
  Mesh m;
  bool any_color = false;
  // Depth first; a node already on the path is a cycle (a node its own ancestor), which
  // would recurse forever, and one reached twice has two parents, which glTF forbids
  // (nodes form disjoint trees) and which could multiply the geometry exponentially.
  std::vector<char> on_path(g.nodes.size(), 0), seen(g.nodes.size(), 0);
  std::function<void(int, const Eigen::Matrix4d&)> visit = [&](int ni, const Eigen::Matrix4d& parent) {
    const tinygltf::Node& node = pick(g.nodes, ni, "node", path);
    if (on_path[size_t(ni)]) throw MeshError("glTF '" + path + "': node " + std::to_string(ni) + " is its own ancestor (a cycle in the node tree)");
    if (seen[size_t(ni)]) throw MeshError("glTF '" + path + "': node " + std::to_string(ni) + " has more than one parent (glTF nodes form trees)");
    on_path[size_t(ni)] = seen[size_t(ni)] = 1;
    const Eigen::Matrix4d world = parent * node_matrix(node);
    const Eigen::Matrix3d nmat = world.topLeftCorner<3, 3>().inverse().transpose();
    if (node.mesh >= 0) {
      for (const tinygltf::Primitive& prim : pick(g.meshes, node.mesh, "mesh", path).primitives) {
        if (prim.mode != TINYGLTF_MODE_TRIANGLES && prim.mode != -1) continue;
        auto pos_it = prim.attributes.find("POSITION");
        if (pos_it == prim.attributes.end()) throw MeshError("glTF '" + path + "': primitive without POSITION");
        const tinygltf::Accessor& pa = pick(g.accessors, pos_it->second, "accessor", path);
        const int base = int(m.positions.size());
        auto attr = [&](const char* name) -> const tinygltf::Accessor* {
          auto it = prim.attributes.find(name);
          return it == prim.attributes.end() ? nullptr : &pick(g.accessors, it->second, "accessor", path);
        };
        const tinygltf::Accessor *na = attr("NORMAL"), *ta = attr("TEXCOORD_0"), *ca = attr("COLOR_0");
        for (size_t i = 0; i < pa.count; ++i) {
          const Eigen::Vector4f p = read_accessor(g, pa, i, path);
          m.positions.push_back((world * Eigen::Vector4d(p.x(), p.y(), p.z(), 1.0)).head<3>().cast<float>());
          m.normals.push_back(na ? (nmat * read_accessor(g, *na, i, path).head<3>().cast<double>()).cast<float>() : Eigen::Vector3f(0, 0, 0));
          m.uvs.push_back(ta ? read_accessor(g, *ta, i, path).head<2>() : Eigen::Vector2f(0, 0));
          m.colors.push_back(ca ? read_accessor(g, *ca, i, path).head<3>() : Eigen::Vector3f(1, 1, 1));
          any_color = any_color || ca;
        }
        if (prim.indices >= 0) {
          const tinygltf::Accessor& ia = pick(g.accessors, prim.indices, "accessor", path);
          const auto index = [&](size_t i) {  // checked before the cast: a float beyond int is undefined
            const float v = read_accessor(g, ia, i, path).x();
            if (!(v >= 0 && v < float(pa.count)))
              throw MeshError("glTF '" + path + "': vertex index " + std::to_string(v) + " beyond the primitive's " + std::to_string(pa.count) + " vertices");
            return base + int(v);
          };
          for (size_t i = 0; i + 2 < ia.count; i += 3) m.faces.emplace_back(index(i), index(i + 1), index(i + 2));
        } else {
          for (size_t i = 0; i + 2 < pa.count; i += 3) m.faces.emplace_back(base + int(i), base + int(i + 1), base + int(i + 2));
        }
        if (prim.material >= 0 && m.texture.empty()) {
          const auto& pbr = pick(g.materials, prim.material, "material", path).pbrMetallicRoughness;
          if (pbr.baseColorFactor.size() >= 3)
            m.color_factor = Eigen::Vector3f(float(pbr.baseColorFactor[0]), float(pbr.baseColorFactor[1]), float(pbr.baseColorFactor[2]));
          if (pbr.baseColorTexture.index >= 0) {
            const tinygltf::Texture& tex = pick(g.textures, pbr.baseColorTexture.index, "texture", path);
            const tinygltf::Image& img = pick(g.images, tex.source, "image", path);
            if (img.image.empty()) throw MeshError("glTF '" + path + "': base-colour texture '" + img.uri + "' is missing or unreadable");
            if (img.component < 1 || img.component > 4 || img.width <= 0 || img.height <= 0 ||
                img.image.size() < size_t(img.width) * img.height * size_t(img.component))
              throw MeshError("glTF '" + path + "': base-colour texture '" + img.uri + "' has inconsistent size or channels");
            m.texture.width = img.width;
            m.texture.height = img.height;
            m.texture.channels = 3;
            m.texture.pixels.resize(size_t(img.width) * img.height * 3);
            for (size_t p = 0; p < size_t(img.width) * img.height; ++p)
              for (int c = 0; c < 3; ++c) m.texture.pixels[p * 3 + c] = img.image[p * img.component + std::min(c, img.component - 1)];
          }
        }
      }
    }
    for (int child : node.children) visit(child, world);
    on_path[size_t(ni)] = 0;
  };
  const int scene = g.defaultScene >= 0 ? g.defaultScene : 0;
  if (g.scenes.empty()) {
    for (size_t i = 0; i < g.nodes.size(); ++i) visit(int(i), Eigen::Matrix4d::Identity());
  } else {
    for (int n : pick(g.scenes, scene, "scene", path).nodes) visit(n, Eigen::Matrix4d::Identity());
  }
  if (!any_color) m.colors.clear();
  return m;
}

}  // namespace osop
