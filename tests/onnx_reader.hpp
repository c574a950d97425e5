// A minimal reader of ONNX files for the conformance test: the protobuf wire format
// decoded by hand (no protobuf dependency) for the fields the node tests use —
// ModelProto.opset_import, GraphProto.node / initializer, NodeProto (op_type, inputs,
// outputs, attributes) and TensorProto (dims, data_type, raw_data / float_data /
// int64_data / int32_data).
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace osop::test::onnx {

struct Tensor {
  std::string name;
  std::vector<int64_t> dims;
  int data_type = 0;          // 1 float, 2 uint8, 3 int8, 6 int32, 7 int64, 9 bool, 10 float16, 11 double
  std::vector<double> values; // converted
  size_t numel() const {
    size_t n = 1;
    for (auto d : dims) n *= size_t(d);
    return n;
  }
};

struct Attribute {
  std::string name;
  int type = 0;  // 1 float, 2 int, 3 string, 4 tensor, 6 floats, 7 ints, 8 strings
  double f = 0;
  int64_t i = 0;
  std::string s;
  std::vector<double> floats;
  std::vector<int64_t> ints;
};

struct Node {
  std::string op_type, domain;
  std::vector<std::string> inputs, outputs;
  std::map<std::string, Attribute> attributes;
  bool has(const std::string& a) const { return attributes.count(a) > 0; }
  int64_t i(const std::string& a, int64_t def) const { return has(a) ? attributes.at(a).i : def; }
  double f(const std::string& a, double def) const { return has(a) ? attributes.at(a).f : def; }
  std::string s(const std::string& a, const std::string& def) const { return has(a) ? attributes.at(a).s : def; }
  std::vector<int64_t> ints(const std::string& a) const { return has(a) ? attributes.at(a).ints : std::vector<int64_t>{}; }
};

struct Model {
  int64_t opset = 0;  // of the default domain
  std::vector<Node> nodes;
  std::vector<Tensor> initializers;
};

Model read_model(const std::string& path);
Tensor read_tensor(const std::string& path);

}  // namespace osop::test::onnx
