// TensorFlow Lite model files (.tflite): the subset of the FlatBuffer schema that osop's
// pretrained feature extractors use (MobileNetV2 classifiers, the DeepLabv3 encoder).
//
// Read with the generic, verified table access of Debian's libflatbuffers-dev instead of
// code generated from TensorFlow's schema.fbs: osop reads ~40 fields of 6 tables and ~10
// option tables, the schema is not in Debian, and every access here goes through
// flatbuffers::Verifier first, so a truncated or corrupt file is refused, never read out
// of bounds. Field ids follow schema.fbs (a union takes two ids: its type, its value).
//
// What the file holds is checked when it is read: operator codes osop does not run,
// tensor types, quantizations (per tensor, or per channel along one axis), buffer sizes
// against shapes, tensor and buffer indices. Every refusal is a tflite::Error naming the
// file and the operator or tensor.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace osop::nn::tflite {

struct Error : std::runtime_error {
  using std::runtime_error::runtime_error;
};

enum class TensorType : int { Float32 = 0, Float16 = 1, Int32 = 2, UInt8 = 3, Int64 = 4, Int8 = 9 };
const char* type_name(int type);

struct Quantization {
  std::vector<float> scale;        // one per tensor, or one per channel along `axis`
  std::vector<int64_t> zero_point; // as many as scale (or empty: 0)
  int axis = 0;
  bool empty() const { return scale.empty(); }
};

struct Tensor {
  std::string name;
  std::vector<int> shape;
  int type = 0;          // TensorType
  uint32_t buffer = 0;   // 0: no data (an activation)
  Quantization quant;
  size_t elements() const;
};

// The builtin operators osop runs (values are TFLite's BuiltinOperator codes).
enum class OpCode : int {
  Add = 0,
  AveragePool2d = 1,
  Concatenation = 2,
  Conv2d = 3,
  DepthwiseConv2d = 4,
  Dequantize = 6,
  FullyConnected = 9,
  Logistic = 14,
  MaxPool2d = 17,
  Relu = 19,
  Relu6 = 21,
  Reshape = 22,
  ResizeBilinear = 23,
  Softmax = 25,
  Mean = 40,
  Squeeze = 43,
  ArgMax = 56,
  Quantize = 114,
};
const char* op_name(int code);  // "CONV_2D", ..., "builtin operator 42" when unknown

enum class Padding { Same = 0, Valid = 1 };
// Fused activations (TFLite ActivationFunctionType).
enum class Activation { None = 0, Relu = 1, ReluN1To1 = 2, Relu6 = 3, Tanh = 4, SignBit = 5 };

struct Operator {
  int index = 0;  // position in the subgraph (execution order)
  OpCode code = OpCode::Add;
  std::vector<int> inputs, outputs;  // tensor indices; -1 an absent optional input
  // Options of the operators that have them (defaults as in schema.fbs).
  Padding padding = Padding::Same;
  int stride_w = 1, stride_h = 1, dilation_w = 1, dilation_h = 1;
  int depth_multiplier = 1;
  int filter_w = 1, filter_h = 1;  // pooling window
  Activation activation = Activation::None;
  int axis = 0;                    // concatenation
  bool align_corners = false, half_pixel_centers = false;  // resize
  bool keep_dims = false;          // mean
  float beta = 1.0f;               // softmax
  std::string describe() const;    // "operator 12 (CONV_2D)"
};

struct Model {
  std::string source;       // the file, for messages
  std::string description;
  std::vector<Tensor> tensors;
  std::vector<Operator> ops;
  std::vector<int> inputs, outputs;
  std::vector<std::vector<uint8_t>> buffers;  // buffer 0 is empty by convention

  std::string describe_tensor(int t) const;  // "tensor 7 'name' (1x112x112x32 INT8)"
  bool is_constant(int t) const { return t >= 0 && !buffers[tensors[size_t(t)].buffer].empty(); }
  // A constant tensor's values as real numbers: scale * (q - zero_point), per channel
  // where it has several scales; float32 as stored. Throws naming the tensor when it has
  // no data or a type that cannot be dequantized.
  std::vector<float> dequantized(int t) const;
  // Convolution weights in PyTorch layout: CONV_2D's OHWI -> O x I x KH x KW, and
  // DEPTHWISE_CONV_2D's 1 x KH x KW x C -> C x 1 x KH x KW (dequantized).
  std::vector<float> conv_weights(int t) const;
  std::vector<float> depthwise_weights(int t) const;
  // A constant int32 / int64 tensor's values (shapes, axes, sizes).
  std::vector<int64_t> integers(int t) const;
};

// Reads and checks a .tflite file. Throws Error (missing file, not a TFLite FlatBuffer,
// corrupt tables, unsupported operator / type / quantization, indices out of range).
Model load(const std::string& path);
Model parse(const uint8_t* data, size_t size, const std::string& source);

}  // namespace osop::nn::tflite
