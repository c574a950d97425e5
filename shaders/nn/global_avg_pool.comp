#version 450
// Mean over all pixels of each channel: y (c4 x 1 x 1) from x (c4 x h x w).
// Bindings: 0 x (RGBA32F texels), 1 y (texels, texel_store.glsl). Grid: x = c4.
#extension GL_GOOGLE_include_directive : require
#include "texel_store.glsl"
layout(local_size_x_id = 0) in;
layout(binding = 0) uniform samplerBuffer X;
OSOP_TEXEL_OUTPUT(1, Y);
#include "global_pool_params.h"
void main() {
  const uint c = gl_GlobalInvocationID.x;
  if (c >= pc.c4) return;
  const int n = int(pc.pixels);
  vec4 acc = vec4(0.0);
  for (int i = 0; i < n; ++i) acc += texelFetch(X, int(c) * n + i);
  Y[int(c)] = pack_texel(acc / float(n));
}
