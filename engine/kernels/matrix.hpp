// MatrixView: a row-major matrix inside a Buffer, as the kernels take it. Shapes are
// checked at every kernel entry; a mismatch throws osop::vk::Error naming both shapes.
// Ranges larger than one binding (maxStorageBufferRange) are split by the kernels using
// bind_rows(), which also keeps binding offsets aligned.
#pragma once

#include <cstdint>
#include <string>

#include "vk/buffer.hpp"

namespace osop {

enum class DType { F32, F16 };
inline uint32_t dtype_size(DType t) { return t == DType::F32 ? 4 : 2; }
inline const char* dtype_name(DType t) { return t == DType::F32 ? "f32" : "f16"; }

struct MatrixView {
  const vk::Buffer* buffer = nullptr;
  uint64_t offset = 0;  // elements from the start of the buffer
  uint32_t rows = 0;
  uint32_t cols = 0;
  uint32_t ld = 0;      // row stride in elements (>= cols)
  DType dtype = DType::F32;

  uint64_t end_element() const { return rows ? offset + uint64_t(rows - 1) * ld + cols : offset; }
  std::string shape() const;  // "1200x256 f32 (ld 256)"
  void check(const char* what) const;  // fits its buffer, ld >= cols
};

// A matrix over a whole buffer: rows x cols with the given stride (default: cols).
MatrixView matrix(const vk::Buffer& b, uint32_t rows, uint32_t cols, uint32_t ld = 0,
                  DType t = DType::F32, uint64_t offset = 0);

// Smallest stride >= cols that is a multiple of 4 elements, as the vec4 kernels need.
inline uint32_t padded_ld(uint32_t cols) { return (cols + 3) / 4 * 4; }

// The binding for rows [r0, r1) of m: an aligned span and the element offset of row r0
// inside it.
struct RowBinding {
  vk::BufferSpan span;
  uint32_t element_offset;
};
RowBinding bind_rows(const MatrixView& m, uint32_t r0, uint32_t r1, uint64_t alignment);

// How many rows of m fit one binding of `range` bytes (at least 1, else throws).
uint32_t rows_per_binding(const MatrixView& m, uint64_t range, uint64_t alignment);

}  // namespace osop
