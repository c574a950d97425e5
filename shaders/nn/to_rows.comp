#version 450
// C4HW4 tensor -> row-major pixels x ld matrix (ld >= channels, padding written as 0), the
// layout of the correlation kernels (stage 1 correlates every pixel's feature vector).
// Bindings: 0 x (RGBA32F texels), 1 rows float[pixels * ld]. Grid: x = pixels, y = c4.
#extension GL_GOOGLE_include_directive : require
layout(local_size_x_id = 0) in;
layout(binding = 0) uniform samplerBuffer X;
layout(binding = 1) writeonly buffer Rows { float rows[]; };
#include "rows_params.h"
void main() {
  const uint p = gl_GlobalInvocationID.x, q = gl_GlobalInvocationID.y, n = pc.pixels;
  if (p >= n || q >= (pc.ld + 3u) / 4u) return;
  const vec4 v = q < pc.c4 ? texelFetch(X, int(q * n + p)) : vec4(0.0);
  for (uint k = 0; k < 4u; ++k) {
    const uint c = q * 4u + k;
    if (c < pc.ld) rows[p * pc.ld + c] = c < pc.channels ? v[k] : 0.0;
  }
}
