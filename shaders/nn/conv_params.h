// Push constants of nn/conv2d.comp, shared with engine/nn/conv2d.cpp.
#include "../common/params_macros.h"
OSOP_PARAMS_BEGIN
OSOP_PARAMS(ConvParams) {
  uint in_c4;    // input channel quads
  uint in_h;
  uint in_w;
  uint out_c4;   // output channel quads
  uint out_h;
  uint out_w;
  uint kh;
  uint kw;
  uint stride_y;
  uint stride_x;
  int pad_y;
  int pad_x;
  uint dilation_y;
  uint dilation_x;
  uint batch;     // images stacked along the height: in_h, out_h are per image
}
OSOP_PARAMS_END(ConvParams)
OSOP_PARAMS_FINISH
