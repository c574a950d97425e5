#version 450
// Resize of each channel to out_h x out_w, as ONNX Resize (opset 13+) computes it:
// x_original = f(x_resized) by the coordinate mode (push constant), with the scale the
// caller gives (ONNX uses the requested scale, not out / in, when scales are given).
//   LINEAR=1: bilinear; samples clamp to the image.
//   LINEAR=0: nearest, rounding by the nearest mode; indices clamp to the image.
//   CUBIC=1:  bicubic (Keys kernel with ONNX's A), 4 x 4 taps clamped to the image, or
//             with exclude_outside the outside taps dropped and the weights renormalised.
// tf_crop_and_resize maps into the region roi of the image; outside the image the output
// is the extrapolation value.
// Bindings: 0 x (RGBA32F texels), 1 y (texels, texel_store.glsl). Grid: x = out_h*out_w, y = c4.
#extension GL_GOOGLE_include_directive : require
#include "texel_store.glsl"
layout(local_size_x_id = 0) in;
layout(binding = 0) uniform samplerBuffer X;
OSOP_TEXEL_OUTPUT(1, Y);
#include "resize_params.h"

// ONNX's "length_resized" is in * scale, unrounded (align_corners with scales 0.6 on 4
// pixels divides by 2.4 - 1, not by 2 - 1).
float source(uint o, uint in_n, uint out_n, float scale, float r0, float r1) {
  const float len = float(in_n) * scale;
  if (pc.coord == 5u)
    return (len > 1.0 ? float(o) * (r1 - r0) * float(in_n - 1u) / (len - 1.0) : (r1 - r0) * float(in_n - 1u) / 2.0) +
           r0 * float(in_n - 1u);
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

// Keys cubic weights of the taps floor(s) - 1 .. floor(s) + 2 (ONNX's coefficients).
void cubic_weights(float s, int n, out vec4 w) {
  const float A = pc.cubic_a, t = s - floor(s);
  const float t1 = t + 1.0, u = 1.0 - t, u1 = u + 1.0;
  w = vec4(((A * t1 - 5.0 * A) * t1 + 8.0 * A) * t1 - 4.0 * A, ((A + 2.0) * t - (A + 3.0)) * t * t + 1.0,
           ((A + 2.0) * u - (A + 3.0)) * u * u + 1.0, ((A * u1 - 5.0 * A) * u1 + 8.0 * A) * u1 - 4.0 * A);
  if (pc.exclude_outside != 0u) {
    const int i0 = int(floor(s)) - 1;
    for (int k = 0; k < 4; ++k)
      if (i0 + k < 0 || i0 + k >= n) w[k] = 0.0;
    w /= (w.x + w.y + w.z + w.w);
  }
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
  const float sy = source(oy, pc.in_h, pc.out_h, pc.scale_y, pc.roi_y0, pc.roi_y1),
              sx = source(ox, pc.in_w, pc.out_w, pc.scale_x, pc.roi_x0, pc.roi_x1);
  if (pc.coord == 5u && (sy < 0.0 || sx < 0.0 || sy > float(pc.in_h - 1u) || sx > float(pc.in_w - 1u))) {
    Y[int(c * pc.out_h * pc.out_w + p)] = pack_texel(vec4(pc.extrapolation));
    return;
  }
#if CUBIC
  vec4 wy, wx;
  cubic_weights(sy, int(pc.in_h), wy);
  cubic_weights(sx, int(pc.in_w), wx);
  const int y0 = int(floor(sy)) - 1, x0 = int(floor(sx)) - 1;
  vec4 v = vec4(0.0);
  for (int i = 0; i < 4; ++i) {
    vec4 row = vec4(0.0);
    for (int j = 0; j < 4; ++j) row += wx[j] * at(int(c), y0 + i, x0 + j);
    v += wy[i] * row;
  }
#elif LINEAR
  const float cy = clamp(sy, 0.0, float(pc.in_h - 1u)), cx = clamp(sx, 0.0, float(pc.in_w - 1u));
  const int y0 = int(floor(cy)), x0 = int(floor(cx));
  const float fy = cy - float(y0), fx = cx - float(x0);
  const vec4 v = mix(mix(at(int(c), y0, x0), at(int(c), y0, x0 + 1), fx),
                     mix(at(int(c), y0 + 1, x0), at(int(c), y0 + 1, x0 + 1), fx), fy);
#else
  const vec4 v = at(int(c), nearest_index(sy), nearest_index(sx));
#endif
  Y[int(c * pc.out_h * pc.out_w + p)] = pack_texel(v);
}
