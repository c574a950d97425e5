#version 450
// OSOP's pixel-wise attention (paper eq. 2-3) for one feature level, in one workgroup:
//   A = max(0, raw)                      raw = sum_j c_j per pixel (from the correlation)
//   A = A * last                         if conditioned (last: the last level's attention,
//                                        bilinearly upsampled to this level)
//   A = A > mean(A) ? A : 0              zero below the spatial average
//   A = A / max(A)                       scaled to [0, 1] (all zero stays zero)
// Bindings: 0 raw float[pixels], 1 last float[pixels] (ignored unless conditioned),
// 2 out float[pixels]. Grid: exactly one workgroup (x = local size).
#extension GL_GOOGLE_include_directive : require
layout(local_size_x_id = 0) in;
layout(binding = 0) readonly buffer Raw { float raw[]; };
layout(binding = 1) readonly buffer Last { float last[]; };
layout(binding = 2) buffer Out { float a[]; };
#include "attention_params.h"
shared float s_sum[gl_WorkGroupSize.x];
shared float s_max[gl_WorkGroupSize.x];

float value(uint p) {
  float v = max(0.0, raw[p]);
  if (pc.conditioned != 0u) v *= last[p];
  return v;
}

void main() {
  const uint lid = gl_LocalInvocationID.x, n = gl_WorkGroupSize.x;
  float sum = 0.0;
  for (uint p = lid; p < pc.pixels; p += n) {
    const float v = value(p);
    a[p] = v;
    sum += v;
  }
  s_sum[lid] = sum;
  barrier();
  if (lid == 0u) {
    float t = 0.0;
    for (uint i = 0; i < n; ++i) t += s_sum[i];
    s_sum[0] = t / float(pc.pixels);
  }
  barrier();
  const float mean = s_sum[0];
  float mx = 0.0;
  for (uint p = lid; p < pc.pixels; p += n) {
    const float v = a[p] > mean ? a[p] : 0.0;
    a[p] = v;
    mx = max(mx, v);
  }
  s_max[lid] = mx;
  barrier();
  if (lid == 0u) {
    float m = 0.0;
    for (uint i = 0; i < n; ++i) m = max(m, s_max[i]);
    s_max[0] = m;
  }
  barrier();
  const float inv = s_max[0] > 0.0 ? 1.0 / s_max[0] : 0.0;
  for (uint p = lid; p < pc.pixels; p += n) a[p] *= inv;
}
