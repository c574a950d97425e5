#include "kernels/correlation.hpp"

#include "kernels/gemm.hpp"
#include "kernels/pearson.hpp"
#include "vk/context.hpp"
#include "vk/error.hpp"
#include "vk/recorder.hpp"

namespace osop {

Correlator::Correlator(vk::Context& ctx, DType storage) : ctx_(ctx), storage_(storage) {
  if (storage == DType::F16 && !ctx.caps().storage_buffer_16bit)
    throw vk::Error("Correlator: f16 storage needs 16-bit storage on '" + ctx.caps().device_name +
                    "'");
}

MatrixView Correlator::normalized_templates() const {
  return {&templates_, 0, n_, d_, padded_ld(d_), storage_};
}

void Correlator::set_templates(vk::Recorder& rec, const MatrixView& t) {
  t.check("Correlator templates");
  n_ = t.rows;
  d_ = t.cols;
  const uint64_t bytes = uint64_t(n_) * padded_ld(d_) * dtype_size(storage_);
  if (!templates_.valid() || templates_.size() < bytes)
    templates_ = vk::Buffer(ctx_, std::max<uint64_t>(bytes, 16), vk::MemoryUsage::Device,
                            "correlator templates");
  pearson_normalize(ctx_, rec, t, normalized_templates());
}

void Correlator::correlate(vk::Recorder& rec, const MatrixView& f, const MatrixView& out) {
  f.check("Correlator features");
  if (!n_) throw vk::Error("Correlator::correlate called before set_templates");
  if (f.cols != d_)
    throw vk::Error("Correlator: features are " + f.shape() + " but templates are " +
                    std::to_string(n_) + "x" + std::to_string(d_) + ": feature lengths differ");
  const uint64_t bytes = uint64_t(f.rows) * padded_ld(d_) * dtype_size(storage_);
  if (!features_.valid() || features_.size() < bytes)
    features_ = vk::Buffer(ctx_, std::max<uint64_t>(bytes, 16), vk::MemoryUsage::Device,
                           "correlator features");
  const MatrixView fn{&features_, 0, f.rows, d_, padded_ld(d_), storage_};
  pearson_normalize(ctx_, rec, f, fn);
  gemm(ctx_, rec, fn, normalized_templates(), out, /*b_transposed=*/true);
}

}  // namespace osop
