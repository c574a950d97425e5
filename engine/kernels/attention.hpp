// OSOP's pixel-wise attention on the engine (paper eq. 2-4; see shaders/corr/attention.comp):
// pixel_attention turns the per-pixel correlation sums of one level into A in [0, 1]
// (clamped at 0, optionally conditioned on the upsampled last-level attention, zeroed
// below its spatial mean, scaled by its maximum); attend_features applies
// f' = A f - (1 - A) f to a pixels x D feature matrix in place.
#pragma once

#include <cstdint>

#include "kernels/matrix.hpp"
#include "vk/fwd.hpp"

namespace osop {
// raw, last (optional, may be null) and out hold `pixels` floats each.
void pixel_attention(vk::Context& ctx, vk::Recorder& rec, const vk::Buffer& raw, const vk::Buffer* last,
                     const vk::Buffer& out, uint32_t pixels);
void attend_features(vk::Context& ctx, vk::Recorder& rec, const vk::Buffer& attention, const MatrixView& features);

}  // namespace osop
