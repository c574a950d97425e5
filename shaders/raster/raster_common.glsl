// Shared by the rasterizer kernels: fetching a posed triangle in camera space.
// Texel layouts (all texel buffers):
//   vertices  RGBA32F, 3 texels a vertex: [x y z u] [nx ny nz v] [r g b 1]   (model frame, mm)
//   faces     RGBA32UI, 1 texel a face: [i0 i1 i2 mesh-local flags]           (global indices)
//   poses     RGBA32F, 4 texels per (view, instance): [R0 tx] [R1 ty] [R2 tz] [fx fy cx cy]
//   instances RGBA32UI, 1 texel an instance: [face_offset, face_count, texture_offset,
//             texture_width | texture_height << 16]; flags in the texture fields, see resolve

struct PosedPose {
  mat3 R;  // rows are R's rows (model -> camera)
  vec3 t;
  vec4 K;  // fx fy cx cy
};

PosedPose fetch_pose(samplerBuffer poses, uint view, uint instances, uint instance) {
  const int base = int((view * instances + instance) * 4u);
  const vec4 r0 = texelFetch(poses, base), r1 = texelFetch(poses, base + 1);
  const vec4 r2 = texelFetch(poses, base + 2), k = texelFetch(poses, base + 3);
  PosedPose p;
  p.R = mat3(r0.xyz, r1.xyz, r2.xyz);  // columns hold the rows: use transpose-multiply
  p.t = vec3(r0.w, r1.w, r2.w);
  p.K = k;
  return p;
}

// R * x, with R's rows stored as the columns of p.R.
vec3 rotate(PosedPose p, vec3 x) { return vec3(dot(p.R[0], x), dot(p.R[1], x), dot(p.R[2], x)); }
vec3 to_camera(PosedPose p, vec3 x) { return rotate(p, x) + p.t; }

// Camera-space ray (z = 1) through pixel centre (px, py); integer coordinates are pixel
// centres (the OpenCV convention of cam_K).
vec3 pixel_ray(vec4 K, float px, float py) { return vec3((px - K.z) / K.x, (py - K.w) / K.y, 1.0); }
