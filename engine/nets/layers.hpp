// Building blocks shared by the engine's networks: a convolution of the architecture
// (nets/arch.hpp) with its trained weights, and the normalised network input.
#pragma once

#include <memory>

#include "io/image.hpp"
#include "nets/arch.hpp"
#include "nn/conv2d.hpp"
#include "nn/safetensors.hpp"
#include "nn/tensor.hpp"
#include "vk/fwd.hpp"

namespace osop::nets {

// The layer `spec` with "<prefix><name>.weight" / ".bias" from `w` (shapes checked, the
// tensor named on error); fused ReLU as the spec says, or a sigmoid when asked.
std::unique_ptr<nn::Conv2d> load_conv(vk::Context& ctx, vk::Scheduler& sched, const ConvSpec& spec, const nn::WeightFile& w,
                                      bool sigmoid = false, const std::string& prefix = "");

// RGB (or RGBA: alpha ignored) 8-bit image -> (x / 255 - mean) / std as CHW floats.
std::vector<float> normalized_chw(const Image8& img);
// The same from a CHW float image already in [0, 255].
std::vector<float> normalized_chw(const std::vector<float>& chw255);
// Uploads CHW floats into a C4HW4 tensor of the matching shape.
void upload_chw(vk::Scheduler& sched, const std::vector<float>& chw, const nn::Tensor& t);
// Downloads a tensor as CHW floats.
std::vector<float> download_chw(vk::Scheduler& sched, const nn::Tensor& t);

}  // namespace osop::nets
