#version 450
// Depthwise 2-D convolution (one filter per channel, depth multiplier 1), batch stacked
// along the height, with bias and a fused activation. Its own kernel rather than conv2d
// with groups: conv2d runs groups as a dense block-diagonal product (C times the FLOPs),
// while a depthwise layer is memory-bound.
// Every invocation owns one channel quad (workgroup y) and a run of TN adjacent output
// pixels of one row: it fetches each input row of the window once, (TN-1)*STRIDE +
// (KW-1)*DIL + 1 texels, and reuses them across the run — 30 fetches for 8 outputs of a
// 3x3 stride-1 window instead of 72 (texel gathers are what a lavapipe kernel pays for,
// docs/lavapipe.md). Runs are numbered row by row over the whole batch and the lanes of a
// subgroup take consecutive runs, so small maps (4x4 at stride 16) still fill the lanes.
// Padding is given for the top/left; the bottom/right need no number (masked fetches), so
// TF SAME (extra row/column at the bottom/right), symmetric and VALID padding all run here.
// Bindings: 0 input RGBA32F texels [c4][batch*in_h][in_w], 1 weights RGBA32F texels
// [c4][kh][kw], 2 bias RGBA32F texels [c4], 3 output texels (texel_store.glsl) [c4][batch*out_h][out_w].
// Grid: x = ceil(batch * out_h * ceil(out_w / TN) / WG) * WG, y = c4.
#extension GL_GOOGLE_include_directive : require
#include "texel_store.glsl"
layout(local_size_x_id = 0) in;
layout(constant_id = 3) const uint KH = 3;  // window, specialised so the taps unroll
layout(constant_id = 4) const uint KW = 3;
layout(constant_id = 5) const uint ACTIVATION = 0;  // 0 none, 1 ReLU, 2 sigmoid, 3 ReLU6
layout(constant_id = 6) const uint TN = 8;          // adjacent output pixels per invocation
layout(constant_id = 7) const uint STRIDE = 1;      // horizontal stride (vertical: push constant)
layout(constant_id = 8) const uint DIL = 1;         // horizontal dilation
const uint SPAN = (TN - 1u) * STRIDE + (KW - 1u) * DIL + 1u;  // input texels of one window row
layout(binding = 0) uniform samplerBuffer X;
layout(binding = 1) uniform samplerBuffer Wt;
layout(binding = 2) uniform samplerBuffer B;
OSOP_TEXEL_OUTPUT(3, Y);
#include "conv_params.h"
#include "pixel_index.glsl"

void main() {
  const uint c4 = gl_WorkGroupID.y;
  const uint runs_per_row = (pc.out_w + TN - 1u) / TN;
  const uint rows = pc.batch * pc.out_h;
  const uint run = gl_GlobalInvocationID.x;
  if (run >= rows * runs_per_row) return;
  const uvec2 rr = split_index(run, runs_per_row);  // (run in its row, stacked output row)
  const uvec2 yn = split_index(rr.y, pc.out_h);     // (row in its image, image)
  const int ox0 = int(rr.x * TN);
  const int bx = ox0 * int(STRIDE) - pc.pad_x, by = int(yn.x) * int(pc.stride_y) - pc.pad_y;
  const int plane = int(pc.batch * pc.in_h * pc.in_w);
  const int img = int(c4) * plane + int(yn.y * pc.in_h * pc.in_w);
  const vec4 b = texelFetch(B, int(c4));
  vec4 acc[TN];
  for (uint j = 0; j < TN; ++j) acc[j] = b;
  for (uint ky = 0; ky < KH; ++ky) {
    const int iy = by + int(ky * pc.dilation_y);
    const bool row_in = iy >= 0 && iy < int(pc.in_h);
    const int row = img + clamp(iy, 0, int(pc.in_h) - 1) * int(pc.in_w);
    vec4 r[SPAN];
    for (uint i = 0; i < SPAN; ++i) {
      const int ix = bx + int(i);
      const bool in_x = row_in && ix >= 0 && ix < int(pc.in_w);
      r[i] = mix(vec4(0.0), texelFetch(X, row + clamp(ix, 0, int(pc.in_w) - 1)), bvec4(in_x));
    }
    for (uint kx = 0; kx < KW; ++kx) {
      const vec4 w = texelFetch(Wt, int((c4 * KH + ky) * KW + kx));
      for (uint j = 0; j < TN; ++j) acc[j] = fma(w, r[j * STRIDE + kx * DIL], acc[j]);
    }
  }
  const int out_row = int(c4 * rows + rr.y) * int(pc.out_w);
  for (uint j = 0; j < TN; ++j) {
    const int ox = ox0 + int(j);
    if (ox >= int(pc.out_w)) break;
    vec4 v = acc[j];
    if (ACTIVATION == 1u) v = max(v, vec4(0.0));
    if (ACTIVATION == 2u) v = 1.0 / (1.0 + exp(-v));
    if (ACTIVATION == 3u) v = clamp(v, vec4(0.0), vec4(6.0));
    Y[out_row + ox] = pack_texel(v);
  }
}
