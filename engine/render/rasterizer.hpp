// The compute-shader rasterizer (no graphics pipeline): many views per dispatch, several
// objects per view. Pass 1 (shaders/raster/raster_depth.comp) rasterizes every triangle of
// every instance into every view with an exact 64-bit atomicMin depth test; pass 2
// (raster_resolve.comp) shades each pixel from the winning triangle: RGB (texture or vertex
// colour, Lambertian + ambient, optional specular), depth in mm, model-frame coordinates,
// camera-frame normals and the instance id.
//
//   Rasterizer r(ctx, sched);
//   int m = r.add_mesh(mesh);
//   RenderBatch b{640, 480, {view0_K, ...}, {{m, {pose_in_view0, ...}}}};
//   RenderOutput out = r.render(b);
#pragma once

#include <cstdint>
#include <vector>

#include "geometry/camera.hpp"
#include "render/mesh.hpp"
#include "vk/buffer.hpp"
#include "vk/fwd.hpp"

namespace osop {

struct Light {
  Eigen::Vector3d direction{0, 0, -1};  // towards the light, camera frame (default: from the camera)
  double ambient = 0.35, diffuse = 0.65, specular = 0.0, shininess = 32.0;
};

struct RenderInstance {
  int mesh = 0;
  std::vector<Pose> poses;  // one per view
};

struct RenderBatch {
  int width = 0, height = 0;
  std::vector<Intrinsics> cameras;       // one per view
  std::vector<RenderInstance> instances; // each drawn in every view
  Light light;
  double near_mm = 10.0;
  bool cull_backfaces = false;  // closed meshes only: halves the work
};

// Per view, row-major height x width images, views stacked.
struct RenderOutput {
  int width = 0, height = 0, views = 0;
  std::vector<uint8_t> rgba;      // 4 per pixel; alpha 255 on an object
  std::vector<float> depth;       // mm, 0 = background
  std::vector<float> xyz;         // 4 per pixel: model-frame coordinates, w = 1 on an object
  std::vector<float> nocs;        // 3 per pixel: xyz in the unit cube of the mesh's bounding box
  std::vector<float> normal;      // 4 per pixel: camera-frame unit normal
  std::vector<uint32_t> instance; // 0 = background, k + 1 = instance k
  size_t index(int view, int x, int y) const { return (size_t(view) * height + y) * width + x; }
};

class Rasterizer {
 public:
  Rasterizer(vk::Context& ctx, vk::Scheduler& sched);
  // Adds a mesh (uploaded on the next render); returns its index.
  int add_mesh(const Mesh& mesh);
  int mesh_count() const { return static_cast<int>(meshes_.size()); }
  RenderOutput render(const RenderBatch& batch);

 private:
  struct MeshRange {
    uint32_t face_offset, face_count, texture_offset, texture_width, texture_height, flags;
    Eigen::Vector3f color_factor, bbox_min, bbox_size;
  };
  void upload_meshes();
  void check(const RenderBatch& b) const;

  vk::Context& ctx_;
  vk::Scheduler& sched_;
  std::vector<float> vertex_data_;     // 12 floats a vertex
  std::vector<uint32_t> face_data_;    // 4 a face
  std::vector<uint8_t> texture_data_;  // RGBA8
  std::vector<MeshRange> meshes_;
  bool dirty_ = false;
  vk::Buffer vertices_, faces_, textures_;
};

}  // namespace osop
