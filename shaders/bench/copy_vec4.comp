#version 450
// out[i] = in[i] over vec4s: osop-bench's shader copy bandwidth.
// Bindings: 0 = in vec4[n], 1 = out vec4[n]. Grid: n.
layout(local_size_x_id = 0) in;
layout(binding = 0) readonly buffer In { vec4 src[]; };
layout(binding = 1) writeonly buffer Out { vec4 dst[]; };
layout(push_constant) uniform P { uint n; } pc;
void main() {
  const uint i = gl_GlobalInvocationID.x;
  if (i < pc.n) dst[i] = src[i];
}
