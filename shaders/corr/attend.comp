#version 450
// Attended features (paper eq. 4): f' = A f - (1 - A) f = (2A - 1) f, per pixel row.
// Bindings: 0 attention float[pixels], 1 features float[pixels * ld] (in place).
// Grid: x = dim, y = pixels.
#extension GL_GOOGLE_include_directive : require
layout(local_size_x_id = 0) in;
layout(binding = 0) readonly buffer Att { float att[]; };
layout(binding = 1) buffer F { float f[]; };
#include "attention_params.h"
void main() {
  const uint c = gl_GlobalInvocationID.x, p = gl_GlobalInvocationID.y;
  if (c >= pc.dim || p >= pc.pixels) return;
  const uint i = p * pc.ld + c;
  f[i] = (2.0 * att[p] - 1.0) * f[i];
}
