#include "kernels/pearson.hpp"

#include <algorithm>

#include "shaders/corr/pearson_params.h"
#include "vk/context.hpp"
#include "vk/error.hpp"
#include "vk/kernel.hpp"
#include "vk/recorder.hpp"
#include "vk/shader_table.hpp"

namespace osop {

void pearson_normalize(vk::Context& ctx, vk::Recorder& rec, const MatrixView& in,
                       const MatrixView& out) {
  in.check("pearson_normalize input");
  out.check("pearson_normalize output");
  if (in.rows != out.rows || in.cols != out.cols)
    throw vk::Error("pearson_normalize: input is " + in.shape() + " but output is " + out.shape());
  if (in.dtype != DType::F32)
    throw vk::Error("pearson_normalize: input must be f32, got " + in.shape());
  if (out.dtype == DType::F16 && !ctx.caps().storage_buffer_16bit)
    throw vk::Error("pearson_normalize: f16 output needs 16-bit storage on '" +
                    ctx.caps().device_name + "'");
  if (in.rows == 0 || in.cols == 0) return;
  // The output rows are written up to ld (zero padding): they must fit the buffer.
  const uint64_t out_end = out.offset + uint64_t(out.rows) * out.ld;
  if (out_end * dtype_size(out.dtype) > out.buffer->size())
    throw vk::Error("pearson_normalize: output " + out.shape() +
                    " with its padding does not fit buffer '" + out.buffer->name() + "'");
  MatrixView out_full = out;
  out_full.cols = out.ld;  // the kernel writes the padding too

  vk::Kernel& kernel = ctx.kernels().get(
      out.dtype == DType::F16 ? vk::shaders::pearson_norm_f16 : vk::shaders::pearson_norm_f32, {{vk::shaders::PearsonNorm::local_size_x, 64}});
  const uint64_t range = ctx.caps().bindable_range();
  const uint64_t align = ctx.caps().min_storage_buffer_offset_alignment;
  const uint32_t rb = std::min({rows_per_binding(in, range, align),
                                rows_per_binding(out_full, range, align),
                                ctx.caps().max_workgroup_count[0] * 64u});
  for (uint32_t r0 = 0; r0 < in.rows; r0 += rb) {
    const uint32_t r1 = std::min(in.rows, r0 + rb);
    const RowBinding ib = bind_rows(in, r0, r1, align);
    const RowBinding ob = bind_rows(out_full, r0, r1, align);
    shader::PearsonParams p{r1 - r0, in.cols, in.ld, out.ld, ib.element_offset, ob.element_offset};
    rec.dispatch(kernel, {ib.span, ob.span}, p, {r1 - r0, 1, 1}, "pearson_norm");
  }
}

}  // namespace osop
