// Push constants of nn/resize.comp, shared with engine/nn/ops.cpp.
#include "../common/params_macros.h"
OSOP_PARAMS_BEGIN
OSOP_PARAMS(ResizeParams) {
  uint c4;
  uint in_h;
  uint in_w;
  uint out_h;
  uint out_w;
  uint coord;    // 0 half_pixel, 1 align_corners, 2 asymmetric, 3 pytorch_half_pixel, 4 tf_half_pixel_for_nn
  uint nearest;  // 0 round_prefer_floor, 1 round_prefer_ceil, 2 floor, 3 ceil
  float scale_y; // output / input as ONNX uses it (the given scale, or out / in)
  float scale_x;
}
OSOP_PARAMS_END(ResizeParams)
OSOP_PARAMS_FINISH
