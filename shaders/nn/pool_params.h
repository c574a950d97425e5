// Push constants of nn/pool2d.comp, shared with engine/nn/ops.cpp. Tensors are C4HW4.
#include "../common/params_macros.h"
OSOP_PARAMS_BEGIN
OSOP_PARAMS(PoolParams) {
  uint c4;       // channel quads (same for input and output)
  uint in_h;
  uint in_w;
  uint out_h;
  uint out_w;
  uint kh;       // window
  uint kw;
  uint stride_y;
  uint stride_x;
  int pad_y;     // top / left padding
  int pad_x;
  int pad_y_end; // bottom / right padding
  int pad_x_end;
  uint dil_y;    // window dilation
  uint dil_x;
  uint flags;    // 1 count_include_pad, 2 column-major indices
}
OSOP_PARAMS_END(PoolParams)
OSOP_PARAMS_FINISH
