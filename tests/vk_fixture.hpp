// Shared test support: one Context per test process (validation on when OSOP_VALIDATION=1,
// which ctest sets), a fixture that fails a test on any validation message it caused, and
// helpers for random matrices and error measures against double references.
#pragma once

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <cstdint>
#include <random>

#include "nn/conv2d.hpp"
#include "vk/buffer.hpp"
#include "vk/context.hpp"
#include "vk/scheduler.hpp"

namespace osop::test {

using MatF = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using MatD = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

vk::Context& context();

class VkTest : public ::testing::Test {
 protected:
  void SetUp() override;
  void TearDown() override;
  vk::Context& ctx() { return context(); }
  vk::Scheduler& sched() { return *sched_; }

 private:
  uint64_t messages_before_ = 0;
  std::unique_ptr<vk::Scheduler> sched_;
};

MatF random_matrix(int rows, int cols, uint32_t seed, float lo = -1.f, float hi = 1.f);

// Normwise relative error max|got - want| / max|want| (want computed in double).
struct ErrorStats {
  double max_abs = 0;
  double max_rel = 0;   // max_abs / max|want|
  double mean_abs = 0;
};
ErrorStats compare(const MatF& got, const MatD& want);

// Upload a matrix with row stride ld (>= cols; padding filled with NaN) into a new buffer.
vk::Buffer upload(vk::Context& ctx, vk::Scheduler& s, const MatF& m, uint32_t ld = 0,
                  size_t extra_bytes = 0);
MatF download(vk::Scheduler& s, const vk::Buffer& b, int rows, int cols, uint32_t ld = 0);

// y = conv(x) accumulated in double for any nn::ConvShape (padding as ConvShape::pads
// gives it, groups, every fused activation): x is C x H x W, weights out_c x in_c/groups x
// kh x kw, bias out_c or empty; y is out_c x out_h x out_w.
std::vector<double> conv_reference(const std::vector<float>& x, int c, int h, int w, const nn::ConvShape& s,
                                   const std::vector<float>& weights, const std::vector<float>& bias);

}  // namespace osop::test
