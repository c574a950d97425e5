#include "render/rasterizer.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "shaders/raster/raster_params.h"
#include "vk/context.hpp"
#include "vk/error.hpp"
#include "vk/kernel.hpp"
#include "vk/recorder.hpp"
#include "vk/scheduler.hpp"
#include "vk/shader_table.hpp"

namespace osop {
namespace {

constexpr VkFormat kF4 = VK_FORMAT_R32G32B32A32_SFLOAT;
constexpr VkFormat kU4 = VK_FORMAT_R32G32B32A32_UINT;
constexpr uint32_t kWorkgroup = 64;

vk::Buffer make_buffer(vk::Context& ctx, vk::Scheduler& s, const void* data, size_t bytes, const char* name) {
  vk::Buffer b(ctx, std::max<size_t>(bytes, 16), vk::MemoryUsage::Device, name);
  if (bytes) s.upload(b, data, bytes);
  return b;
}

}  // namespace

Rasterizer::Rasterizer(vk::Context& ctx, vk::Scheduler& sched) : ctx_(ctx), sched_(sched) {
  if (!ctx.caps().buffer_int64_atomics)
    throw vk::Error("the rasterizer needs 64-bit buffer atomics (shaderBufferInt64Atomics), which '" +
                    ctx.caps().device_name + "' lacks");
}

int Rasterizer::add_mesh(const Mesh& m) {
  const uint32_t vbase = static_cast<uint32_t>(vertex_data_.size() / 12);
  if (m.faces.size() >= (1u << 24)) throw vk::Error("mesh '" + m.source + "' has too many triangles (max 16.7M)");
  for (size_t i = 0; i < m.positions.size(); ++i) {
    const Eigen::Vector3f& p = m.positions[i];
    const Eigen::Vector3f n = m.normals.empty() ? Eigen::Vector3f(0, 0, 1) : m.normals[i];
    const Eigen::Vector2f uv = m.uvs.empty() ? Eigen::Vector2f(0, 0) : m.uvs[i];
    const Eigen::Vector3f c = m.colors.empty() ? Eigen::Vector3f(1, 1, 1) : m.colors[i];
    const float v[12] = {p.x(), p.y(), p.z(), uv.x(), n.x(), n.y(), n.z(), uv.y(), c.x(), c.y(), c.z(), 1.0f};
    vertex_data_.insert(vertex_data_.end(), v, v + 12);
  }
  MeshRange r{};
  r.face_offset = static_cast<uint32_t>(face_data_.size() / 4);
  r.face_count = static_cast<uint32_t>(m.faces.size());
  for (const auto& f : m.faces) {
    const uint32_t t[4] = {vbase + uint32_t(f[0]), vbase + uint32_t(f[1]), vbase + uint32_t(f[2]), 0};
    face_data_.insert(face_data_.end(), t, t + 4);
  }
  r.flags = (m.textured() ? 1u : 0u) | (!m.colors.empty() ? 2u : 0u);
  if (m.textured()) {
    if (m.texture.width >= 65536 || m.texture.height >= 65536)
      throw vk::Error("texture of '" + m.source + "' is larger than 65535 pixels on a side");
    r.texture_offset = static_cast<uint32_t>(texture_data_.size() / 4);
    r.texture_width = m.texture.width;
    r.texture_height = m.texture.height;
    const int ch = m.texture.channels;
    for (int i = 0; i < m.texture.width * m.texture.height; ++i)
      for (int c = 0; c < 4; ++c)
        texture_data_.push_back(c < 3 ? m.texture.pixels[size_t(i) * ch + std::min(c, ch - 1)] : 255);
  }
  r.color_factor = m.color_factor;
  r.bbox_min = m.bbox_min;
  r.bbox_size = m.bbox_size().cwiseMax(Eigen::Vector3f::Constant(1e-6f));
  meshes_.push_back(r);
  dirty_ = true;
  return static_cast<int>(meshes_.size()) - 1;
}

void Rasterizer::upload_meshes() {
  if (!dirty_) return;
  vertices_ = make_buffer(ctx_, sched_, vertex_data_.data(), vertex_data_.size() * 4, "raster vertices");
  faces_ = make_buffer(ctx_, sched_, face_data_.data(), face_data_.size() * 4, "raster faces");
  textures_ = make_buffer(ctx_, sched_, texture_data_.data(), texture_data_.size(), "raster textures");
  dirty_ = false;
}

void Rasterizer::check(const RenderBatch& b) const {
  if (b.width <= 0 || b.height <= 0 || b.width > 16384 || b.height > 16384)
    throw vk::Error("render: image size " + std::to_string(b.width) + "x" + std::to_string(b.height) + " is invalid");
  if (b.cameras.empty()) throw vk::Error("render: no views");
  if (b.instances.empty() || b.instances.size() > 255)
    throw vk::Error("render: " + std::to_string(b.instances.size()) + " instances (1 to 255 allowed)");
  for (size_t v = 0; v < b.cameras.size(); ++v) {
    const Intrinsics& k = b.cameras[v];
    if (!(k.fx > 0 && k.fy > 0 && std::isfinite(k.cx) && std::isfinite(k.cy)))
      throw vk::Error("render: view " + std::to_string(v) + " has invalid intrinsics (fx, fy must be positive)");
  }
  for (size_t i = 0; i < b.instances.size(); ++i) {
    const RenderInstance& in = b.instances[i];
    if (in.mesh < 0 || in.mesh >= mesh_count())
      throw vk::Error("render: instance " + std::to_string(i) + " uses mesh " + std::to_string(in.mesh) + " of " +
                      std::to_string(mesh_count()));
    if (in.poses.size() != b.cameras.size())
      throw vk::Error("render: instance " + std::to_string(i) + " has " + std::to_string(in.poses.size()) +
                      " poses for " + std::to_string(b.cameras.size()) + " views");
    for (const Pose& p : in.poses)
      if (!p.R.allFinite() || !p.t.allFinite()) throw vk::Error("render: instance " + std::to_string(i) + " has a non-finite pose");
  }
  if (!(b.near_mm > 0)) throw vk::Error("render: the near plane must be positive");
}

RenderOutput Rasterizer::render(const RenderBatch& b) {
  check(b);
  upload_meshes();
  const uint32_t W = b.width, H = b.height, V = static_cast<uint32_t>(b.cameras.size());
  const uint32_t I = static_cast<uint32_t>(b.instances.size());
  const uint64_t pixels = uint64_t(W) * H;
  RenderOutput out;
  out.width = b.width;
  out.height = b.height;
  out.views = static_cast<int>(V);
  out.rgba.resize(pixels * V * 4);
  out.depth.resize(pixels * V);
  out.xyz.resize(pixels * V * 4);
  out.normal.resize(pixels * V * 4);
  out.instance.resize(pixels * V);

  // Instance tables (per render; small).
  std::vector<uint32_t> table;
  std::vector<float> colors;
  for (const auto& in : b.instances) {
    const MeshRange& r = meshes_[in.mesh];
    const uint32_t t[4] = {r.face_offset, r.texture_offset, r.texture_width, r.texture_height | (r.flags << 16)};
    table.insert(table.end(), t, t + 4);
    const float c[4] = {r.color_factor.x(), r.color_factor.y(), r.color_factor.z(), 1.0f};
    colors.insert(colors.end(), c, c + 4);
  }
  vk::Buffer table_buf = make_buffer(ctx_, sched_, table.data(), table.size() * 4, "raster instances");
  vk::Buffer color_buf = make_buffer(ctx_, sched_, colors.data(), colors.size() * 4, "raster colours");

  // Views per chunk: every per-pixel output (16 bytes at most) must fit one binding.
  const auto& caps = ctx_.caps();
  const uint64_t range = std::min<uint64_t>(caps.bindable_range(), caps.max_texel_buffer_elements * 4);
  const uint32_t per_chunk = static_cast<uint32_t>(std::min<uint64_t>(
      {std::max<uint64_t>(1, range / (pixels * 16)), caps.max_workgroup_count[1], V}));
  if (pixels * 16 > range) throw vk::Error("render: one " + std::to_string(W) + "x" + std::to_string(H) + " view exceeds a binding");

  vk::Kernel& depth_k = ctx_.kernels().get(vk::shaders::raster_depth, {{vk::shaders::RasterDepth::local_size_x, kWorkgroup}});
  vk::Kernel& resolve_k = ctx_.kernels().get(vk::shaders::raster_resolve, {{vk::shaders::RasterResolve::local_size_x, kWorkgroup}});
  vk::Buffer keys(ctx_, pixels * per_chunk * 8, vk::MemoryUsage::Device, "raster keys");
  vk::Buffer rgb(ctx_, pixels * per_chunk * 4, vk::MemoryUsage::Device, "raster rgb");
  vk::Buffer depth(ctx_, pixels * per_chunk * 4, vk::MemoryUsage::Device, "raster depth");
  vk::Buffer xyz(ctx_, pixels * per_chunk * 16, vk::MemoryUsage::Device, "raster xyz");
  vk::Buffer normal(ctx_, pixels * per_chunk * 16, vk::MemoryUsage::Device, "raster normal");
  vk::Buffer inst(ctx_, pixels * per_chunk * 4, vk::MemoryUsage::Device, "raster instance");

  shader::RasterParams p{};
  p.width = W;
  p.height = H;
  p.instances = I;
  p.near_mm = static_cast<float>(b.near_mm);
  const Eigen::Vector3d l = b.light.direction.normalized();
  p.light_x = float(l.x()), p.light_y = float(l.y()), p.light_z = float(l.z());
  p.ambient = float(b.light.ambient), p.diffuse = float(b.light.diffuse);
  p.specular = float(b.light.specular), p.shininess = float(b.light.shininess);
  p.cull_backfaces = b.cull_backfaces ? 1 : 0;
  // Screen tiles of raster_depth: at most 240 x 240 = 57,600 pixels per invocation, under
  // lavapipe's 65,535 loop iterations (raster_depth.comp).
  p.tile = 240;
  p.tiles_x = (W + p.tile - 1) / p.tile;
  const uint32_t tiles = p.tiles_x * ((H + p.tile - 1) / p.tile);

  for (uint32_t v0 = 0; v0 < V; v0 += per_chunk) {
    const uint32_t nv = std::min(per_chunk, V - v0);
    std::vector<float> poses(size_t(nv) * I * 16);
    for (uint32_t v = 0; v < nv; ++v)
      for (uint32_t i = 0; i < I; ++i) {
        const Pose& ps = b.instances[i].poses[v0 + v];
        const Intrinsics& k = b.cameras[v0 + v];
        float* d = &poses[(size_t(v) * I + i) * 16];
        for (int r = 0; r < 3; ++r) {
          for (int c = 0; c < 3; ++c) d[r * 4 + c] = float(ps.R(r, c));
          d[r * 4 + 3] = float(ps.t[r]);
        }
        d[12] = float(k.fx), d[13] = float(k.fy), d[14] = float(k.cx), d[15] = float(k.cy);
      }
    vk::Buffer pose_buf = make_buffer(ctx_, sched_, poses.data(), poses.size() * 4, "raster poses");
    p.views = nv;
    const uint64_t n = pixels * nv;
    vk::Recorder rec = sched_.record();
    rec.fill(keys.span(0, n * 8), 0xffffffffu);
    for (uint32_t i = 0; i < I; ++i) {
      const MeshRange& r = meshes_[b.instances[i].mesh];
      p.instance = i;
      p.face_offset = r.face_offset;
      p.face_count = r.face_count;
      rec.dispatch(depth_k, {vertices_.span().as_texels(kF4), faces_.span().as_texels(kU4),
                             pose_buf.span().as_texels(kF4), keys.span(0, n * 8)},
                   p, {r.face_count, nv, tiles}, "raster_depth");
    }
    rec.dispatch(resolve_k,
                 {vertices_.span().as_texels(kF4), faces_.span().as_texels(kU4), pose_buf.span().as_texels(kF4),
                  table_buf.span().as_texels(kU4), color_buf.span().as_texels(kF4),
                  textures_.span().as_texels(VK_FORMAT_R8G8B8A8_UNORM), keys.span(0, n * 8),
                  rgb.span(0, n * 4).as_texels(VK_FORMAT_R8G8B8A8_UNORM), depth.span(0, n * 4).as_texels(VK_FORMAT_R32_SFLOAT),
                  xyz.span(0, n * 16).as_texels(kF4), normal.span(0, n * 16).as_texels(kF4),
                  inst.span(0, n * 4).as_texels(VK_FORMAT_R32_UINT)},
                 p, {uint32_t(pixels), nv, 1}, "raster_resolve");
    sched_.run(rec);
    sched_.download(rgb, out.rgba.data() + pixels * v0 * 4, n * 4);
    sched_.download(depth, out.depth.data() + pixels * v0, n * 4);
    sched_.download(xyz, out.xyz.data() + pixels * v0 * 4, n * 16);
    sched_.download(normal, out.normal.data() + pixels * v0 * 4, n * 16);
    sched_.download(inst, out.instance.data() + pixels * v0, n * 4);
  }
  // NOCS from the object coordinates: each instance's own bounding box.
  out.nocs.assign(pixels * V * 3, 0.0f);
  for (size_t i = 0; i < pixels * V; ++i) {
    if (!out.instance[i]) continue;
    const MeshRange& r = meshes_[b.instances[out.instance[i] - 1].mesh];
    for (int c = 0; c < 3; ++c) out.nocs[i * 3 + c] = (out.xyz[i * 4 + c] - r.bbox_min[c]) / r.bbox_size[c];
  }
  return out;
}

}  // namespace osop
