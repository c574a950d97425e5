#version 450
// Row-wise Pearson normalisation: y = (x - mean(x)) / ||x - mean(x)||, so that the
// Pearson correlation of two rows is the dot product of their normalised forms.
// A constant row (centred norm <= 1e-6 * ||x||, or all zeros) becomes the zero vector:
// its correlation with anything is defined as 0, never NaN.
// Padding columns dim..ld_out-1 of the output are written as 0 (the GEMM reads vec4s).
//   OUT_F16=1: the output is stored as fp16.
// Bindings: 0 = in float[], 1 = out float[] (or float16_t[]). Grid: x = rows.
#extension GL_GOOGLE_include_directive : require
#if OUT_F16
#extension GL_EXT_shader_16bit_storage : require
#define OUT_T float16_t
#else
#define OUT_T float
#endif
layout(local_size_x_id = 0) in;
layout(binding = 0) readonly buffer In { float x[]; };
layout(binding = 1) writeonly buffer Out { OUT_T y[]; };
#include "pearson_params.h"

void main() {
  const uint r = gl_GlobalInvocationID.x;
  if (r >= pc.rows) return;
  const uint src = pc.in_offset + r * pc.ld_in;
  const uint dst = pc.out_offset + r * pc.ld_out;
  float sum = 0.0;
  for (uint k = 0; k < pc.dim; ++k) sum += x[src + k];
  const float mean = sum / float(pc.dim);
  float ss = 0.0, raw = 0.0;
  for (uint k = 0; k < pc.dim; ++k) {
    const float v = x[src + k];
    const float d = v - mean;
    ss += d * d;
    raw += v * v;
  }
  const bool constant_row = ss == 0.0 || ss <= 1e-12 * raw;
  const float inv = constant_row ? 0.0 : inversesqrt(ss);
  for (uint k = 0; k < pc.dim; ++k) y[dst + k] = OUT_T((x[src + k] - mean) * inv);
  for (uint k = pc.dim; k < pc.ld_out; ++k) y[dst + k] = OUT_T(0.0);
}
