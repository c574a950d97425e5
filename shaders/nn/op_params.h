// Push constants of the per-texel operators (nn/eltwise, nn/pool2d, nn/resize,
// nn/global_avg_pool), shared with engine/nn/ops.cpp. Tensors are C4HW4 (nn/tensor.hpp).
#include "../common/params_macros.h"
OSOP_PARAMS_BEGIN
OSOP_PARAMS(OpParams) {
  uint c4;       // channel quads (same for input and output)
  uint in_h;
  uint in_w;
  uint out_h;
  uint out_w;
  uint kh;       // pool window
  uint kw;
  uint stride_y;
  uint stride_x;
  int pad_y;
  int pad_x;
  uint mode;     // resize coordinates: 0 half_pixel, 1 align_corners, 2 asymmetric
  int pad_y_end; // pool: bottom / right padding (pad_y, pad_x are top / left)
  int pad_x_end;
  uint dil_y;    // pool: window dilation
  uint dil_x;
  uint flags;    // pool: 1 count_include_pad, 2 column-major indices; argmax: 1 last of ties
  float modulo;  // eltwise: results wrapped into [0, modulo) (integer tensors), 0 = none
}
OSOP_PARAMS_END(OpParams)
OSOP_PARAMS_FINISH
