// Wavefront OBJ + MTL reader: v/vt/vn/f (any of v, v/vt, v//vn, v/vt/vn; negative indices;
// polygons fanned into triangles), the map_Kd texture and Kd colour of the material used.
// Corners with different (v, vt, vn) become separate vertices.
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <tuple>

#include "render/mesh.hpp"

#include "io/text_file.hpp"

namespace osop {
namespace {

struct Material {
  std::string map_kd;
  Eigen::Vector3f kd{1, 1, 1};
};

std::map<std::string, Material> read_mtl(const std::filesystem::path& file) {
  std::map<std::string, Material> out;
  std::ifstream in(file);
  if (!in) throw MeshError("cannot open material library '" + file.string() + "'");
  std::string line, current;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream ls(line);
    std::string kw;
    ls >> kw;
    if (kw == "newmtl") {
      ls >> current;
      out[current];
    } else if (kw == "map_Kd" && !current.empty()) {
      std::string rest;
      std::getline(ls >> std::ws, rest);
      // Options such as -s/-o precede the file name; the name is the last token.
      out[current].map_kd = rest.substr(rest.find_last_of(' ') == std::string::npos ? 0 : rest.find_last_of(' ') + 1);
    } else if (kw == "Kd" && !current.empty()) {
      ls >> out[current].kd.x() >> out[current].kd.y() >> out[current].kd.z();
    }
  }
  return out;
}

// Reads n floats with strtof, which (unlike operator>>) accepts "nan" and "inf": real
// files carry NaN normals (YCB's pear), which finalize_mesh replaces by computed ones,
// while a NaN position is still rejected there with its vertex index.
template <int N>
bool read_floats(std::istringstream& ls, Eigen::Matrix<float, N, 1>& out) {
  for (int i = 0; i < N; ++i) {
    std::string tok;
    if (!(ls >> tok)) return false;
    char* end = nullptr;
    out[i] = std::strtof(tok.c_str(), &end);
    if (end == tok.c_str() || *end != '\0') return false;
  }
  return true;
}

}  // namespace

