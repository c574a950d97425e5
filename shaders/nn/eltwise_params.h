// Push constants of nn/eltwise.comp (a OP b, activations), shared with engine/nn/ops.cpp.
// Tensors are C4HW4 (nn/tensor.hpp).
#include "../common/params_macros.h"
OSOP_PARAMS_BEGIN
OSOP_PARAMS(EltwiseParams) {
  uint c4;      // channel quads
  uint pixels;  // h * w
}
OSOP_PARAMS_END(EltwiseParams)
OSOP_PARAMS_FINISH
