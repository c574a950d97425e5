#version 450
// ROI align (crop and resize of an image region, as ONNX RoiAlign / Detectron): output bin
// (py, px) averages (or takes the max of) grid_h x grid_w bilinear samples spread evenly
// over its share of the region; samples more than one pixel outside the input count as 0.
// Bindings: 0 x (RGBA32F texels), 1 y (texels, texel_store.glsl). Grid: x = out_h*out_w, y = c4.
#extension GL_GOOGLE_include_directive : require
#include "texel_store.glsl"
layout(local_size_x_id = 0) in;
layout(binding = 0) uniform samplerBuffer X;
OSOP_TEXEL_OUTPUT(1, Y);
#include "roi_align_params.h"

vec4 bilinear(int c, float y, float x) {
  const float H = float(pc.in_h), W = float(pc.in_w);
  if (y < -1.0 || y > H || x < -1.0 || x > W) return vec4(0.0);
  y = max(y, 0.0);
  x = max(x, 0.0);
  int y0 = int(y), x0 = int(x), y1, x1;
  if (y0 >= int(pc.in_h) - 1) { y0 = y1 = int(pc.in_h) - 1; y = float(y0); } else { y1 = y0 + 1; }
  if (x0 >= int(pc.in_w) - 1) { x0 = x1 = int(pc.in_w) - 1; x = float(x0); } else { x1 = x0 + 1; }
  const float ly = y - float(y0), lx = x - float(x0);
  const int base = c * int(pc.in_h * pc.in_w);
  const vec4 a = texelFetch(X, base + y0 * int(pc.in_w) + x0), b = texelFetch(X, base + y0 * int(pc.in_w) + x1);
  const vec4 d = texelFetch(X, base + y1 * int(pc.in_w) + x0), e = texelFetch(X, base + y1 * int(pc.in_w) + x1);
  return (1.0 - ly) * ((1.0 - lx) * a + lx * b) + ly * ((1.0 - lx) * d + lx * e);
}

void main() {
  const uint p = gl_GlobalInvocationID.x, c = gl_GlobalInvocationID.y;
  if (p >= pc.out_h * pc.out_w || c >= pc.c4) return;
  const uint py = p / pc.out_w, px = p % pc.out_w;
  const float bh = pc.h / float(pc.out_h), bw = pc.w / float(pc.out_w);
  vec4 acc = pc.max_mode != 0u ? vec4(-3.4e38) : vec4(0.0);
  for (uint iy = 0u; iy < pc.grid_h; ++iy) {
    const float y = pc.y0 + float(py) * bh + (float(iy) + 0.5) * bh / float(pc.grid_h);
    for (uint ix = 0u; ix < pc.grid_w; ++ix) {
      const float x = pc.x0 + float(px) * bw + (float(ix) + 0.5) * bw / float(pc.grid_w);
      const vec4 v = bilinear(int(c), y, x);
      acc = pc.max_mode != 0u ? max(acc, v) : acc + v;
    }
  }
  Y[int(c * pc.out_h * pc.out_w + p)] = pack_texel(pc.max_mode != 0u ? acc : acc / float(pc.grid_h * pc.grid_w));
}
