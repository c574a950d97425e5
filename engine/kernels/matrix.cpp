#include "kernels/matrix.hpp"

#include <algorithm>
#include <sstream>

#include "vk/error.hpp"

namespace osop {

std::string MatrixView::shape() const {
  std::ostringstream os;
  os << rows << "x" << cols << " " << dtype_name(dtype);
  if (ld != cols) os << " (ld " << ld << ")";
  return os.str();
}

void MatrixView::check(const char* what) const {
  if (!buffer || !buffer->valid()) throw vk::Error(std::string(what) + ": no buffer");
  if (ld < cols)
    throw vk::Error(std::string(what) + ": row stride " + std::to_string(ld) +
                    " is smaller than the " + std::to_string(cols) + " columns");
  if (end_element() * dtype_size(dtype) > buffer->size())
    throw vk::Error(std::string(what) + " " + shape() + " at element " + std::to_string(offset) +
                    " does not fit buffer '" + buffer->name() + "' of " +
                    std::to_string(buffer->size()) + " bytes");
}

MatrixView matrix(const vk::Buffer& b, uint32_t rows, uint32_t cols, uint32_t ld, DType t,
                  uint64_t offset) {
  MatrixView m{&b, offset, rows, cols, ld ? ld : cols, t};
  m.check("matrix");
  return m;
}

RowBinding bind_rows(const MatrixView& m, uint32_t r0, uint32_t r1, uint64_t alignment) {
  const uint64_t es = dtype_size(m.dtype);
  const uint64_t first = (m.offset + uint64_t(r0) * m.ld) * es;
  const uint64_t last = (m.offset + uint64_t(r1 - 1) * m.ld + m.cols) * es;
  const uint64_t start = first / alignment * alignment;
  // Round the end up to 16 bytes so vec4 views cover the last row's tail.
  const uint64_t end = std::min<uint64_t>((last + 15) / 16 * 16, m.buffer->size());
  return {m.buffer->span(start, end - start), static_cast<uint32_t>((first - start) / es)};
}

uint32_t rows_per_binding(const MatrixView& m, uint64_t range, uint64_t alignment) {
  const uint64_t es = dtype_size(m.dtype);
  const uint64_t row_bytes = uint64_t(m.ld) * es;
  // Worst case: alignment slack before the first row, 16 bytes of tail after the last.
  const uint64_t usable = range > alignment + 16 ? range - alignment - 16 : 0;
  const uint64_t n = usable >= uint64_t(m.cols) * es ? (usable - uint64_t(m.cols) * es) / row_bytes + 1 : 0;
  if (n == 0)
    throw vk::Error("one row of " + m.shape() + " exceeds the bindable range of " +
                    std::to_string(range) + " bytes");
  return static_cast<uint32_t>(std::min<uint64_t>(n, m.rows ? m.rows : 1));
}

}  // namespace osop
