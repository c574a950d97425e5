#version 450
// 2-D convolution (batch 1, groups 1) as an implicit GEMM, with bias and ReLU or sigmoid
// fused (batch norm is folded into weights and bias on the host). Tensors use the C4HW4
// layout: texel (c4, y, x) holds channels 4*c4 .. 4*c4+3 of pixel (y, x), so one fetch
// brings 4 input channels (see docs/lavapipe.md: texel fetches are the cheap reads).
// Every invocation owns TM output channels (TM a multiple of 4, from the workgroup id) x TN
// output pixels (the lanes of a subgroup differ in the pixel):
//   acc[i][j] += dot(W[co0 + i][ky][kx][ci4], X[ci4][y_j*s + ky*d - p][x_j*s + kx*d - p])
// Bindings: 0 input RGBA32F texels [in_c4][in_h][in_w], 1 weights RGBA32F texels
// [out_c4*4][kh][kw][in_c4], 2 bias RGBA32F texels [out_c4], 3 output texels (texel_store.glsl)
// [out_c4][out_h][out_w]; with batch > 1 the images are stacked along the height. Grid: x = ceil(pixels / (TN * WG)) * WG, y = ceil(out_c4*4 / TM).
#extension GL_GOOGLE_include_directive : require
#include "texel_store.glsl"
layout(local_size_x_id = 0) in;
layout(constant_id = 3) const uint TM = 16;  // output channels per invocation (multiple of 4)
layout(constant_id = 4) const uint TN = 4;   // output pixels per invocation
// Fused activation as a specialization constant (0 none, 1 ReLU, 2 sigmoid, 3 ReLU6): a runtime
// branch with exp() in the epilogue pushed LLVM off the register tile (41 -> 9 GFLOP/s).
layout(constant_id = 5) const uint ACTIVATION = 0;
// 1: the lanes of a workgroup differ in the output channel and share the pixels, for maps
// smaller than a workgroup (a 1x1 classifier would give every lane the same pixel).
// Grid then: x = ceil(pixels / TN) * WG, y = ceil(out_c4*4 / (TM * WG)).
layout(constant_id = 6) const uint CHANNEL_LANES = 0;
layout(binding = 0) uniform samplerBuffer X;
layout(binding = 1) uniform samplerBuffer Wt;
layout(binding = 2) uniform samplerBuffer B;
OSOP_TEXEL_OUTPUT(3, Y);
#include "conv_params.h"
#include "pixel_index.glsl"

void main() {
  const uint WG = gl_WorkGroupSize.x;
  const uint pixels = pc.batch * pc.out_h * pc.out_w;  // images stacked along the height
  const uint lane = gl_LocalInvocationID.x;
  const uint p0 = CHANNEL_LANES == 1u ? gl_WorkGroupID.x * TN : gl_WorkGroupID.x * WG * TN + lane;
  const uint pstep = CHANNEL_LANES == 1u ? 1u : WG;  // between an invocation's pixels
  const uint co0 = CHANNEL_LANES == 1u ? (gl_WorkGroupID.y * WG + lane) * TM : gl_WorkGroupID.y * TM;
  const uint out_c = pc.out_c4 * 4u;
  ivec2 base[TN];  // top-left input coordinate of each pixel's window, in its image
  int image[TN];   // first input texel of its image
  for (uint j = 0; j < TN; ++j) {
    const uint p = min(p0 + j * pstep, pixels - 1u);
    const uvec2 xr = split_index(p, pc.out_w), yn = split_index(xr.y, pc.out_h);
    base[j] = ivec2(int(xr.x) * int(pc.stride_x) - pc.pad_x, int(yn.x) * int(pc.stride_y) - pc.pad_y);
    image[j] = int(yn.y * pc.in_h * pc.in_w);
  }
  int wrow[TM];  // first weight texel of each output channel (clamped; dropped at the store)
  for (uint i = 0; i < TM; ++i) wrow[i] = int(min(co0 + i, out_c - 1u) * pc.kh * pc.kw * pc.in_c4);
  float acc[TM][TN];
  for (uint i = 0; i < TM; ++i)
    for (uint j = 0; j < TN; ++j) acc[i][j] = 0.0;
  const int plane = int(pc.batch * pc.in_h * pc.in_w);
  for (uint ky = 0; ky < pc.kh; ++ky)
    for (uint kx = 0; kx < pc.kw; ++kx) {
      int idx[TN];
      bool inside[TN];
      for (uint j = 0; j < TN; ++j) {
        const ivec2 q = base[j] + ivec2(int(kx * pc.dilation_x), int(ky * pc.dilation_y));
        inside[j] = q.x >= 0 && q.y >= 0 && q.x < int(pc.in_w) && q.y < int(pc.in_h);
        idx[j] = inside[j] ? image[j] + q.y * int(pc.in_w) + q.x : 0;
      }
      const int woff = int((ky * pc.kw + kx) * pc.in_c4);
      for (int c4 = 0; c4 < int(pc.in_c4); ++c4) {
        vec4 xv[TN];
        for (uint j = 0; j < TN; ++j) xv[j] = mix(vec4(0.0), texelFetch(X, c4 * plane + idx[j]), bvec4(inside[j]));
        for (uint i = 0; i < TM; ++i) {
          const vec4 wv = texelFetch(Wt, wrow[i] + woff + c4);
          for (uint j = 0; j < TN; ++j)
            acc[i][j] = fma(wv.w, xv[j].w, fma(wv.z, xv[j].z, fma(wv.y, xv[j].y, fma(wv.x, xv[j].x, acc[i][j]))));
        }
      }
    }
  for (uint i4 = 0; i4 < TM / 4u; ++i4) {
    const uint c4 = co0 / 4u + i4;
    if (c4 >= pc.out_c4) break;
    const vec4 b = texelFetch(B, int(c4));
    for (uint j = 0; j < TN; ++j) {
      const uint p = p0 + j * pstep;
      if (p >= pixels) continue;
      vec4 v = vec4(acc[i4 * 4u][j], acc[i4 * 4u + 1u][j], acc[i4 * 4u + 2u][j], acc[i4 * 4u + 3u][j]) + b;
      if (ACTIVATION == 1u) v = max(v, vec4(0.0));
      if (ACTIVATION == 2u) v = 1.0 / (1.0 + exp(-v));
      if (ACTIVATION == 3u) v = clamp(v, vec4(0.0), vec4(6.0));
      Y[c4 * pixels + p] = pack_texel(v);
    }
  }
}
