// Push constants of nn/to_rows.comp and nn/from_rows.comp, shared with engine/nn/ops.cpp.
#include "../common/params_macros.h"
OSOP_PARAMS_BEGIN
OSOP_PARAMS(RowsParams) {
  uint c4;        // channel quads of the tensor
  uint pixels;    // h * w
  uint channels;  // its real channel count
  uint ld;        // row stride of the matrix (>= channels)
}
OSOP_PARAMS_END(RowsParams)
OSOP_PARAMS_FINISH
