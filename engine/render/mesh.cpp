#include "render/mesh.hpp"

#include "io/text_file.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>

namespace osop {

double unit_to_mm(LengthUnit u) {
  switch (u) {
    case LengthUnit::Millimetre: return 1.0;
    case LengthUnit::Centimetre: return 10.0;
    case LengthUnit::Metre: return 1000.0;
  }
  return 1.0;
}

const char* unit_name(LengthUnit u) {
  return u == LengthUnit::Metre ? "m" : u == LengthUnit::Centimetre ? "cm" : "mm";
}

LengthUnit parse_length_unit(const std::string& s) {
  if (s == "mm") return LengthUnit::Millimetre;
  if (s == "cm") return LengthUnit::Centimetre;
  if (s == "m") return LengthUnit::Metre;
  throw MeshError("unknown length unit '" + s + "' (use mm, cm or m)");
}

double mesh_diameter(const std::vector<Eigen::Vector3f>& p) {
  // Exact, as the BOP toolkit computes it (largest distance between two vertices). Only
  // points that are extreme along some direction can realise it, but the brute force over
  // all pairs is fast enough for model-sized meshes and obviously right.
  double best = 0;
  const size_t n = p.size();
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d a = p[i].cast<double>();
    double local = 0;
    for (size_t j = i + 1; j < n; ++j) local = std::max(local, (p[j].cast<double>() - a).squaredNorm());
    best = std::max(best, local);
  }
  return std::sqrt(best);
}

void finalize_mesh(Mesh& m) {
  const std::string& f = m.source;
  if (m.positions.empty()) throw MeshError("mesh '" + f + "' has no vertices");
  if (m.faces.empty()) throw MeshError("mesh '" + f + "' has no triangles");
  for (size_t i = 0; i < m.positions.size(); ++i)
    if (!m.positions[i].allFinite())
      throw MeshError("mesh '" + f + "': vertex " + std::to_string(i) + " is not finite (NaN or inf)");
  const int n = static_cast<int>(m.positions.size());
  for (size_t i = 0; i < m.faces.size(); ++i)
    for (int c = 0; c < 3; ++c)
      if (m.faces[i][c] < 0 || m.faces[i][c] >= n)
        throw MeshError("mesh '" + f + "': face " + std::to_string(i) + " refers to vertex " +
                        std::to_string(m.faces[i][c]) + " of " + std::to_string(n));
  auto check_size = [&](size_t sz, const char* what) {
    if (sz != 0 && sz != m.positions.size())
      throw MeshError("mesh '" + f + "': " + std::to_string(sz) + " " + what + " for " +
                      std::to_string(n) + " vertices");
  };
  check_size(m.normals.size(), "normals");
  check_size(m.uvs.size(), "texture coordinates");
  check_size(m.colors.size(), "colours");

  // Normals: area-weighted vertex normals where the file has none (or has zero ones).
  bool need = m.normals.empty();
  for (const auto& v : m.normals) need = need || !v.allFinite() || v.squaredNorm() < 1e-12f;
  if (need) {
    m.normals.assign(m.positions.size(), Eigen::Vector3f::Zero());
    for (const auto& t : m.faces) {
      const Eigen::Vector3f fn =
          (m.positions[t[1]] - m.positions[t[0]]).cross(m.positions[t[2]] - m.positions[t[0]]);
      for (int c = 0; c < 3; ++c) m.normals[t[c]] += fn;
    }
  }
  for (auto& v : m.normals) {
    const float l = v.norm();
    v = l > 0 ? Eigen::Vector3f(v / l) : Eigen::Vector3f(0, 0, 1);
  }

  m.bbox_min = m.bbox_max = m.positions[0];
  for (const auto& p : m.positions) {
    m.bbox_min = m.bbox_min.cwiseMin(p);
    m.bbox_max = m.bbox_max.cwiseMax(p);
  }
  m.diameter = mesh_diameter(m.positions);
  if (!(m.diameter > 0)) throw MeshError("mesh '" + f + "' is degenerate (all vertices coincide)");
}

