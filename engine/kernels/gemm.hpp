// GEMM on the engine: C = alpha * A * op(B) + beta * C (row-major, fp32 accumulation).
//   NT (b_transposed): A is M x K, B is N x K — every correlation in osop has this layout.
//   NN:                A is M x K, B is K x N.
// A and B are f32, or both f16 (16-bit storage) where the device supports it; C is f32.
// Operands larger than one binding are split into row blocks (C and A by rows, B by rows
// for NT and by k-blocks with accumulation for NN), each block one dispatch.
#pragma once

#include <cstdint>

#include "kernels/matrix.hpp"
#include "vk/fwd.hpp"

namespace osop {

struct GemmConfig {
  uint32_t workgroup = 0;  // invocations along x (0: the device's tuned tile, vk/tile_store.hpp)
  uint32_t tm = 0;         // rows per invocation
  uint32_t tn = 0;         // column slots per invocation
};

// The built-in configuration for a device and layout (what gemm() uses when cfg is zero
// and the device has no tuned tiles).
GemmConfig default_gemm_config(const vk::Context& ctx, bool b_transposed);

void gemm(vk::Context& ctx, vk::Recorder& rec, const MatrixView& a, const MatrixView& b,
          const MatrixView& c, bool b_transposed, float alpha = 1.0f, float beta = 0.0f,
          GemmConfig cfg = {});

}  // namespace osop
