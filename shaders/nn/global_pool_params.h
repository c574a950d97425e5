// Push constants of nn/global_avg_pool.comp, shared with engine/nn/ops.cpp.
#include "../common/params_macros.h"
OSOP_PARAMS_BEGIN
OSOP_PARAMS(GlobalPoolParams) {
  uint c4;      // channel quads
  uint pixels;  // h * w of the input
}
OSOP_PARAMS_END(GlobalPoolParams)
OSOP_PARAMS_FINISH
