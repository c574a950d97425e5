#version 450
// out = a OP b (OP by -D: 0 add, 1 sub, 2 mul) with numpy / ONNX broadcasting, on flat
// tensors (1 x 1 x n: element i in texel i's x) of up to 4 dims; with modulo > 0 the
// result wraps into [0, modulo), which makes exact integer arithmetic of small unsigned
// types (uint8: modulo 256) from f32 values below 2^24.
// Bindings: 0 a, 1 b (RGBA32F texel buffers), 2 out (texels, texel_store.glsl). Grid: x = n.
#extension GL_GOOGLE_include_directive : require
#include "texel_store.glsl"
layout(local_size_x_id = 0) in;
layout(binding = 0) uniform samplerBuffer A;
layout(binding = 1) uniform samplerBuffer B;
OSOP_TEXEL_OUTPUT(2, Y);
#include "bcast_params.h"
void main() {
  const uint i = gl_GlobalInvocationID.x;
  if (i >= pc.n) return;
  const uint i3 = i % pc.d3, i2 = (i / pc.d3) % pc.d2, i1 = (i / (pc.d3 * pc.d2)) % pc.d1, i0 = i / (pc.d3 * pc.d2 * pc.d1);
  const float a = texelFetch(A, int(i0 * pc.a0 + i1 * pc.a1 + i2 * pc.a2 + i3 * pc.a3)).x;
  const float b = texelFetch(B, int(i0 * pc.b0 + i1 * pc.b1 + i2 * pc.b2 + i3 * pc.b3)).x;
#if OP == 0
  float r = a + b;
#elif OP == 1
  float r = a - b;
#else
  float r = a * b;
#endif
  if (pc.modulo > 0.0) r -= pc.modulo * floor(r / pc.modulo);
  Y[int(i)] = pack_texel(vec4(r, 0.0, 0.0, 0.0));
}
