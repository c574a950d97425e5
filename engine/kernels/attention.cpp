#include "kernels/attention.hpp"

#include <string>

#include "shaders/corr/attention_params.h"
#include "vk/context.hpp"
#include "vk/error.hpp"
#include "vk/kernel.hpp"
#include "vk/recorder.hpp"
#include "vk/shader_table.hpp"

namespace osop {

void pixel_attention(vk::Context& ctx, vk::Recorder& rec, const vk::Buffer& raw, const vk::Buffer* last,
                     const vk::Buffer& out, uint32_t pixels) {
  const uint64_t bytes = uint64_t(pixels) * 4;
  if (pixels == 0 || raw.size() < bytes || out.size() < bytes || (last && last->size() < bytes))
    throw vk::Error("pixel_attention: buffers must hold " + std::to_string(pixels) + " floats");
  if (bytes > ctx.caps().max_storage_buffer_range) throw vk::Error("pixel_attention: too many pixels for one binding");
  vk::Kernel& k = ctx.kernels().get(vk::shaders::attention, {{vk::shaders::Attention::local_size_x, 64}});
  shader::AttentionParams p{pixels, last ? 1u : 0u, 0, 0};
  rec.dispatch(k, {raw.span(0, bytes), (last ? *last : raw).span(0, bytes), out.span(0, bytes)}, p, {64, 1, 1},
               "attention");
}

void attend_features(vk::Context& ctx, vk::Recorder& rec, const vk::Buffer& attention, const MatrixView& f) {
  f.check("attend_features");
  if (f.dtype != DType::F32 || f.offset != 0) throw vk::Error("attend_features: features must be f32 at offset 0, got " + f.shape());
  if (attention.size() < uint64_t(f.rows) * 4)
    throw vk::Error("attend_features: the attention holds fewer than " + std::to_string(f.rows) + " pixels");
  const uint64_t fbytes = f.end_element() * 4;
  if (fbytes > ctx.caps().max_storage_buffer_range) throw vk::Error("attend_features: features exceed one binding");
  vk::Kernel& k = ctx.kernels().get(vk::shaders::attend, {{vk::shaders::Attend::local_size_x, 64}});
  shader::AttentionParams p{f.rows, 0, f.cols, f.ld};
  rec.dispatch(k, {attention.span(0, uint64_t(f.rows) * 4), f.buffer->span(0, fbytes)}, p, {f.cols, f.rows, 1}, "attend");
}

}  // namespace osop
