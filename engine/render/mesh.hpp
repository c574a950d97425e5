// One triangle mesh type for every model format osop reads. Positions are in millimetres
// (the unit of BOP models); formats in other units are converted by an explicit option,
// never by guessing.
//   .ply  BOP PLY, ASCII or binary little-endian: vertex colours, or `comment TextureFile`
//         with per-vertex texture_u/texture_v (or per-face texcoord lists)
//   .obj  Wavefront OBJ with an MTL map_Kd texture (YCB models are in metres)
//   .gltf/.glb  glTF 2.0 through tinygltf: base-colour texture and factor, node transforms
// Malformed files, out-of-range indices, NaN vertices, empty meshes and missing textures
// raise MeshError naming the file; a missing texture falls back to vertex colours (with a
// warning) when the mesh has them.
#pragma once

#include <Eigen/Core>
#include <stdexcept>
#include <string>
#include <vector>

#include "io/image.hpp"

namespace osop {

class MeshError : public std::runtime_error {
 public:
  explicit MeshError(const std::string& what) : std::runtime_error(what) {}
};

enum class LengthUnit { Millimetre, Centimetre, Metre };
double unit_to_mm(LengthUnit u);
const char* unit_name(LengthUnit u);  // "mm", "cm", "m"
LengthUnit parse_length_unit(const std::string& s);  // "mm", "cm", "m"

struct Mesh {
  std::vector<Eigen::Vector3f> positions;  // mm, model frame
  std::vector<Eigen::Vector3f> normals;    // unit length, one per vertex (computed if absent)
  std::vector<Eigen::Vector2f> uvs;        // per vertex, or empty; v = 0 at the image top
  std::vector<Eigen::Vector3f> colors;     // per vertex in [0, 1], or empty
  std::vector<Eigen::Vector3i> faces;
  Image8 texture;                          // base-colour texture (RGB), or empty
  Eigen::Vector3f color_factor{1, 1, 1};   // glTF baseColorFactor (rgb)
  Eigen::Vector3f bbox_min{0, 0, 0}, bbox_max{0, 0, 0};
  double diameter = 0;                     // largest distance between two vertices (BOP)
  std::string source;

  bool textured() const { return !texture.empty() && uvs.size() == positions.size(); }
  Eigen::Vector3f bbox_size() const { return bbox_max - bbox_min; }
};

struct MeshOptions {
  LengthUnit unit = LengthUnit::Millimetre;  // the unit the file's coordinates are in
};

// Loads by extension; validates (finite positions, indices in range, non-empty), computes
// normals if absent, the bounding box and the diameter.
Mesh load_mesh(const std::string& path, const MeshOptions& options = {});

// The model files load_mesh reads (.ply .obj .gltf .glb, any case) under `dir`, recursively,
// sorted; throws std::runtime_error naming the folder if it does not exist.
std::vector<std::string> list_meshes(const std::string& dir);

// Validation and derived quantities, shared by the format readers (and tests).
void finalize_mesh(Mesh& m);
double mesh_diameter(const std::vector<Eigen::Vector3f>& points);

// Writes positions (mm), normals and vertex colours as a binary little-endian PLY in BOP's
// layout (atomically: temporary file, then rename).
void write_ply(const std::string& path, const Mesh& mesh);
// Writes an OBJ (mm) with its MTL and, when textured, the texture as PNG beside it (same stem).
void write_obj(const std::string& path, const Mesh& mesh);

// Format readers (positions in file units; load_mesh scales them).
Mesh read_ply(const std::string& path);
Mesh read_obj(const std::string& path);
Mesh read_gltf(const std::string& path);

}  // namespace osop
