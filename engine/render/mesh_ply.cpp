// PLY reader (ASCII and binary little-endian), for BOP models: positions, normals, vertex
// colours, per-vertex texture_u/texture_v or per-face texcoord lists, `comment TextureFile`.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <unordered_map>

#include "render/mesh.hpp"

namespace osop {
namespace {

constexpr size_t kMaxListItems = 1 << 20;  // items in one PLY list (a polygon's corners)

// double -> float without undefined behaviour: beyond float's range is infinite (and the
// mesh checks refuse it as not finite).
float narrow(double v) {
  if (v > 3.4028234663852886e38) return INFINITY;
  if (v < -3.4028234663852886e38) return -INFINITY;
  return float(v);
}

enum class Type { I8, U8, I16, U16, I32, U32, F32, F64 };

Type parse_type(const std::string& s, const std::string& file) {
  static const std::unordered_map<std::string, Type> m = {
      {"char", Type::I8},    {"int8", Type::I8},     {"uchar", Type::U8},   {"uint8", Type::U8},
      {"short", Type::I16},  {"int16", Type::I16},   {"ushort", Type::U16}, {"uint16", Type::U16},
      {"int", Type::I32},    {"int32", Type::I32},   {"uint", Type::U32},   {"uint32", Type::U32},
      {"float", Type::F32},  {"float32", Type::F32}, {"double", Type::F64}, {"float64", Type::F64}};
  auto it = m.find(s);
  if (it == m.end()) throw MeshError("PLY '" + file + "': unknown property type '" + s + "'");
  return it->second;
}

size_t type_size(Type t) {
  switch (t) {
    case Type::I8: case Type::U8: return 1;
    case Type::I16: case Type::U16: return 2;
    case Type::I32: case Type::U32: case Type::F32: return 4;
    case Type::F64: return 8;
  }
  return 0;
}

struct Property {
  std::string name;
  Type type = Type::F32;
  bool is_list = false;
  Type count_type = Type::U8;
};

struct Element {
  std::string name;
  size_t count = 0;
  std::vector<Property> props;
};

// Reads values either from ASCII tokens or from little-endian binary data.
class Reader {
 public:
  Reader(std::istream& in, bool binary, const std::string& file) : in_(in), binary_(binary), file_(file) {}
  double read(Type t) {
    if (!binary_) {
      // strtod, not operator>>: it reads "nan" and "inf", which validation then rejects.
      std::string tok;
      if (!(in_ >> tok)) throw MeshError("PLY '" + file_ + "': truncated data");
      char* end = nullptr;
      const double v = std::strtod(tok.c_str(), &end);
      if (end == tok.c_str() || *end != '\0')
        throw MeshError("PLY '" + file_ + "': malformed number '" + tok + "'");
      return v;
    }
    unsigned char b[8];
    const size_t n = type_size(t);
    if (!in_.read(reinterpret_cast<char*>(b), n)) throw MeshError("PLY '" + file_ + "': truncated binary data");
    switch (t) {
      case Type::I8: return static_cast<int8_t>(b[0]);
      case Type::U8: return b[0];
      case Type::I16: { int16_t v; std::memcpy(&v, b, 2); return v; }
      case Type::U16: { uint16_t v; std::memcpy(&v, b, 2); return v; }
      case Type::I32: { int32_t v; std::memcpy(&v, b, 4); return v; }
      case Type::U32: { uint32_t v; std::memcpy(&v, b, 4); return v; }
      case Type::F32: { float v; std::memcpy(&v, b, 4); return v; }
      case Type::F64: { double v; std::memcpy(&v, b, 8); return v; }
    }
    return 0;
  }

