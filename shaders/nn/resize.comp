#version 450
// Resize of each channel to out_h x out_w, as ONNX Resize (opset 13+) computes it:
// x_original = f(x_resized) by the coordinate mode (push constant), with the scale the
// caller gives (ONNX uses the requested scale, not out / in, when scales are given).
//   LINEAR=1: bilinear; samples clamp to the image.
//   LINEAR=0: nearest, rounding by the nearest mode; indices clamp to the image.
// Bindings: 0 x (RGBA32F texels), 1 y (rgba32f image). Grid: x = out_h*out_w, y = c4.
#extension GL_GOOGLE_include_directive : require
layout(local_size_x_id = 0) in;
layout(binding = 0) uniform samplerBuffer X;
layout(binding = 1, rgba32f) uniform writeonly imageBuffer Y;
#include "resize_params.h"

// ONNX's "length_resized" is in * scale, unrounded (align_corners with scales 0.6 on 4
// pixels divides by 2.4 - 1, not by 2 - 1).
float source(uint o, uint in_n, uint out_n, float scale) {
  const float len = float(in_n) * scale;
  if (pc.coord == 1u) return len > 1.0 ? float(o) * float(in_n - 1u) / (len - 1.0) : 0.0;
  if (pc.coord == 2u) return float(o) / scale;
  if (pc.coord == 3u) return len > 1.0 ? (float(o) + 0.5) / scale - 0.5 : 0.0;
  if (pc.coord == 4u) return (float(o) + 0.5) / scale;
  return (float(o) + 0.5) / scale - 0.5;
}

int nearest_index(float s) {
  if (pc.nearest == 1u) return int(floor(s + 0.5));
  if (pc.nearest == 2u) return int(floor(s));
  if (pc.nearest == 3u) return int(ceil(s));
  return int(ceil(s - 0.5));  // round half down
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
  const float sy = source(oy, pc.in_h, pc.out_h, pc.scale_y), sx = source(ox, pc.in_w, pc.out_w, pc.scale_x);
#if LINEAR
  const float cy = clamp(sy, 0.0, float(pc.in_h - 1u)), cx = clamp(sx, 0.0, float(pc.in_w - 1u));
  const int y0 = int(floor(cy)), x0 = int(floor(cx));
  const float fy = cy - float(y0), fx = cx - float(x0);
  const vec4 v = mix(mix(at(int(c), y0, x0), at(int(c), y0, x0 + 1), fx),
                     mix(at(int(c), y0 + 1, x0), at(int(c), y0 + 1, x0 + 1), fx), fy);
#else
  const vec4 v = at(int(c), nearest_index(sy), nearest_index(sx));
#endif
  imageStore(Y, int(c * pc.out_h * pc.out_w + p), v);
}