void write_ply(const std::string& path, const Mesh& m) {
  try {
    check_output_target(path);
  } catch (const std::runtime_error& e) {
    throw MeshError(e.what());
  }
  const std::string tmp = unique_temp_path(path);
  {
    std::FILE* f = std::fopen(tmp.c_str(), "wb");
    if (!f) throw MeshError("cannot write '" + tmp + "'");
    const bool colors = m.colors.size() == m.positions.size();
    std::fprintf(f, "ply\nformat binary_little_endian 1.0\nelement vertex %zu\n", m.positions.size());
    std::fprintf(f, "property float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\n");
    if (colors) std::fprintf(f, "property uchar red\nproperty uchar green\nproperty uchar blue\n");
    std::fprintf(f, "element face %zu\nproperty list uchar int vertex_indices\nend_header\n", m.faces.size());
    for (size_t i = 0; i < m.positions.size(); ++i) {
      const Eigen::Vector3f n = i < m.normals.size() ? m.normals[i] : Eigen::Vector3f(0, 0, 1);
      const float v[6] = {m.positions[i].x(), m.positions[i].y(), m.positions[i].z(), n.x(), n.y(), n.z()};
      std::fwrite(v, sizeof v, 1, f);
      if (colors)
        for (int c = 0; c < 3; ++c) {
          const uint8_t b = uint8_t(std::clamp(m.colors[i][c], 0.0f, 1.0f) * 255.0f + 0.5f);
          std::fwrite(&b, 1, 1, f);
        }
    }
    for (const auto& t : m.faces) {
      const uint8_t three = 3;
      std::fwrite(&three, 1, 1, f);
      const int32_t idx[3] = {t[0], t[1], t[2]};
      std::fwrite(idx, sizeof idx, 1, f);
    }
    const bool ok = std::ferror(f) == 0;
    std::fclose(f);
    if (!ok) {
      std::remove(tmp.c_str());
      throw MeshError("writing '" + path + "' failed (disk full?)");
    }
  }
  std::filesystem::rename(tmp, path);
}

std::vector<std::string> list_meshes(const std::string& dir) {
  namespace fs = std::filesystem;
  if (!fs::is_directory(dir)) throw std::runtime_error("model folder '" + dir + "' does not exist");
  std::vector<std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    std::string ext = e.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
    if (e.is_regular_file() && (ext == ".ply" || ext == ".obj" || ext == ".gltf" || ext == ".glb")) files.push_back(e.path().string());
  }
  std::sort(files.begin(), files.end());
  return files;
}

Mesh load_mesh(const std::string& path, const MeshOptions& options) {
  if (!std::filesystem::exists(path)) throw MeshError("model file '" + path + "' does not exist");
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  Mesh m;
  if (ext == ".ply")
    m = read_ply(path);
  else if (ext == ".obj")
    m = read_obj(path);
  else if (ext == ".gltf" || ext == ".glb")
    m = read_gltf(path);
  else
    throw MeshError("model '" + path + "': unknown format '" + ext + "' (use .ply, .obj, .gltf or .glb)");
  m.source = path;
  const float s = static_cast<float>(unit_to_mm(options.unit));
  if (s != 1.0f)
    for (auto& p : m.positions) p *= s;
  finalize_mesh(m);
  // Objects a camera sees whole are millimetres to metres across. A model in metres read
  // as millimetres (YCB, glTF) is a speck no template shows: say what to pass.
  if (m.diameter < 5.0f || m.diameter > 20000.0f)
    std::fprintf(stderr, "osop: warning: model '%s' is %g mm across in the given units (%s): %s\n", path.c_str(), m.diameter,
                 unit_name(options.unit),
                 m.diameter < 5.0f ? "if its file is in metres or centimetres, pass --units m or --units cm"
                                   : "if its file is in millimetres, pass --units mm");
  return m;
}

}  // namespace osop
