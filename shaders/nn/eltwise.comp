#version 450
// out = a OP b element-wise (OP by -D: 0 add, 1 sub, 2 mul) on C4HW4 tensors of one shape;
// the unary activations 3 relu(a), 4 sigmoid(a) bind a as b too.
// Bindings: 0 a, 1 b (RGBA32F texel buffers), 2 out (rgba32f image). Grid: x = h*w, y = c4.
#extension GL_GOOGLE_include_directive : require
layout(local_size_x_id = 0) in;
layout(binding = 0) uniform samplerBuffer A;
layout(binding = 1) uniform samplerBuffer B;
layout(binding = 2, rgba32f) uniform writeonly imageBuffer Y;
#include "eltwise_params.h"
void main() {
  const uint p = gl_GlobalInvocationID.x, c = gl_GlobalInvocationID.y, n = pc.pixels;
  if (p >= n || c >= pc.c4) return;
  const int i = int(c * n + p);
  const vec4 a = texelFetch(A, i), b = texelFetch(B, i);
#if OP == 0
  imageStore(Y, i, a + b);
#elif OP == 1
  imageStore(Y, i, a - b);
#elif OP == 2
  imageStore(Y, i, a * b);
#elif OP == 3
  imageStore(Y, i, max(a, vec4(0.0)));
#else
  imageStore(Y, i, 1.0 / (1.0 + exp(-a)));
#endif
}
