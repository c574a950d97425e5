// Push constants of nn/resize.comp, shared with engine/nn/ops.cpp.
#include "../common/params_macros.h"
OSOP_PARAMS_BEGIN
OSOP_PARAMS(ResizeParams) {
  uint c4;
  uint in_h;
  uint in_w;
  uint out_h;
  uint out_w;
  uint coord;    // 0 half_pixel, 1 align_corners, 2 asymmetric, 3 pytorch_half_pixel, 4 tf_half_pixel_for_nn,
                 // 5 tf_crop_and_resize
  uint nearest;  // 0 round_prefer_floor, 1 round_prefer_ceil, 2 floor, 3 ceil
  float scale_y; // output / input as ONNX uses it (the given scale, or out / in)
  float scale_x;
  float cubic_a;        // cubic: the kernel's A (ONNX cubic_coeff_a)
  uint exclude_outside; // cubic: taps outside the image get weight 0, the rest renormalised
  float roi_y0;         // tf_crop_and_resize: the region, normalised [0, 1] coordinates
  float roi_x0;
  float roi_y1;
  float roi_x1;
  float extrapolation;  // tf_crop_and_resize: the value outside the image
}
OSOP_PARAMS_END(ResizeParams)
OSOP_PARAMS_FINISH
