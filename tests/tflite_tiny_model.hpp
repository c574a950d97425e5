// A one-operator TFLite model built by hand with FlatBuffers (two 1x4x4x3 tensors, one
// operator), with the fields the reader's refusals are tested on left settable. Used by
// test_tflite and by the fuzzers' seed corpus.
#pragma once

#include <flatbuffers/flatbuffers.h>

#include <cstdint>
#include <functional>
#include <vector>

#include "nn/tflite.hpp"

namespace osop::test {

struct TinyModel {
  int op_code = int(nn::tflite::OpCode::Relu);
  int8_t type = 0;              // of the input tensor
  std::vector<float> scales;    // of the input tensor's quantization
  int input_index = 0;          // the operator's input tensor
  std::vector<uint8_t> bytes() const {
    namespace fb = flatbuffers;
    const auto f = [](int id) { return fb::voffset_t(4 + 2 * id); };
    fb::FlatBufferBuilder b;
    const auto table = [&](const std::function<void()>& fields) {
      const auto start = b.StartTable();
      fields();
      return fb::Offset<fb::Table>(b.EndTable(start));
    };
    std::vector<fb::Offset<fb::Table>> buffers{table([] {})};
    std::vector<fb::Offset<fb::Table>> tensors;
    for (int t = 0; t < 2; ++t) {
      const auto shape = b.CreateVector(std::vector<int32_t>{1, 4, 4, 3});
      const auto name = b.CreateString(t ? "y" : "x");
      fb::Offset<fb::Table> q;
      if (t == 0 && !scales.empty()) {
        const auto sv = b.CreateVector(scales);
        const auto zv = b.CreateVector(std::vector<int64_t>(scales.size(), 0));
        q = table([&] { b.AddOffset(f(2), sv), b.AddOffset(f(3), zv), b.AddElement<int32_t>(f(6), 3, 0); });
      }
      tensors.push_back(table([&] {
        b.AddOffset(f(0), shape), b.AddElement<int8_t>(f(1), t == 0 ? type : 0, 0), b.AddOffset(f(3), name);
        if (!q.IsNull()) b.AddOffset(f(4), q);
      }));
    }
    const auto codes = std::vector<fb::Offset<fb::Table>>{table([&] { b.AddElement<int32_t>(f(3), op_code, 0); })};
    const auto in = b.CreateVector(std::vector<int32_t>{input_index}), out = b.CreateVector(std::vector<int32_t>{1});
    const auto op = table([&] { b.AddOffset(f(1), in), b.AddOffset(f(2), out); });
    const auto tv = b.CreateVector(tensors), ov = b.CreateVector(std::vector<fb::Offset<fb::Table>>{op});
    const auto gin = b.CreateVector(std::vector<int32_t>{0}), gout = b.CreateVector(std::vector<int32_t>{1});
    const auto g = table([&] { b.AddOffset(f(0), tv), b.AddOffset(f(1), gin), b.AddOffset(f(2), gout), b.AddOffset(f(3), ov); });
    const auto cv = b.CreateVector(codes), gv = b.CreateVector(std::vector<fb::Offset<fb::Table>>{g}), bv = b.CreateVector(buffers);
    const auto root = table([&] { b.AddElement<uint32_t>(f(0), 3, 0), b.AddOffset(f(1), cv), b.AddOffset(f(2), gv), b.AddOffset(f(4), bv); });
    b.Finish(root, "TFL3");
    return {b.GetBufferPointer(), b.GetBufferPointer() + b.GetSize()};
  }
};

}  // namespace osop::test
