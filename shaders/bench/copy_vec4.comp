#version 450
// dst[i] = src[i] over 16-byte texels: osop-bench's shader copy bandwidth. Read as RGBA32UI
// texel fetches (a copy moves bits; on lavapipe the integer fetch measured faster than the
// float one: 18.4 against 14.7 GB/s) and written with texel_store.glsl's 64-bit stores.
// Bindings: 0 = src (RGBA32UI uniform texel buffer), 1 = dst (texels). Grid: x = n texels.
// (A grid-stride loop with 32 texels per invocation was slower on lavapipe: 4.2 vs 5.5 GB/s;
// two texels per invocation as one 32-byte store changed nothing.)
#extension GL_GOOGLE_include_directive : require
#include "texel_store.glsl"
layout(local_size_x_id = 0) in;
layout(binding = 0) uniform usamplerBuffer src;
OSOP_TEXEL_OUTPUT(1, dst);
layout(push_constant) uniform P { uint n; } pc;
void main() {
  const uint i = gl_GlobalInvocationID.x;
  if (i < pc.n) dst[i] = pack_texel(uintBitsToFloat(texelFetch(src, int(i))));
}
