#version 450
// The device's attainable fp32 FMA roof: each invocation runs ITERS x 16 independent FMA
// chains (16 x 2 FLOP per step) and writes one sum so nothing is optimised away.
// Bindings: 0 = out, float[invocations]. Grid: any; FLOP = invocations * iters * 32.
layout(local_size_x_id = 0) in;
layout(binding = 0) writeonly buffer Out { float result[]; };
layout(push_constant) uniform P { uint iters; float seed; } pc;
void main() {
  const uint id = gl_GlobalInvocationID.x;
  float x = pc.seed + float(id & 7u) * 1e-3;
  const float m = 0.999, c = 1e-4;
  float v[16];
  for (int i = 0; i < 16; ++i) v[i] = x + float(i);
  for (uint it = 0; it < pc.iters; ++it)
    for (int i = 0; i < 16; ++i) v[i] = fma(v[i], m, c);
  float s = 0.0;
  for (int i = 0; i < 16; ++i) s += v[i];
  result[id] = s;
}
