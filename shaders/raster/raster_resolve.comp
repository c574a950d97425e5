#version 450
// Pass 2 of the compute rasterizer: every invocation shades one pixel of one view from the
// winning key of pass 1. The pixel ray is intersected with the winning triangle in camera
// space (Moller-Trumbore), which gives perspective-correct barycentrics directly; they
// interpolate model-frame coordinates, normals, texture coordinates and vertex colours.
// Colour = albedo * (ambient + diffuse * max(0, n.l)) + specular * max(0, n.h)^shininess,
// albedo = texture (bilinear, wrapping) or vertex colour or 0.7 grey, times colour factor.
// Bindings: 0 vertices, 1 faces, 2 poses, 3 instance table RGBA32UI
//   [face_offset, texture_offset, texture_width, texture_height | flags << 16]
//   (flags: 1 textured, 2 vertex colours), 4 instance colour factors RGBA32F,
//   5 textures RGBA8 (all meshes', concatenated), 6 keys uint64 (pass 1),
//   outputs (storage texel buffers, views * height * width texels): 7 rgb RGBA8 (alpha 1 on
//   the object), 8 depth R32F (mm, 0 = background), 9 xyz RGBA32F (model frame, w = 1 on
//   the object), 10 normal RGBA32F (camera frame, facing the camera), 11 instance R32UI
//   (0 = background, k + 1 = instance k).
// Grid: x = width * height, y = views.
#extension GL_GOOGLE_include_directive : require
#extension GL_ARB_gpu_shader_int64 : require
layout(local_size_x_id = 0) in;
layout(binding = 0) uniform samplerBuffer vertices;
layout(binding = 1) uniform usamplerBuffer faces;
layout(binding = 2) uniform samplerBuffer poses;
layout(binding = 3) uniform usamplerBuffer instance_table;
layout(binding = 4) uniform samplerBuffer instance_color;
layout(binding = 5) uniform samplerBuffer textures;
layout(binding = 6) readonly buffer Keys { uint64_t keys[]; };
layout(binding = 7, rgba8) uniform writeonly imageBuffer out_rgb;
layout(binding = 8, r32f) uniform writeonly imageBuffer out_depth;
layout(binding = 9, rgba32f) uniform writeonly imageBuffer out_xyz;
layout(binding = 10, rgba32f) uniform writeonly imageBuffer out_normal;
layout(binding = 11, r32ui) uniform writeonly uimageBuffer out_instance;
#include "raster_params.h"
#include "raster_common.glsl"

vec3 texel(uint offset, uint w, uint h, int x, int y) {
  x = ((x % int(w)) + int(w)) % int(w);  // repeat wrapping
  y = ((y % int(h)) + int(h)) % int(h);
  return texelFetch(textures, int(offset) + y * int(w) + x).rgb;
}

vec3 sample_bilinear(uint offset, uint w, uint h, vec2 uv) {
  const vec2 p = uv * vec2(w, h) - 0.5;
  const vec2 f = fract(p);
  const ivec2 i = ivec2(floor(p));
  return mix(mix(texel(offset, w, h, i.x, i.y), texel(offset, w, h, i.x + 1, i.y), f.x),
             mix(texel(offset, w, h, i.x, i.y + 1), texel(offset, w, h, i.x + 1, i.y + 1), f.x), f.y);
}

void main() {
  const uint pix = gl_GlobalInvocationID.x, view = gl_GlobalInvocationID.y;
  if (pix >= pc.width * pc.height || view >= pc.views) return;
  const int o = int(view * pc.width * pc.height + pix);
  const uint64_t key = keys[o];
  if (key == ~uint64_t(0)) {
    imageStore(out_rgb, o, vec4(0.0));
    imageStore(out_depth, o, vec4(0.0));
    imageStore(out_xyz, o, vec4(0.0));
    imageStore(out_normal, o, vec4(0.0));
    imageStore(out_instance, o, uvec4(0u));
    return;
  }
  const uint low = uint(key & 0xffffffffu);
  const uint inst = low >> 24, f = (low & 0xffffffu) - 1u;
  const uvec4 table = texelFetch(instance_table, int(inst));
  const uvec4 tri = texelFetch(faces, int(table.x + f));
  const PosedPose pose = fetch_pose(poses, view, pc.instances, inst);
  vec4 a[3][3];
  for (int c = 0; c < 3; ++c)
    for (int k = 0; k < 3; ++k) a[c][k] = texelFetch(vertices, int(tri[c] * 3u) + k);
  const vec3 v0 = to_camera(pose, a[0][0].xyz), v1 = to_camera(pose, a[1][0].xyz), v2 = to_camera(pose, a[2][0].xyz);
  const float px = float(pix % pc.width), py = float(pix / pc.width);
  const vec3 d = pixel_ray(pose.K, px, py);
  // Moller-Trumbore with the ray origin at the camera centre.
  const vec3 e1 = v1 - v0, e2 = v2 - v0, pv = cross(d, e2);
  const float det = dot(e1, pv);
  vec3 b = vec3(1.0 / 3.0);
  if (abs(det) > 1e-30) {
    const vec3 tv = -v0, qv = cross(tv, e1);
    const float u = dot(tv, pv) / det, v = dot(d, qv) / det;
    b = clamp(vec3(1.0 - u - v, u, v), 0.0, 1.0);  // edge pixels: inclusive coverage
    b /= max(b.x + b.y + b.z, 1e-20);
  }
  const vec3 xyz = b.x * a[0][0].xyz + b.y * a[1][0].xyz + b.z * a[2][0].xyz;
  const vec3 cam = to_camera(pose, xyz);
  vec3 n = rotate(pose, b.x * a[0][1].xyz + b.y * a[1][1].xyz + b.z * a[2][1].xyz);
  n = length(n) > 0.0 ? normalize(n) : vec3(0.0, 0.0, -1.0);
  if (dot(n, cam) > 0.0) n = -n;  // face the camera
  const vec2 uv = b.x * vec2(a[0][0].w, a[0][1].w) + b.y * vec2(a[1][0].w, a[1][1].w) + b.z * vec2(a[2][0].w, a[2][1].w);
  const uint flags = table.w >> 16;
  vec3 albedo = vec3(0.7);
  if ((flags & 1u) != 0u)
    albedo = sample_bilinear(table.y, table.z, table.w & 0xffffu, uv);
  else if ((flags & 2u) != 0u)
    albedo = b.x * a[0][2].rgb + b.y * a[1][2].rgb + b.z * a[2][2].rgb;
  albedo *= texelFetch(instance_color, int(inst)).rgb;
  const vec3 l = vec3(pc.light_x, pc.light_y, pc.light_z);
  const vec3 h = normalize(l - normalize(cam));
  const vec3 rgb = albedo * (pc.ambient + pc.diffuse * max(dot(n, l), 0.0)) +
                   pc.specular * pow(max(dot(n, h), 0.0), pc.shininess);
  imageStore(out_rgb, o, vec4(clamp(rgb, 0.0, 1.0), 1.0));
  imageStore(out_depth, o, vec4(uintBitsToFloat(uint(key >> 32))));
  imageStore(out_xyz, o, vec4(xyz, 1.0));
  imageStore(out_normal, o, vec4(n, 0.0));
  imageStore(out_instance, o, uvec4(inst + 1u));
}
