// Push constants of corr/pearson_norm.comp, shared with engine/kernels/pearson.cpp.
#include "../common/params_macros.h"
OSOP_PARAMS_BEGIN
OSOP_PARAMS(PearsonParams) {
  uint rows;        // number of feature vectors
  uint dim;         // length of each vector
  uint ld_in;       // row stride of the input, elements
  uint ld_out;      // row stride of the output (>= dim; columns dim..ld_out-1 are zeroed)
  uint in_offset;   // first element of the input
  uint out_offset;  // first element of the output
}
OSOP_PARAMS_END(PearsonParams)
OSOP_PARAMS_FINISH
