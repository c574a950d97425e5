#version 450
// Max (MAX=1) or average (MAX=0) pooling over kh x kw windows with stride and zero padding;
// padded positions are ignored (ONNX: max pooling, and average with count_include_pad = 0).
// Bindings: 0 x (RGBA32F texels), 1 y (rgba32f image). Grid: x = out_h*out_w, y = c4.
#extension GL_GOOGLE_include_directive : require
layout(local_size_x_id = 0) in;
layout(binding = 0) uniform samplerBuffer X;
layout(binding = 1, rgba32f) uniform writeonly imageBuffer Y;
#include "op_params.h"
void main() {
  const uint p = gl_GlobalInvocationID.x, c = gl_GlobalInvocationID.y;
  if (p >= pc.out_h * pc.out_w || c >= pc.c4) return;
  const int oy = int(p / pc.out_w), ox = int(p % pc.out_w);
  const int plane = int(pc.in_h * pc.in_w);
#if MAX
  vec4 acc = vec4(-3.402823466e38);
#else
  vec4 acc = vec4(0.0);
#endif
  int count = 0;
  for (int ky = 0; ky < int(pc.kh); ++ky)
    for (int kx = 0; kx < int(pc.kw); ++kx) {
      const int iy = oy * int(pc.stride_y) - pc.pad_y + ky, ix = ox * int(pc.stride_x) - pc.pad_x + kx;
      if (iy < 0 || ix < 0 || iy >= int(pc.in_h) || ix >= int(pc.in_w)) continue;
      const vec4 v = texelFetch(X, int(c) * plane + iy * int(pc.in_w) + ix);
#if MAX
      acc = max(acc, v);
#else
      acc += v;
#endif
      ++count;
    }
#if !MAX
  acc /= float(max(count, 1));
#endif
  imageStore(Y, int(c * pc.out_h * pc.out_w + p), acc);
}
