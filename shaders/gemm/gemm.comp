#version 450
// C = alpha * A * op(B) + beta * C, row-major, fp32 accumulation.
//   B_TRANSPOSED=1 (NT): B is N x K, C[m,n] = sum_k A[m,k] B[n,k]  (correlation layout)
//   B_TRANSPOSED=0 (NN): B is K x N, C[m,n] = sum_k A[m,k] B[k,n]
// Bindings: 0 = A, 1 = B as texel buffers of 4-element texels (RGBA32F, or RGBA16F for
// fp16 storage: the fetch converts), 2 = C: NT an R32F storage texel buffer, NN a storage
// buffer (seen as float[] and, for pairs of adjacent columns, as uint64_t[]).
//
// Why texel buffers: on lavapipe an SSBO load runs a per-lane loop with a branch per
// element, while a texel fetch is a branch-free gather; a 1024^3 GEMM went from 6 to 40+
// GFLOP/s with this change (docs/lavapipe.md). GPUs read texel buffers at full speed
// through the texture path.
//
// Stores: llvmpipe writes a buffer one lane and one 32-bit value at a time (a loop over the
// lanes, docs/lavapipe.md). NN owns four adjacent columns per slot, so with PAIRS=1 it
// writes them as two 64-bit values: half the store iterations (PAIRS needs an even N, ldc
// and c_offset; the host picks the variant). NT keeps one column per slot: giving each lane
// two adjacent columns there (tried) made LLVM drop the 32x8 register tile (52 -> 9.5
// GFLOP/s at 1024^3).
//
// Register blocking: each invocation owns TM rows x TN column slots of C. Rows come from
// the workgroup id; the lanes of a subgroup differ in their columns. Column slot j is
//   NT: n = n0 + x + j*WG            (one output column)
//   NN: n = 4*(n0 + x + j*WG) + 0..3 (four output columns)
// Large tiles pay off even when accumulators spill: a stack reload is one vector load,
// a fetch is a gather.
// Grid: x = ceil(N / (TN * WG * (NN ? 4 : 1))) * WG invocations, y = ceil(M / TM).
#extension GL_GOOGLE_include_directive : require
#extension GL_ARB_gpu_shader_int64 : require

layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const uint TM = 8;  // rows per invocation
layout(constant_id = 4) const uint TN = 1;  // column slots per invocation
layout(constant_id = 5) const uint PAIRS = 0;  // NN: 1 stores adjacent column pairs as 64 bits

layout(binding = 0) uniform samplerBuffer A;
layout(binding = 1) uniform samplerBuffer B;
#if B_TRANSPOSED
// NT stores one float at a time; an R32F image measured 1-2 % faster than a float SSBO for
// the correlation (K = 256), so NT keeps it.
layout(binding = 2, r32f) uniform imageBuffer C;
#else
layout(binding = 2) buffer C32 { float c[]; };
layout(binding = 2) buffer C64 { uint64_t c2[]; };
#endif

#include "gemm_params.h"

#if B_TRANSPOSED
void store(uint m, uint n, float v) {
  if (m >= pc.M || n >= pc.N) return;
  const int i = int(pc.c_offset + m * pc.ldc + n);
  const float r = pc.beta == 0.0 ? pc.alpha * v : pc.alpha * v + pc.beta * imageLoad(C, i).x;
  imageStore(C, i, vec4(r));
}
#else
float scaled(uint i, float v) { return pc.beta == 0.0 ? pc.alpha * v : pc.alpha * v + pc.beta * c[i]; }

void store(uint m, uint n, float v) {
  if (m >= pc.M || n >= pc.N) return;
  const uint i = pc.c_offset + m * pc.ldc + n;
  c[i] = scaled(i, v);
}

// Columns n and n + 1 (n even): with PAIRS both are inside C whenever n is and the pair is
// 8-byte aligned, so one 64-bit store writes them.
void store_pair(uint m, uint n, float v0, float v1) {
  if (PAIRS == 0u) {
    store(m, n, v0);
    store(m, n + 1u, v1);
    return;
  }
  if (m >= pc.M || n >= pc.N) return;
  const uint i = pc.c_offset + m * pc.ldc + n;
  c2[i / 2u] = packUint2x32(uvec2(floatBitsToUint(scaled(i, v0)), floatBitsToUint(scaled(i + 1u, v1))));
}
#endif

