#version 450
// Row-major pixels x ld matrix -> C4HW4 tensor: channel c of pixel p is rows[p * ld + c]
// (the inverse of to_rows; correlation outputs become network activations this way).
// Bindings: 0 rows (R32F texel buffer), 1 y (texels, texel_store.glsl). Grid: x = pixels, y = c4.
#extension GL_GOOGLE_include_directive : require
#include "texel_store.glsl"
layout(local_size_x_id = 0) in;
layout(binding = 0) uniform samplerBuffer R;
OSOP_TEXEL_OUTPUT(1, Y);
#include "rows_params.h"
void main() {
  const uint p = gl_GlobalInvocationID.x, q = gl_GlobalInvocationID.y, n = pc.pixels;
  if (p >= n || q >= pc.c4) return;
  vec4 v = vec4(0.0);
  for (uint k = 0; k < 4u; ++k) {
    const uint c = q * 4u + k;
    if (c < pc.channels) v[k] = texelFetch(R, int(p * pc.ld + c)).x;
  }
  Y[int(q * n + p)] = pack_texel(v);
}