 private:
  std::istream& in_;
  bool binary_;
  const std::string& file_;
};

}  // namespace

Mesh read_ply(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw MeshError("cannot open PLY '" + path + "'");
  std::string line;
  std::getline(in, line);
  if (line.rfind("ply", 0) != 0) throw MeshError("'" + path + "' is not a PLY file (no 'ply' magic)");
  bool binary = false, have_format = false;
  std::string texture_file;
  std::vector<Element> elements;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream ls(line);
    std::string kw;
    ls >> kw;
    if (kw == "format") {
      std::string fmt;
      ls >> fmt;
      if (fmt == "ascii") binary = false;
      else if (fmt == "binary_little_endian") binary = true;
      else throw MeshError("PLY '" + path + "': unsupported format '" + fmt + "' (ascii or binary_little_endian)");
      have_format = true;
    } else if (kw == "comment") {
      std::string key, value;
      ls >> key;
      if (key == "TextureFile") {
        std::getline(ls >> std::ws, value);
        texture_file = value;
      }
    } else if (kw == "element") {
      Element e;
      long long count = -1;  // read signed: an unsigned read takes "-8" as 2^64 - 8
      if (!(ls >> e.name >> count) || count < 0) throw MeshError("PLY '" + path + "': malformed element line '" + line + "'");
      e.count = size_t(count);
      elements.push_back(e);
    } else if (kw == "property") {
      if (elements.empty()) throw MeshError("PLY '" + path + "': property before any element");
      Property p;
      std::string t;
      ls >> t;
      if (t == "list") {
        std::string ct, it;
        ls >> ct >> it >> p.name;
        p.is_list = true;
        p.count_type = parse_type(ct, path);
        p.type = parse_type(it, path);
      } else {
        p.type = parse_type(t, path);
        ls >> p.name;
      }
      elements.back().props.push_back(p);
    } else if (kw == "end_header") {
      break;
    }
  }
  if (!have_format || !in) throw MeshError("PLY '" + path + "': incomplete header");
  // Every item takes some bytes of the file (binary: its scalars and list counts; ASCII: a
  // character and a separator per property), so the header's counts are checked against
  // what the file holds before anything is read or allocated.
  {
    const std::streamoff body_start = in.tellg();
    in.seekg(0, std::ios::end);
    const double body_bytes = double(in.tellg() - body_start);
    in.seekg(body_start);
    double needed = 0;
    for (const Element& e : elements) {
      if (e.count > 0 && e.props.empty())
        throw MeshError("PLY '" + path + "': element '" + e.name + "' has " + std::to_string(e.count) + " items but no properties");
      double item = 0;
      for (const Property& p : e.props) item += binary ? double(type_size(p.is_list ? p.count_type : p.type)) : 2.0;
      needed += item * double(e.count);
    }
    if (needed > body_bytes) {
      char msg[160];  // %.0f: `needed` may be far beyond any integer type
      std::snprintf(msg, sizeof msg, "need at least %.0f bytes but the file has %.0f", needed, body_bytes);
      throw MeshError("PLY '" + path + "': the header's element counts " + msg + " after the header (truncated or corrupt)");
    }
  }

