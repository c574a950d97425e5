#version 450
// Depthwise 2-D convolution (one filter per channel, depth multiplier 1), batch 1, with
// bias and a fused activation. Its own kernel rather than conv2d with groups: conv2d runs
// groups as a dense block-diagonal product (C times the FLOPs), while a depthwise layer
// is memory-bound and needs nothing but one fetch per tap (docs/lavapipe.md).
// Tensors are C4HW4 (nn/tensor.hpp): every invocation owns one channel quad (the
// workgroup's y) and TN output pixels WG apart (lanes of a subgroup differ in the pixel).
// Padding is given for the top/left; the bottom/right need no number (bounds checks), so
// TF SAME (extra row/column at the bottom/right), symmetric and VALID padding all run here.
// Bindings: 0 input RGBA32F texels [c4][in_h][in_w], 1 weights RGBA32F texels
// [c4][kh][kw], 2 bias RGBA32F texels [c4], 3 output rgba32f image [c4][out_h][out_w];
// with batch > 1 the images are stacked along the height.
// Grid: x = ceil(pixels / (TN * WG)) * WG, y = c4.
#extension GL_GOOGLE_include_directive : require
layout(local_size_x_id = 0) in;
layout(constant_id = 3) const uint KH = 3;  // window, specialised so the taps unroll
layout(constant_id = 4) const uint KW = 3;
layout(constant_id = 5) const uint ACTIVATION = 0;  // 0 none, 1 ReLU, 2 sigmoid, 3 ReLU6
layout(constant_id = 6) const uint TN = 4;          // output pixels per invocation
layout(binding = 0) uniform samplerBuffer X;
layout(binding = 1) uniform samplerBuffer Wt;
layout(binding = 2) uniform samplerBuffer B;
layout(binding = 3, rgba32f) uniform writeonly imageBuffer Y;
#include "conv_params.h"
#include "pixel_index.glsl"

void main() {
  const uint WG = gl_WorkGroupSize.x;
  const uint pixels = pc.batch * pc.out_h * pc.out_w;  // images stacked along the height
  const uint c4 = gl_WorkGroupID.y;
  const uint p0 = gl_WorkGroupID.x * WG * TN + gl_LocalInvocationID.x;
  const int plane = int(pc.batch * pc.in_h * pc.in_w);
  const int xoff = int(c4) * plane;
  vec4 w[KH * KW];
  for (uint t = 0; t < KH * KW; ++t) w[t] = texelFetch(Wt, int(c4 * KH * KW + t));
  const vec4 b = texelFetch(B, int(c4));
  for (uint j = 0; j < TN; ++j) {
    const uint p = p0 + j * WG;
    if (p >= pixels) break;
    const uvec2 xr = split_index(p, pc.out_w), yn = split_index(xr.y, pc.out_h);
    const int bx = int(xr.x) * int(pc.stride_x) - pc.pad_x, by = int(yn.x) * int(pc.stride_y) - pc.pad_y;
    const int img = xoff + int(yn.y * pc.in_h * pc.in_w);
    vec4 acc = b;
    for (uint ky = 0; ky < KH; ++ky) {
      const int iy = by + int(ky * pc.dilation_y);
      if (iy < 0 || iy >= int(pc.in_h)) continue;
      for (uint kx = 0; kx < KW; ++kx) {
        const int ix = bx + int(kx * pc.dilation_x);
        if (ix < 0 || ix >= int(pc.in_w)) continue;
        acc = fma(w[ky * KW + kx], texelFetch(X, img + iy * int(pc.in_w) + ix), acc);
      }
    }
    if (ACTIVATION == 1u) acc = max(acc, vec4(0.0));
    if (ACTIVATION == 2u) acc = 1.0 / (1.0 + exp(-acc));
    if (ACTIVATION == 3u) acc = clamp(acc, vec4(0.0), vec4(6.0));
    imageStore(Y, int(c4 * pixels + p), acc);
  }
}
