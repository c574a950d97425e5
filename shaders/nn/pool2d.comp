#version 450
// Max (MAX=1) or average (MAX=0) pooling over kh x kw windows (dilated by dil_y, dil_x)
// with stride and zero padding (pad_y/pad_x before, pad_y_end/pad_x_end after), as ONNX
// MaxPool / AveragePool compute it: padded positions never win a max; an average divides
// by the in-image count, or (flags & 1, count_include_pad) by the count inside the padded
// image (ceil-mode windows that overhang the padding do not count the overhang).
// INDICES=1 (max only) also writes the argmax's index in the channel plane (row-major,
// or column-major with flags & 2), first of ties.
// Bindings: 0 x (RGBA32F texels), 1 y (texels, texel_store.glsl), 2 indices (INDICES). Grid: x = out_h*out_w, y = c4.
#extension GL_GOOGLE_include_directive : require
#include "texel_store.glsl"
layout(local_size_x_id = 0) in;
layout(binding = 0) uniform samplerBuffer X;
OSOP_TEXEL_OUTPUT(1, Y);
#if INDICES
OSOP_TEXEL_OUTPUT(2, I);
#endif
#include "pool_params.h"
void main() {
  const uint p = gl_GlobalInvocationID.x, c = gl_GlobalInvocationID.y;
  if (p >= pc.out_h * pc.out_w || c >= pc.c4) return;
  const int oy = int(p / pc.out_w), ox = int(p % pc.out_w);
  const int plane = int(pc.in_h * pc.in_w), H = int(pc.in_h), W = int(pc.in_w);
#if MAX
  vec4 acc = vec4(-3.402823466e38);
  vec4 idx = vec4(-1.0);
#else
  vec4 acc = vec4(0.0);
#endif
  int count = 0, padded = 0;
  for (int ky = 0; ky < int(pc.kh); ++ky)
    for (int kx = 0; kx < int(pc.kw); ++kx) {
      const int iy = oy * int(pc.stride_y) - pc.pad_y + ky * int(pc.dil_y), ix = ox * int(pc.stride_x) - pc.pad_x + kx * int(pc.dil_x);
      if (iy >= -pc.pad_y && ix >= -pc.pad_x && iy < H + pc.pad_y_end && ix < W + pc.pad_x_end) ++padded;
      if (iy < 0 || ix < 0 || iy >= H || ix >= W) continue;
      const vec4 v = texelFetch(X, int(c) * plane + iy * W + ix);
#if MAX
      const float here = (pc.flags & 2u) != 0u ? float(ix * H + iy) : float(iy * W + ix);
      const bvec4 better = greaterThan(v, acc);
      acc = mix(acc, v, better);
      idx = mix(idx, vec4(here), better);
#else
      acc += v;
#endif
      ++count;
    }
#if !MAX
  acc /= float(max((pc.flags & 1u) != 0u ? padded : count, 1));
#endif
  Y[int(c * pc.out_h * pc.out_w + p)] = pack_texel(acc);
#if INDICES
  I[int(c * pc.out_h * pc.out_w + p)] = pack_texel(idx);
#endif
}