  Mesh m;
  std::vector<Eigen::Vector2f> corner_uvs;  // per face corner, from face texcoord lists
  Reader r(in, binary, path);
  for (const Element& e : elements) {
    const bool is_vertex = e.name == "vertex", is_face = e.name == "face";
    bool float_colors = false;  // colours stored as floats are already in [0, 1]
    for (const Property& p : e.props)
      if (p.name == "red" && (p.type == Type::F32 || p.type == Type::F64)) float_colors = true;
    for (size_t i = 0; i < e.count; ++i) {
      Eigen::Vector3f pos(0, 0, 0), nrm(0, 0, 0), col(0, 0, 0);
      Eigen::Vector2f uv(0, 0);
      bool has_n = false, has_c = false, has_uv = false;
      for (const Property& p : e.props) {
        if (p.is_list) {
          // Checked before any cast or allocation: a count is a small non-negative integer
          // (a float beyond size_t is undefined behaviour, and a huge count would allocate
          // gigabytes before the truncated file gave itself away).
          const double cnt_d = r.read(p.count_type);
          if (!(cnt_d >= 0 && cnt_d <= double(kMaxListItems)) || cnt_d != std::floor(cnt_d))
            throw MeshError("PLY '" + path + "': " + e.name + " " + std::to_string(i) + " has a list of " + std::to_string(cnt_d) +
                            " items (at most " + std::to_string(kMaxListItems) + ")");
          const size_t cnt = static_cast<size_t>(cnt_d);
          std::vector<double> items;
          for (size_t k = 0; k < cnt; ++k) items.push_back(r.read(p.type));
          if (is_face && (p.name == "vertex_indices" || p.name == "vertex_index")) {
            if (cnt < 3) throw MeshError("PLY '" + path + "': face " + std::to_string(i) + " has fewer than 3 vertices");
            for (double v : items)
              if (!(v >= 0 && v < 2147483647.0))
                throw MeshError("PLY '" + path + "': face " + std::to_string(i) + " refers to vertex " + std::to_string(v));
            for (size_t k = 1; k + 1 < cnt; ++k)  // fan triangulation of polygons
              m.faces.emplace_back(int(items[0]), int(items[k]), int(items[k + 1]));
          } else if (is_face && p.name == "texcoord") {
            if (cnt != 6) throw MeshError("PLY '" + path + "': face texcoord lists must hold 6 values (triangles)");
            for (int k = 0; k < 3; ++k) corner_uvs.emplace_back(narrow(items[2 * k]), narrow(items[2 * k + 1]));
          }
          continue;
        }
        const double v = r.read(p.type);
        if (!is_vertex) continue;
        const std::string& n = p.name;
        if (n == "x") pos.x() = narrow(v);
        else if (n == "y") pos.y() = narrow(v);
        else if (n == "z") pos.z() = narrow(v);
        else if (n == "nx") nrm.x() = narrow(v), has_n = true;
        else if (n == "ny") nrm.y() = narrow(v), has_n = true;
        else if (n == "nz") nrm.z() = narrow(v), has_n = true;
        else if (n == "red" || n == "diffuse_red") col.x() = narrow(v), has_c = true;
        else if (n == "green" || n == "diffuse_green") col.y() = narrow(v), has_c = true;
        else if (n == "blue" || n == "diffuse_blue") col.z() = narrow(v), has_c = true;
        else if (n == "texture_u" || n == "u" || n == "s") uv.x() = narrow(v), has_uv = true;
        else if (n == "texture_v" || n == "v" || n == "t") uv.y() = narrow(v), has_uv = true;
      }
      if (is_vertex) {
        m.positions.push_back(pos);
        if (has_n) m.normals.push_back(nrm);
        if (has_c) m.colors.push_back(col / (float_colors ? 1.0f : 255.0f));
        if (has_uv) m.uvs.emplace_back(uv.x(), 1.0f - uv.y());  // PLY v grows upwards
      }
    }
  }
  if (!binary) {
    std::string extra;
    // Trailing garbage after the declared elements means the header lied about counts.
    if (in >> extra) throw MeshError("PLY '" + path + "': more data than the header declares");
  }

  if (!corner_uvs.empty()) {
    if (corner_uvs.size() != m.faces.size() * 3)
      throw MeshError("PLY '" + path + "': texcoord lists do not match the triangles");
    // Split vertices so every corner carries its own texture coordinate.
    Mesh s;
    s.faces.reserve(m.faces.size());
    for (size_t f = 0; f < m.faces.size(); ++f) {
      Eigen::Vector3i t;
      for (int c = 0; c < 3; ++c) {
        const int v = m.faces[f][c];
        if (v < 0 || v >= int(m.positions.size()))
          throw MeshError("PLY '" + path + "': face " + std::to_string(f) + " refers to vertex " + std::to_string(v));
        t[c] = int(s.positions.size());
        s.positions.push_back(m.positions[v]);
        if (!m.normals.empty()) s.normals.push_back(m.normals[v]);
        if (!m.colors.empty()) s.colors.push_back(m.colors[v]);
        const Eigen::Vector2f uv = corner_uvs[f * 3 + c];
        s.uvs.emplace_back(uv.x(), 1.0f - uv.y());
      }
      s.faces.push_back(t);
    }
    m.positions = std::move(s.positions);
    m.normals = std::move(s.normals);
    m.colors = std::move(s.colors);
    m.uvs = std::move(s.uvs);
    m.faces = std::move(s.faces);
  }

  if (!texture_file.empty()) {
    const auto tex = std::filesystem::path(path).parent_path() / texture_file;
    if (std::filesystem::exists(tex)) {
      m.texture = read_image8(tex.string(), 3);
    } else if (!m.colors.empty()) {
      std::cerr << "osop: warning: texture '" << tex.string() << "' of '" << path
                << "' is missing; using vertex colours\n";
    } else {
      throw MeshError("PLY '" + path + "': texture '" + tex.string() + "' is missing and the mesh has no vertex colours");
    }
  }
  return m;
}

}  // namespace osop
