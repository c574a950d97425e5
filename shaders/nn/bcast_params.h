// Push constants of nn/eltwise_bcast.comp, shared with engine/nn/ops.cpp.
#include "../common/params_macros.h"
OSOP_PARAMS_BEGIN
OSOP_PARAMS(BcastParams) {
  uint n;             // output elements
  uint d1;            // output dims 1..3 of a right-aligned 4-D shape (d0 = n / (d1 d2 d3))
  uint d2;
  uint d3;
  uint a0;            // element strides of a per output dim; 0 where a broadcasts
  uint a1;
  uint a2;
  uint a3;
  uint b0;            // the same for b
  uint b1;
  uint b2;
  uint b3;
  float modulo;       // results wrapped into [0, modulo) (integer tensors), 0 = none
}
OSOP_PARAMS_END(BcastParams)
OSOP_PARAMS_FINISH