Mesh read_obj(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw MeshError("cannot open OBJ '" + path + "'");
  const std::filesystem::path dir = std::filesystem::path(path).parent_path();
  std::vector<Eigen::Vector3f> v, vn;
  std::vector<Eigen::Vector2f> vt;
  std::map<std::string, Material> materials;
  std::string used_material;
  Mesh m;
  std::map<std::tuple<int, int, int>, int> corner_index;
  size_t line_no = 0;
  std::string line;
  auto fail = [&](const std::string& why) {
    throw MeshError("OBJ '" + path + "' line " + std::to_string(line_no) + ": " + why);
  };
  auto resolve = [&](int idx, size_t n, const char* what) -> int {
    const long r = idx > 0 ? idx - 1 : long(n) + idx;  // 1-based, negative = relative
    if (idx == 0 || r < 0 || r >= long(n)) fail(std::string(what) + " index " + std::to_string(idx) + " out of range");
    return int(r);
  };
  while (std::getline(in, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream ls(line);
    std::string kw;
    ls >> kw;
    if (kw == "v") {
      Eigen::Vector3f p;
      if (!read_floats<3>(ls, p)) fail("malformed vertex");
      v.push_back(p);
    } else if (kw == "vt") {
      Eigen::Vector2f t;
      if (!read_floats<2>(ls, t)) fail("malformed texture coordinate");
      vt.push_back(t);
    } else if (kw == "vn") {
      Eigen::Vector3f n;
      if (!read_floats<3>(ls, n)) fail("malformed normal");
      vn.push_back(n);
    } else if (kw == "f") {
      std::vector<int> corners;
      std::string tok;
      while (ls >> tok) {
        int iv = 0, it = 0, in_ = 0;
        const size_t s1 = tok.find('/');
        try {
          iv = std::stoi(tok.substr(0, s1));
          if (s1 != std::string::npos) {
            const size_t s2 = tok.find('/', s1 + 1);
            const std::string t = tok.substr(s1 + 1, s2 == std::string::npos ? std::string::npos : s2 - s1 - 1);
            if (!t.empty()) it = std::stoi(t);
            if (s2 != std::string::npos && s2 + 1 < tok.size()) in_ = std::stoi(tok.substr(s2 + 1));
          }
        } catch (const std::exception&) {
          fail("malformed face corner '" + tok + "'");
        }
        const auto key = std::make_tuple(resolve(iv, v.size(), "vertex"),
                                         it ? resolve(it, vt.size(), "texture coordinate") : -1,
                                         in_ ? resolve(in_, vn.size(), "normal") : -1);
        auto found = corner_index.find(key);
        if (found == corner_index.end()) {
          found = corner_index.emplace(key, int(m.positions.size())).first;
          m.positions.push_back(v[std::get<0>(key)]);
          m.uvs.push_back(std::get<1>(key) >= 0 ? Eigen::Vector2f(vt[std::get<1>(key)].x(), 1.0f - vt[std::get<1>(key)].y())
                                                : Eigen::Vector2f(0, 0));
          m.normals.push_back(std::get<2>(key) >= 0 ? vn[std::get<2>(key)] : Eigen::Vector3f(0, 0, 0));
        }
        corners.push_back(found->second);
      }
      if (corners.size() < 3) fail("face with fewer than 3 corners");
      for (size_t k = 1; k + 1 < corners.size(); ++k) m.faces.emplace_back(corners[0], corners[k], corners[k + 1]);
    } else if (kw == "mtllib") {
      std::string name;
      std::getline(ls >> std::ws, name);
      const auto lib = dir / name;
      if (std::filesystem::exists(lib)) {
        auto mats = read_mtl(lib);
        materials.insert(mats.begin(), mats.end());
      } else {
        std::cerr << "osop: warning: material library '" << lib.string() << "' of '" << path << "' is missing\n";
      }
    } else if (kw == "usemtl") {
      std::string name;
      ls >> name;
      if (used_material.empty()) used_material = name;  // one material per model
    }
  }
  if (vt.empty()) m.uvs.clear();
  if (vn.empty()) m.normals.clear();
  if (!used_material.empty() && materials.count(used_material)) {
    const Material& mat = materials[used_material];
    m.color_factor = mat.kd;
    if (!mat.map_kd.empty()) {
      const auto tex = dir / mat.map_kd;
      if (!std::filesystem::exists(tex))
        throw MeshError("OBJ '" + path + "': texture '" + tex.string() + "' is missing");
      if (vt.empty()) throw MeshError("OBJ '" + path + "' has a texture but no texture coordinates");
      m.texture = read_image8(tex.string(), 3);
    }
  }
  return m;
}

}  // namespace osop

namespace osop {

void write_obj(const std::string& path, const Mesh& m) {
  namespace fs = std::filesystem;
  const fs::path p(path);
  const std::string stem = p.stem().string();
  const fs::path dir = p.parent_path().empty() ? fs::path(".") : p.parent_path();
  const bool tex = m.textured();
  if (tex) write_image8((dir / (stem + ".png")).string(), m.texture);
  try {
    write_file_atomic((dir / (stem + ".mtl")).string(), [&](std::ostream& mtl) {
      mtl << "newmtl material\nKd " << m.color_factor.x() << " " << m.color_factor.y() << " " << m.color_factor.z() << "\n";
      if (tex) mtl << "map_Kd " << stem << ".png\n";
    }, "material");
    write_file_atomic(path, [&](std::ostream& o) {
      o << "# osop mesh (mm)\nmtllib " << stem << ".mtl\nusemtl material\n";
      for (const auto& v : m.positions) o << "v " << v.x() << " " << v.y() << " " << v.z() << "\n";
      // OBJ's v runs upwards; osop's uv has v = 0 at the image top.
      if (tex)
        for (const auto& t : m.uvs) o << "vt " << t.x() << " " << 1.0f - t.y() << "\n";
      for (const auto& n : m.normals) o << "vn " << n.x() << " " << n.y() << " " << n.z() << "\n";
      for (const auto& f : m.faces) {
        o << "f";
        for (int c = 0; c < 3; ++c) {
          const int i = f[c] + 1;
          o << " " << i << "/" << (tex ? std::to_string(i) : "") << "/" << i;
        }
        o << "\n";
      }
    }, "mesh");
  } catch (const MeshError&) {
    throw;
  } catch (const std::runtime_error& e) {
    throw MeshError(e.what());
  }
}

}  // namespace osop
