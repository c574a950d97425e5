#version 450
// Resize of each channel to out_h x out_w, matching ONNX Resize:
//   LINEAR=1: bilinear, coordinate mode (push constant) 0 half_pixel, 1 align_corners,
//             2 asymmetric; samples clamp to the image.
//   LINEAR=0: nearest with the asymmetric mode and floor rounding.
// Bindings: 0 x (RGBA32F texels), 1 y (rgba32f image). Grid: x = out_h*out_w, y = c4.
#extension GL_GOOGLE_include_directive : require
layout(local_size_x_id = 0) in;
layout(binding = 0) uniform samplerBuffer X;
layout(binding = 1, rgba32f) uniform writeonly imageBuffer Y;
#include "op_params.h"

float source(uint o, uint in_n, uint out_n) {
  const float scale = float(in_n) / float(out_n);
  if (pc.mode == 1u) return out_n > 1u ? float(o) * float(in_n - 1u) / float(out_n - 1u) : 0.0;
  if (pc.mode == 2u) return float(o) * scale;
  return (float(o) + 0.5) * scale - 0.5;
}

vec4 at(int c, int y, int x) {
  y = clamp(y, 0, int(pc.in_h) - 1);
  x = clamp(x, 0, int(pc.in_w) - 1);
  return texelFetch(X, (c * int(pc.in_h) + y) * int(pc.in_w) + x);
}

void main() {
  const uint p = gl_GlobalInvocationID.x, c = gl_GlobalInvocationID.y;
  if (p >= pc.out_h * pc.out_w || c >= pc.c4) return;
  const uint oy = p / pc.out_w, ox = p % pc.out_w;
#if LINEAR
  const float sy = clamp(source(oy, pc.in_h, pc.out_h), 0.0, float(pc.in_h - 1u));
  const float sx = clamp(source(ox, pc.in_w, pc.out_w), 0.0, float(pc.in_w - 1u));
  const int y0 = int(floor(sy)), x0 = int(floor(sx));
  const float fy = sy - float(y0), fx = sx - float(x0);
  const vec4 v = mix(mix(at(int(c), y0, x0), at(int(c), y0, x0 + 1), fx),
                     mix(at(int(c), y0 + 1, x0), at(int(c), y0 + 1, x0 + 1), fx), fy);
#else
  const vec4 v = at(int(c), int(floor(float(oy) * float(pc.in_h) / float(pc.out_h))),
                    int(floor(float(ox) * float(pc.in_w) / float(pc.out_w))));
#endif
  imageStore(Y, int(c * pc.out_h * pc.out_w + p), v);
}
