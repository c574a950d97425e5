// Output tensors of 16-byte texels (C4HW4 activations: four channels of a pixel), written
// through a storage buffer of 64-bit pairs instead of an rgba32f storage texel buffer.
// Why: llvmpipe (Mesa 22.3) writes a buffer or an image one lane and one 32-bit component
// at a time (a loop over the lanes, each store behind a branch on the lane's mask); with
// 64-bit components the loop runs half as often. The copy shader went from 10.6 to
// 18.5 GB/s (docs/lavapipe.md). The rasterizer's 64-bit depth keys already need
// shaderInt64, so this adds no device requirement. Texel i is bytes 16 i .. 16 i + 15 of
// the binding, exactly as with an rgba32f texel buffer, so the host binds the same span.
#extension GL_ARB_gpu_shader_int64 : require

#define OSOP_TEXEL_OUTPUT(BINDING, NAME) \
  layout(binding = BINDING) writeonly buffer NAME##_texels { u64vec2 NAME[]; }

u64vec2 pack_texel(vec4 v) {
  const uvec4 u = floatBitsToUint(v);
  return u64vec2(packUint2x32(u.xy), packUint2x32(u.zw));
}
