#version 450
// dst[i] = src[i] over 16-byte texels: osop-bench's shader copy bandwidth. Texel buffers,
// not SSBOs: on lavapipe they are branch-free gathers/scatters (docs/lavapipe.md).
// Bindings: 0 = src (RGBA32F uniform texel buffer), 1 = dst (rgba32f storage texel
// buffer). Grid: x = n texels. (A grid-stride loop with 32 texels per invocation was
// slower on lavapipe: 4.2 vs 5.5 GB/s.)
layout(local_size_x_id = 0) in;
layout(binding = 0) uniform samplerBuffer src;
layout(binding = 1, rgba32f) uniform writeonly imageBuffer dst;
layout(push_constant) uniform P { uint n; } pc;
void main() {
  const uint i = gl_GlobalInvocationID.x;
  if (i < pc.n) imageStore(dst, int(i), texelFetch(src, int(i)));
}
