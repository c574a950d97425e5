// Push constants of gemm/gemm.comp, shared with engine/kernels/gemm.cpp.
// All offsets and leading dimensions are in elements of the bound ranges.
#include "../common/params_macros.h"
OSOP_PARAMS_BEGIN
OSOP_PARAMS(GemmParams) {
  uint M;         // rows of A and C
  uint N;         // columns of C
  uint K;         // reduction length
  uint lda;       // row stride of A (multiple of 4)
  uint ldb;       // row stride of B (multiple of 4)
  uint ldc;       // row stride of C
  uint a_offset;  // first element of A (multiple of 4)
  uint b_offset;  // first element of B (multiple of 4)
  uint c_offset;  // first element of C
  float alpha;
  float beta;     // 0: C is written without being read
}
OSOP_PARAMS_END(GemmParams)
OSOP_PARAMS_FINISH
