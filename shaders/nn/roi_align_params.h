// Push constants of nn/roi_align.comp, shared with engine/nn/ops.cpp.
#include "../common/params_macros.h"
OSOP_PARAMS_BEGIN
OSOP_PARAMS(RoiAlignParams) {
  uint c4;
  uint in_h;
  uint in_w;
  uint out_h;
  uint out_w;
  uint grid_h;   // samples per bin (sampling ratio), >= 1
  uint grid_w;
  uint max_mode; // 0 average, 1 max of the samples
  float x0;      // region start and size in input pixels (after the coordinate offset)
  float y0;
  float w;
  float h;
}
OSOP_PARAMS_END(RoiAlignParams)
OSOP_PARAMS_FINISH
