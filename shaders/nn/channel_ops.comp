#version 450
// Operators along the channel axis of C4HW4 tensors, one invocation per pixel:
//   OP=0 softmax: y = exp(x - max_c x) / sum_c exp(x - max_c x)   (y: same shape)
//   OP=1 argmax:  y.x = index of the largest channel (first on ties; last with pc.flags & 1), as a float; y is 1 x h x w
//   OP=2 concat:  y = [a; b] along channels (a has pc.channels, b pc.channels_b)
// Padding channels (beyond the real count) are ignored on input and written as 0.
// Bindings: OP 0/1: 0 x, 1 y; OP 2: 0 a, 1 b, 2 y. Grid: x = h*w.
#extension GL_GOOGLE_include_directive : require
#include "texel_store.glsl"
layout(local_size_x_id = 0) in;
layout(binding = 0) uniform samplerBuffer X;
#if OP == 2
layout(binding = 1) uniform samplerBuffer X2;
OSOP_TEXEL_OUTPUT(2, Y);
#else
OSOP_TEXEL_OUTPUT(1, Y);
#endif
#include "channel_ops_params.h"

float channel(int c, uint p, uint n) { return texelFetch(X, (c / 4) * int(n) + int(p))[c % 4]; }

void main() {
  const uint p = gl_GlobalInvocationID.x, n = pc.pixels;
  if (p >= n) return;
#if OP == 0
  const int C = int(pc.channels);
  float m = -3.402823466e38;
  for (int c = 0; c < C; ++c) m = max(m, channel(c, p, n));
  float s = 0.0;
  for (int c = 0; c < C; ++c) s += exp(channel(c, p, n) - m);
  for (int q = 0; q < int(pc.c4); ++q) {
    vec4 v = vec4(0.0);
    for (int k = 0; k < 4; ++k)
      if (q * 4 + k < C) v[k] = exp(channel(q * 4 + k, p, n) - m) / s;
    Y[q * int(n) + int(p)] = pack_texel(v);
  }
#elif OP == 1
  const int C = int(pc.channels);
  float m = channel(0, p, n);
  int best = 0;
  for (int c = 1; c < C; ++c) {
    const float v = channel(c, p, n);
    if (v > m || ((pc.flags & 1u) != 0u && v == m)) m = v, best = c;
  }
  Y[int(p)] = pack_texel(vec4(float(best), 0.0, 0.0, 0.0));
#else
  const int ca = int(pc.channels), cb = int(pc.channels_b);
  for (int q = 0; q < int(pc.c4); ++q) {  // output quads
    vec4 v = vec4(0.0);
    for (int k = 0; k < 4; ++k) {
      const int c = q * 4 + k;
      if (c < ca)
        v[k] = texelFetch(X, (c / 4) * int(n) + int(p))[c % 4];
      else if (c < ca + cb)
        v[k] = texelFetch(X2, ((c - ca) / 4) * int(n) + int(p))[(c - ca) % 4];
    }
    Y[q * int(n) + int(p)] = pack_texel(v);
  }
#endif
}
