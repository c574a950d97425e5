// Push constants of corr/attention.comp and corr/attend.comp, shared with
// engine/kernels/attention.cpp.
#include "../common/params_macros.h"
OSOP_PARAMS_BEGIN
OSOP_PARAMS(AttentionParams) {
  uint pixels;       // h * w of this level
  uint conditioned;  // 1: multiply by the (already upsampled) last-level attention
  uint dim;          // attend: feature channels
  uint ld;           // attend: feature row stride (elements)
}
OSOP_PARAMS_END(AttentionParams)
OSOP_PARAMS_FINISH
