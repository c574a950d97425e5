#version 450
// Pass 1 of the compute rasterizer: every invocation rasterizes one triangle of one
// instance into one view. A covered pixel (centre inside the projected triangle, edges
// inclusive) gets atomicMin(depth_bits << 32 | instance << 24 | face + 1): an exact depth
// test where ties go to the lower id. Depth is camera z in mm, from intersecting the pixel
// ray with the triangle's plane, so it is exact for the pixel centre. Triangles crossing
// the near plane are clipped to it (up to two sub-triangles); triangles behind it vanish.
// Bindings: 0 vertices, 1 faces, 2 poses (texel buffers, see raster_common.glsl),
//           3 keys uint64[views * height * width] (cleared to all ones).
// Grid: x = face_count, y = views, z = screen tiles (pc.tile px a side, pc.tiles_x a row):
// each invocation covers its triangle's pixels inside one tile. lavapipe stops any loop
// after 65,535 iterations per invocation (gallivm's loop limiter), so one invocation must
// never visit more pixels than that: a triangle filling a 640 x 480 view has 150,000.
#extension GL_GOOGLE_include_directive : require
#extension GL_ARB_gpu_shader_int64 : require
#extension GL_EXT_shader_atomic_int64 : require
layout(local_size_x_id = 0) in;
layout(binding = 0) uniform samplerBuffer vertices;
layout(binding = 1) uniform usamplerBuffer faces;
layout(binding = 2) uniform samplerBuffer poses;
layout(binding = 3) buffer Keys { uint64_t keys[]; };
#include "raster_params.h"
#include "raster_common.glsl"

void raster(vec2 a, vec2 b, vec2 c, vec3 n, float nd0, PosedPose pose, uint view, uint64_t id) {
  const float area = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
  if (abs(area) < 1e-12) return;
  const float s = area > 0.0 ? 1.0 : -1.0;  // either winding
  const uint tile = gl_GlobalInvocationID.z;
  const int tx = int(tile % pc.tiles_x) * int(pc.tile), ty = int(tile / pc.tiles_x) * int(pc.tile);
  const int x0 = max(int(ceil(min(a.x, min(b.x, c.x)))), tx);
  const int x1 = min(int(floor(max(a.x, max(b.x, c.x)))), min(int(pc.width), tx + int(pc.tile)) - 1);
  const int y0 = max(int(ceil(min(a.y, min(b.y, c.y)))), ty);
  const int y1 = min(int(floor(max(a.y, max(b.y, c.y)))), min(int(pc.height), ty + int(pc.tile)) - 1);
  const uint base = view * pc.width * pc.height;
  for (int y = y0; y <= y1; ++y) {
    for (int x = x0; x <= x1; ++x) {
      const vec2 p = vec2(x, y);
      const float e0 = s * ((b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x));
      const float e1 = s * ((c.x - b.x) * (p.y - b.y) - (c.y - b.y) * (p.x - b.x));
      const float e2 = s * ((a.x - c.x) * (p.y - c.y) - (a.y - c.y) * (p.x - c.x));
      if (e0 < 0.0 || e1 < 0.0 || e2 < 0.0) continue;
      const float nd = dot(n, pixel_ray(pose.K, p.x, p.y));
      if (abs(nd) < 1e-20) continue;
      const float z = nd0 / nd;  // ray-plane intersection: camera z of the pixel centre
      if (!(z >= pc.near_mm)) continue;
      atomicMin(keys[base + uint(y) * pc.width + uint(x)], (uint64_t(floatBitsToUint(z)) << 32) | id);
    }
  }
}

vec2 project(vec4 K, vec3 v) { return vec2(K.x * v.x / v.z + K.z, K.y * v.y / v.z + K.w); }

void main() {
  const uint f = gl_GlobalInvocationID.x, view = gl_GlobalInvocationID.y;
  if (f >= pc.face_count || view >= pc.views) return;
  const uvec4 tri = texelFetch(faces, int(pc.face_offset + f));
  const PosedPose pose = fetch_pose(poses, view, pc.instances, pc.instance);
  const vec3 v0 = to_camera(pose, texelFetch(vertices, int(tri.x * 3u)).xyz);
  const vec3 v1 = to_camera(pose, texelFetch(vertices, int(tri.y * 3u)).xyz);
  const vec3 v2 = to_camera(pose, texelFetch(vertices, int(tri.z * 3u)).xyz);
  const vec3 n = cross(v1 - v0, v2 - v0);
  if (pc.cull_backfaces != 0u && dot(n, v0) >= 0.0) return;
  const float nd0 = dot(n, v0);
  const uint64_t id = uint64_t((pc.instance << 24) | (f + 1u));
  const float zn = pc.near_mm;
  const bool in0 = v0.z >= zn, in1 = v1.z >= zn, in2 = v2.z >= zn;
  if (in0 && in1 && in2) {
    raster(project(pose.K, v0), project(pose.K, v1), project(pose.K, v2), n, nd0, pose, view, id);
    return;
  }
  if (!in0 && !in1 && !in2) return;
  // Clip the polygon v0 v1 v2 against z >= near (Sutherland-Hodgman): at most 4 vertices.
  vec3 src[3] = vec3[3](v0, v1, v2);
  vec3 poly[4];
  int n_out = 0;
  for (int i = 0; i < 3; ++i) {
    const vec3 a = src[i], b = src[(i + 1) % 3];
    const bool ia = a.z >= zn, ib = b.z >= zn;
    if (ia) poly[n_out++] = a;
    if (ia != ib) poly[n_out++] = mix(a, b, (zn - a.z) / (b.z - a.z));
  }
  for (int k = 1; k + 1 < n_out; ++k)
    raster(project(pose.K, poly[0]), project(pose.K, poly[k]), project(pose.K, poly[k + 1]), n, nd0, pose, view, id);
}
