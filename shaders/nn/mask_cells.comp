#version 450
// Zeroes the descriptor cells whose foreground share in a mask is at most one half:
// cell (cy, cx) of a cells x cells grid covers mask pixels [cy s, cy s + s) x [cx s, cx s + s),
// s = side / cells; the descriptor holds cells x cells rows of dim floats, row-major. Stage 2
// masks a crop's descriptor by stage 1's segmentation so (nets::mask_stage2_vector is the
// CPU reference), on the device, so the descriptor never leaves it.
// Bindings: 0 = mask float[side * side], 1 = descriptor float[] (in place, from `offset`).
// Grid: x = cells * cells * dim.
#extension GL_GOOGLE_include_directive : require
layout(local_size_x_id = 0) in;
layout(binding = 0) readonly buffer Mask { float m[]; };
layout(binding = 1) buffer Vec { float v[]; };
#include "mask_cells_params.h"

void main() {
  const uint i = gl_GlobalInvocationID.x;
  if (i >= pc.cells * pc.cells * pc.dim) return;
  const uint cell = i / pc.dim, cy = cell / pc.cells, cx = cell % pc.cells, s = pc.side / pc.cells;
  float sum = 0.0;
  for (uint dy = 0u; dy < s; ++dy)
    for (uint dx = 0u; dx < s; ++dx) sum += m[(cy * s + dy) * pc.side + cx * s + dx];
  if (sum / float(s * s) <= 0.5) v[pc.offset + i] = 0.0;
}
