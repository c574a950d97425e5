#version 450
// out = a OP b element-wise (OP by -D: 0 add, 1 sub, 2 mul) on C4HW4 tensors of one shape;
// the unary activations 3 relu(a), 4 sigmoid(a) bind a as b too.
// Bindings: 0 a, 1 b (RGBA32F texel buffers), 2 out (texels, texel_store.glsl). Grid: x = h*w, y = c4.
#extension GL_GOOGLE_include_directive : require
#include "texel_store.glsl"
layout(local_size_x_id = 0) in;
layout(binding = 0) uniform samplerBuffer A;
layout(binding = 1) uniform samplerBuffer B;
OSOP_TEXEL_OUTPUT(2, Y);
#include "eltwise_params.h"
void main() {
  const uint p = gl_GlobalInvocationID.x, c = gl_GlobalInvocationID.y, n = pc.pixels;
  if (p >= n || c >= pc.c4) return;
  const int i = int(c * n + p);
  const vec4 a = texelFetch(A, i), b = texelFetch(B, i);
#if OP == 0
  Y[i] = pack_texel(a + b);
#elif OP == 1
  Y[i] = pack_texel(a - b);
#elif OP == 2
  Y[i] = pack_texel(a * b);
#elif OP == 3
  Y[i] = pack_texel(max(a, vec4(0.0)));
#else
  Y[i] = pack_texel(1.0 / (1.0 + exp(-a)));
#endif
}
