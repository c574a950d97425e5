// Push constants of nn/channel_ops.comp (softmax, argmax, concat along channels), shared with
// engine/nn/ops.cpp.
#include "../common/params_macros.h"
OSOP_PARAMS_BEGIN
OSOP_PARAMS(ChannelOpsParams) {
  uint c4;          // channel quads of the output (softmax, concat)
  uint pixels;      // h * w
  uint channels;    // softmax, argmax: the input's real channel count; concat: a's
  uint channels_b;  // concat: b's channel count
  uint flags;       // argmax: 1 = the last of ties
}
OSOP_PARAMS_END(ChannelOpsParams)
OSOP_PARAMS_FINISH