void main() {
  const uint WG = gl_WorkGroupSize.x;
  const uint lane = gl_LocalInvocationID.x;
  const uint m0 = gl_WorkGroupID.y * TM;
  const int nq = int(pc.K / 4);       // whole k-quads
  const uint kt = pc.K - uint(nq) * 4; // tail length 0..3
  // Tail components k >= K are selected away (not multiplied by 0): padding may hold NaN.
  const bvec4 tail_keep = lessThan(uvec4(0, 1, 2, 3), uvec4(kt));
  const int quads = nq + (kt > 0 ? 1 : 0);

  int arow[TM];  // texel index of each row start; rows clamped (their results are dropped)
  for (uint i = 0; i < TM; ++i) arow[i] = int((pc.a_offset + min(m0 + i, pc.M - 1) * pc.lda) / 4);

#if B_TRANSPOSED
  const uint n0 = gl_WorkGroupID.x * WG * TN + lane;
  int brow[TN];
  for (uint j = 0; j < TN; ++j) brow[j] = int((pc.b_offset + min(n0 + j * WG, pc.N - 1) * pc.ldb) / 4);
  float acc[TM][TN];
  for (uint i = 0; i < TM; ++i)
    for (uint j = 0; j < TN; ++j) acc[i][j] = 0.0;
  for (int q = 0; q < quads; ++q) {
    const bvec4 keep = q == nq ? tail_keep : bvec4(true);
    vec4 bv[TN];
    for (uint j = 0; j < TN; ++j) bv[j] = mix(vec4(0.0), texelFetch(B, brow[j] + q), keep);
    for (uint i = 0; i < TM; ++i) {
      const vec4 av = mix(vec4(0.0), texelFetch(A, arow[i] + q), keep);
      for (uint j = 0; j < TN; ++j)
        acc[i][j] = fma(av.w, bv[j].w, fma(av.z, bv[j].z, fma(av.y, bv[j].y, fma(av.x, bv[j].x, acc[i][j]))));
    }
  }
  for (uint i = 0; i < TM; ++i)
    for (uint j = 0; j < TN; ++j) store(m0 + i, n0 + j * WG, acc[i][j]);
#else
  const uint nv = (pc.N + 3) / 4;  // column quads
  const uint q0 = gl_WorkGroupID.x * WG * TN + lane;
  int bcol[TN];
  for (uint j = 0; j < TN; ++j) bcol[j] = int(min(q0 + j * WG, nv - 1));
  const int bbase = int(pc.b_offset / 4);
  const int ldb4 = int(pc.ldb / 4);
  vec4 acc[TM][TN];
  for (uint i = 0; i < TM; ++i)
    for (uint j = 0; j < TN; ++j) acc[i][j] = vec4(0.0);
  for (int q = 0; q < quads; ++q) {
    const bvec4 keep = q == nq ? tail_keep : bvec4(true);
    vec4 av[TM];
    for (uint i = 0; i < TM; ++i) av[i] = mix(vec4(0.0), texelFetch(A, arow[i] + q), keep);
    for (int kk = 0; kk < 4; ++kk) {
      const int brow = bbase + min(q * 4 + kk, int(pc.K) - 1) * ldb4;
      for (uint j = 0; j < TN; ++j) {
        const vec4 bv = texelFetch(B, brow + bcol[j]);
        for (uint i = 0; i < TM; ++i) acc[i][j] = fma(vec4(av[i][kk]), bv, acc[i][j]);
      }
    }
  }
  for (uint i = 0; i < TM; ++i)
    for (uint j = 0; j < TN; ++j) {
      const uint n = (q0 + j * WG) * 4;
      store_pair(m0 + i, n, acc[i][j].x, acc[i][j].y);
      store_pair(m0 + i, n + 2u, acc[i][j].z, acc[i][j].w);
    }
#endif
}
