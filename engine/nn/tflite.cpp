#include "nn/tflite.hpp"

#include <flatbuffers/flatbuffers.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>

namespace osop::nn::tflite {
namespace {

namespace fb = flatbuffers;
constexpr fb::voffset_t field(int id) { return fb::voffset_t(4 + 2 * id); }

// Field ids of schema.fbs (TensorFlow 2.x).
namespace model_f { enum { version, operator_codes, subgraphs, description, buffers }; }
namespace opcode_f { enum { deprecated_builtin_code, custom_code, version, builtin_code }; }
namespace subgraph_f { enum { tensors, inputs, outputs, operators, name }; }
namespace tensor_f { enum { shape, type, buffer, name, quantization, is_variable, sparsity }; }
namespace quant_f { enum { min, max, scale, zero_point, details_type, details, quantized_dimension }; }
namespace operator_f { enum { opcode_index, inputs, outputs, builtin_options_type, builtin_options, custom_options }; }
namespace buffer_f { enum { data, offset, size }; }

// A table whose vtable was verified; fields are verified before they are read. Balances
// the verifier's depth count when it goes out of scope.
class Table {
 public:
  Table(fb::Verifier& v, const fb::Table* t, std::string what) : v_(v), t_(t), what_(std::move(what)) {
    if (!t_ || !t_->VerifyTableStart(v_)) throw Error(what_ + ": corrupt table (outside the file or a bad vtable)");
  }
  ~Table() { v_.EndTable(); }
  Table(const Table&) = delete;
  Table& operator=(const Table&) = delete;

  template <class T>
  T scalar(int id, T def) const {
    if (!t_->VerifyField<T>(v_, field(id), sizeof(T))) throw Error(what_ + ": field " + std::to_string(id) + " lies outside the file");
    return t_->GetField<T>(field(id), def);
  }
  bool has(int id) const { return t_->CheckField(field(id)); }
  template <class T>
  const fb::Vector<T>* vector(int id) const {
    if (!t_->VerifyOffset(v_, field(id))) throw Error(what_ + ": field " + std::to_string(id) + " points outside the file");
    const auto* vec = t_->GetPointer<const fb::Vector<T>*>(field(id));
    if (vec && !v_.VerifyVector(vec)) throw Error(what_ + ": vector field " + std::to_string(id) + " runs past the end of the file");
    return vec;
  }
  std::string string(int id) const {
    if (!t_->VerifyOffset(v_, field(id))) throw Error(what_ + ": field " + std::to_string(id) + " points outside the file");
    const auto* s = t_->GetPointer<const fb::String*>(field(id));
    if (!s) return {};
    if (!v_.VerifyString(s)) throw Error(what_ + ": string field " + std::to_string(id) + " runs past the end of the file");
    return std::string(s->c_str(), s->size());
  }
  const fb::Table* table(int id) const {
    if (!t_->VerifyOffset(v_, field(id))) throw Error(what_ + ": field " + std::to_string(id) + " points outside the file");
    return t_->GetPointer<const fb::Table*>(field(id));
  }
  const std::string& what() const { return what_; }

 private:
  fb::Verifier& v_;
  const fb::Table* t_;
  std::string what_;
};

// Copied byte-wise: the verifier checks the alignment of a vector's length, not of its
// elements, so in a hostile file an int64 vector may start at 4 mod 8, where a typed load
// is undefined behaviour (found by fuzz_tflite).
template <class T>
std::vector<T> to_vector(const fb::Vector<T>* v) {
  std::vector<T> out;
  if (!v || v->size() == 0) return out;
  out.resize(v->size());
  std::memcpy(out.data(), v->Data(), out.size() * sizeof(T));
  for (T& x : out) x = fb::EndianScalar(x);
  return out;
}

size_t type_size(int type) {
  switch (TensorType(type)) {
    case TensorType::Float32: case TensorType::Int32: return 4;
    case TensorType::Float16: return 2;
    case TensorType::UInt8: case TensorType::Int8: return 1;
    case TensorType::Int64: return 8;
  }
  return 0;
}

void read_options(fb::Verifier& v, const Table& op_table, Operator& op, const std::string& what) {
  const fb::Table* opt = op_table.table(operator_f::builtin_options);
  // The option table each operator osop runs carries (schema.fbs BuiltinOptions); an
  // absent table means every option has its default.
  if (!opt) return;
  Table o(v, opt, what + " options");
  const auto padding = [&](int id) {
    const int8_t p = o.scalar<int8_t>(id, 0);
    if (p != 0 && p != 1) throw Error(what + ": unknown padding " + std::to_string(p));
    return Padding(p);
  };
  const auto activation = [&](int id) {
    const int8_t a = o.scalar<int8_t>(id, 0);
    if (a < 0 || a > 5) throw Error(what + ": unknown fused activation " + std::to_string(a));
    return Activation(a);
  };
  switch (op.code) {
    case OpCode::Conv2d:  // padding, stride_w, stride_h, fused_activation_function, dilation_w, dilation_h
      op.padding = padding(0), op.stride_w = o.scalar<int32_t>(1, 1), op.stride_h = o.scalar<int32_t>(2, 1);
      op.activation = activation(3), op.dilation_w = o.scalar<int32_t>(4, 1), op.dilation_h = o.scalar<int32_t>(5, 1);
      break;
    case OpCode::DepthwiseConv2d:  // padding, stride_w, stride_h, depth_multiplier, activation, dilation_w, dilation_h
      op.padding = padding(0), op.stride_w = o.scalar<int32_t>(1, 1), op.stride_h = o.scalar<int32_t>(2, 1);
      op.depth_multiplier = o.scalar<int32_t>(3, 0), op.activation = activation(4);
      op.dilation_w = o.scalar<int32_t>(5, 1), op.dilation_h = o.scalar<int32_t>(6, 1);
      break;
    case OpCode::AveragePool2d:
    case OpCode::MaxPool2d:  // padding, stride_w, stride_h, filter_width, filter_height, activation
      op.padding = padding(0), op.stride_w = o.scalar<int32_t>(1, 0), op.stride_h = o.scalar<int32_t>(2, 0);
      op.filter_w = o.scalar<int32_t>(3, 0), op.filter_h = o.scalar<int32_t>(4, 0), op.activation = activation(5);
      break;
    case OpCode::FullyConnected:  // fused_activation_function, weights_format, keep_num_dims
      op.activation = activation(0);
      if (o.scalar<int8_t>(1, 0) != 0) throw Error(what + ": shuffled fully-connected weights are not supported");
      break;
    case OpCode::Softmax: op.beta = o.scalar<float>(0, 1.0f); break;
    case OpCode::Concatenation: op.axis = o.scalar<int32_t>(0, 0), op.activation = activation(1); break;
    case OpCode::Add: op.activation = activation(0); break;
    case OpCode::ResizeBilinear:  // new_height, new_width (deprecated), align_corners, half_pixel_centers
      op.align_corners = o.scalar<uint8_t>(2, 0) != 0, op.half_pixel_centers = o.scalar<uint8_t>(3, 0) != 0;
      break;
    case OpCode::Mean: op.keep_dims = o.scalar<uint8_t>(0, 0) != 0; break;
    default: break;  // reshape's new_shape duplicates its output shape; others have none osop uses
  }
}

// How many inputs (at least, at most) and outputs each operator has.
void check_arity(const Operator& op) {
  int lo = 1, hi = 1;
  switch (op.code) {
    case OpCode::Conv2d: case OpCode::DepthwiseConv2d: case OpCode::FullyConnected: lo = 2, hi = 3; break;
    case OpCode::Add: case OpCode::Mean: case OpCode::ResizeBilinear: case OpCode::ArgMax: lo = hi = 2; break;
    case OpCode::Reshape: lo = 1, hi = 2; break;
    case OpCode::Concatenation: lo = 1, hi = 1 << 20; break;
    default: break;
  }
  if (int(op.inputs.size()) < lo || int(op.inputs.size()) > hi || op.outputs.size() != 1)
    throw Error(op.describe() + ": has " + std::to_string(op.inputs.size()) + " inputs and " + std::to_string(op.outputs.size()) +
                " outputs");
}

bool known_op(int code) {
  switch (OpCode(code)) {
    case OpCode::Add: case OpCode::AveragePool2d: case OpCode::Concatenation: case OpCode::Conv2d:
    case OpCode::DepthwiseConv2d: case OpCode::Dequantize: case OpCode::FullyConnected: case OpCode::Logistic:
    case OpCode::MaxPool2d: case OpCode::Relu: case OpCode::Relu6: case OpCode::Reshape: case OpCode::ResizeBilinear:
    case OpCode::Softmax: case OpCode::Mean: case OpCode::Squeeze: case OpCode::ArgMax: case OpCode::Quantize:
      return true;
  }
  return false;
}

}  // namespace

const char* type_name(int type) {
  switch (type) {
    case 0: return "FLOAT32";
    case 1: return "FLOAT16";
    case 2: return "INT32";
    case 3: return "UINT8";
    case 4: return "INT64";
    case 5: return "STRING";
    case 6: return "BOOL";
    case 7: return "INT16";
    case 9: return "INT8";
    case 10: return "FLOAT64";
  }
  return "an unknown type";
}

const char* op_name(int code) {
  switch (OpCode(code)) {
    case OpCode::Add: return "ADD";
    case OpCode::AveragePool2d: return "AVERAGE_POOL_2D";
    case OpCode::Concatenation: return "CONCATENATION";
    case OpCode::Conv2d: return "CONV_2D";
    case OpCode::DepthwiseConv2d: return "DEPTHWISE_CONV_2D";
    case OpCode::Dequantize: return "DEQUANTIZE";
    case OpCode::FullyConnected: return "FULLY_CONNECTED";
    case OpCode::Logistic: return "LOGISTIC";
    case OpCode::MaxPool2d: return "MAX_POOL_2D";
    case OpCode::Relu: return "RELU";
    case OpCode::Relu6: return "RELU6";
    case OpCode::Reshape: return "RESHAPE";
    case OpCode::ResizeBilinear: return "RESIZE_BILINEAR";
    case OpCode::Softmax: return "SOFTMAX";
    case OpCode::Mean: return "MEAN";
    case OpCode::Squeeze: return "SQUEEZE";
    case OpCode::ArgMax: return "ARG_MAX";
    case OpCode::Quantize: return "QUANTIZE";
  }
  static thread_local std::string unknown;
  unknown = "builtin operator " + std::to_string(code);
  return unknown.c_str();
}

size_t Tensor::elements() const {
  size_t n = 1;
  for (int d : shape) n *= size_t(d);
  return n;
}

std::string Operator::describe() const { return "operator " + std::to_string(index) + " (" + op_name(int(code)) + ")"; }

std::string Model::describe_tensor(int t) const {
  if (t < 0 || size_t(t) >= tensors.size()) return "tensor " + std::to_string(t) + " (out of range)";
  const Tensor& x = tensors[size_t(t)];
  std::string out = "tensor ";  // appended piece by piece (GCC 12 warns falsely on "..." + string)
  out.append(std::to_string(t)).append(" '").append(x.name).append("' (");
  if (x.shape.empty()) out.append("scalar");
  for (size_t i = 0; i < x.shape.size(); ++i) out.append(i ? "x" : "").append(std::to_string(x.shape[i]));
  return out.append(" ").append(type_name(x.type)).append(")");
}

std::vector<float> Model::dequantized(int t) const {
  if (!is_constant(t)) throw Error(source + ": " + describe_tensor(t) + " has no data (a constant was expected)");
  const Tensor& x = tensors[size_t(t)];
  const std::vector<uint8_t>& b = buffers[x.buffer];
  const size_t n = x.elements();
  std::vector<float> out(n);
  if (x.type == int(TensorType::Float32)) {
    std::memcpy(out.data(), b.data(), n * 4);  // buffers are only 4-byte aligned: copy, don't cast
    return out;
  }
  if (x.quant.empty()) throw Error(source + ": " + describe_tensor(t) + " is quantized without scales");
  const Quantization& q = x.quant;
  // Elements per step of the quantized axis, and how many steps: index -> channel.
  size_t inner = 1;
  const size_t axis_len = q.scale.size() > 1 ? size_t(x.shape[size_t(q.axis)]) : 1;
  for (size_t d = size_t(q.axis) + 1; q.scale.size() > 1 && d < x.shape.size(); ++d) inner *= size_t(x.shape[d]);
  for (size_t i = 0; i < n; ++i) {
    const size_t c = axis_len > 1 ? (i / inner) % axis_len : 0;
    const double zp = q.zero_point.empty() ? 0.0 : double(q.zero_point[c]);
    double v = 0;
    switch (TensorType(x.type)) {
      case TensorType::UInt8: v = b[i]; break;
      case TensorType::Int8: v = int8_t(b[i]); break;
      case TensorType::Int32: { int32_t k; std::memcpy(&k, &b[i * 4], 4); v = k; break; }
      default: throw Error(source + ": " + describe_tensor(t) + ": cannot dequantize this type");
    }
    out[i] = float(q.scale[c] * (v - zp));
  }
  return out;
}

std::vector<float> Model::conv_weights(int t) const {
  const std::vector<float> w = dequantized(t);
  const auto& s = tensors[size_t(t)].shape;
  if (s.size() != 4) throw Error(source + ": " + describe_tensor(t) + ": convolution weights must have rank 4");
  const size_t O = size_t(s[0]), KH = size_t(s[1]), KW = size_t(s[2]), I = size_t(s[3]);
  std::vector<float> out(w.size());
  for (size_t o = 0; o < O; ++o)
    for (size_t y = 0; y < KH; ++y)
      for (size_t x = 0; x < KW; ++x)
        for (size_t c = 0; c < I; ++c) out[((o * I + c) * KH + y) * KW + x] = w[((o * KH + y) * KW + x) * I + c];
  return out;
}

std::vector<float> Model::depthwise_weights(int t) const {
  const std::vector<float> w = dequantized(t);
  const auto& s = tensors[size_t(t)].shape;
  if (s.size() != 4 || s[0] != 1) throw Error(source + ": " + describe_tensor(t) + ": depthwise weights must be 1 x KH x KW x C");
  const size_t taps = size_t(s[1]) * s[2], C = size_t(s[3]);
  std::vector<float> out(w.size());
  for (size_t c = 0; c < C; ++c)
    for (size_t k = 0; k < taps; ++k) out[c * taps + k] = w[k * C + c];
  return out;
}

std::vector<int64_t> Model::integers(int t) const {
  if (!is_constant(t)) throw Error(source + ": " + describe_tensor(t) + " has no data (a constant was expected)");
  const Tensor& x = tensors[size_t(t)];
  const std::vector<uint8_t>& b = buffers[x.buffer];
  std::vector<int64_t> out(x.elements());
  for (size_t i = 0; i < out.size(); ++i) {
    if (x.type == int(TensorType::Int32)) { int32_t k; std::memcpy(&k, &b[i * 4], 4); out[i] = k; }
    else if (x.type == int(TensorType::Int64)) std::memcpy(&out[i], &b[i * 8], 8);
    else throw Error(source + ": " + describe_tensor(t) + " must be INT32 or INT64");
  }
  return out;
}

Model parse(const uint8_t* data, size_t size, const std::string& source) {
  if (size < 8 || size >= (size_t(1) << 31)) throw Error(source + ": " + std::to_string(size) + " bytes is not a TFLite model");
  if (!fb::BufferHasIdentifier(data, "TFL3")) throw Error(source + ": not a TFLite model (no TFL3 identifier)");
  fb::Verifier::Options vo;
  vo.max_depth = 16, vo.max_tables = 1u << 20;
  fb::Verifier v(data, size, vo);
  if (!v.Verify<fb::uoffset_t>(0)) throw Error(source + ": truncated header");
  const fb::uoffset_t root_off = fb::ReadScalar<fb::uoffset_t>(data);
  if (root_off >= size) throw Error(source + ": the root table lies outside the file");
  Model m;
  m.source = source;
  Table root(v, reinterpret_cast<const fb::Table*>(data + root_off), source + ": model");
  m.description = root.string(model_f::description);

  const auto* bufs = root.vector<fb::Offset<fb::Table>>(model_f::buffers);
  if (!bufs || bufs->size() == 0) throw Error(source + ": the model has no buffers");
  for (fb::uoffset_t i = 0; i < bufs->size(); ++i) {
    Table b(v, bufs->Get(i), source + ": buffer " + std::to_string(i));
    if (b.scalar<uint64_t>(buffer_f::offset, 0) != 0)
      throw Error(b.what() + ": data stored outside the FlatBuffer (models over 2 GB) is not supported");
    m.buffers.push_back(to_vector(b.vector<uint8_t>(buffer_f::data)));
  }

  std::vector<int> codes;
  const auto* opcodes = root.vector<fb::Offset<fb::Table>>(model_f::operator_codes);
  for (fb::uoffset_t i = 0; opcodes && i < opcodes->size(); ++i) {
    Table c(v, opcodes->Get(i), source + ": operator code " + std::to_string(i));
    // TFLite's rule: the larger of the deprecated 8-bit code and the 32-bit one.
    const int code = std::max<int>(c.scalar<int8_t>(opcode_f::deprecated_builtin_code, 0), c.scalar<int32_t>(opcode_f::builtin_code, 0));
    const std::string custom = c.string(opcode_f::custom_code);
    codes.push_back(custom.empty() ? code : -1);
  }

  const auto* subgraphs = root.vector<fb::Offset<fb::Table>>(model_f::subgraphs);
  if (!subgraphs || subgraphs->size() != 1)
    throw Error(source + ": " + std::to_string(subgraphs ? subgraphs->size() : 0) + " subgraphs (osop runs models with exactly one)");
  Table g(v, subgraphs->Get(0), source + ": subgraph 0");
  const auto* tensors = g.vector<fb::Offset<fb::Table>>(subgraph_f::tensors);
  for (fb::uoffset_t i = 0; tensors && i < tensors->size(); ++i) {
    Table t(v, tensors->Get(i), source + ": tensor " + std::to_string(i));
    Tensor x;
    x.name = t.string(tensor_f::name);
    x.shape = to_vector(t.vector<int32_t>(tensor_f::shape));
    x.type = t.scalar<int8_t>(tensor_f::type, 0);
    x.buffer = t.scalar<uint32_t>(tensor_f::buffer, 0);
    const std::string what = source + ": tensor " + std::to_string(i) + " '" + x.name + "'";
    if (t.has(tensor_f::sparsity)) throw Error(what + ": sparse tensors are not supported");
    if (type_size(x.type) == 0) throw Error(what + ": tensor type " + type_name(x.type) + " (" + std::to_string(x.type) + ") is not supported");
    size_t n = 1;
    for (int d : x.shape) {
      if (d < 0 || d > (1 << 24)) throw Error(what + ": dimension " + std::to_string(d) + " out of range");
      n *= size_t(d);
      if (n > (size_t(1) << 31)) throw Error(what + ": more than 2^31 elements");
    }
    if (x.buffer >= m.buffers.size())
      throw Error(what + ": buffer " + std::to_string(x.buffer) + " out of range (" + std::to_string(m.buffers.size()) + " buffers)");
    const size_t have = m.buffers[x.buffer].size();
    if (have && have != n * type_size(x.type))
      throw Error(what + ": buffer " + std::to_string(x.buffer) + " holds " + std::to_string(have) + " bytes, the shape needs " +
                  std::to_string(n * type_size(x.type)));
    if (const fb::Table* qt = t.table(tensor_f::quantization)) {
      Table q(v, qt, what + " quantization");
      if (q.scalar<uint8_t>(quant_f::details_type, 0) != 0) throw Error(what + ": custom quantization is not supported");
      x.quant.scale = to_vector(q.vector<float>(quant_f::scale));
      x.quant.zero_point = to_vector(q.vector<int64_t>(quant_f::zero_point));
      x.quant.axis = q.scalar<int32_t>(quant_f::quantized_dimension, 0);
      const size_t ns = x.quant.scale.size();
      if (!x.quant.zero_point.empty() && x.quant.zero_point.size() != ns)
        throw Error(what + ": " + std::to_string(ns) + " scales but " + std::to_string(x.quant.zero_point.size()) + " zero points");
      if (ns > 1 && (x.quant.axis < 0 || size_t(x.quant.axis) >= x.shape.size() || size_t(x.shape[size_t(x.quant.axis)]) != ns))
        throw Error(what + ": " + std::to_string(ns) + " per-channel scales do not match quantized dimension " +
                    std::to_string(x.quant.axis));
      for (float s : x.quant.scale)
        if (!std::isfinite(s) || !(s > 0)) throw Error(what + ": quantization scale " + std::to_string(s) + " is not positive");
      for (int64_t z : x.quant.zero_point)
        if (z < -(1 << 16) || z > (1 << 16)) throw Error(what + ": zero point " + std::to_string(z) + " out of range");
    }
    m.tensors.push_back(std::move(x));
  }
  const int nt = int(m.tensors.size());
  const auto indices = [&](const fb::Vector<int32_t>* vec, const std::string& what, bool optional) {
    std::vector<int> out = to_vector(vec);
    for (int t : out)
      if (t >= nt || t < (optional ? -1 : 0))
        throw Error(what + ": tensor index " + std::to_string(t) + " out of range (" + std::to_string(nt) + " tensors)");
    return out;
  };
  m.inputs = indices(g.vector<int32_t>(subgraph_f::inputs), source + ": subgraph inputs", false);
  m.outputs = indices(g.vector<int32_t>(subgraph_f::outputs), source + ": subgraph outputs", false);

  const auto* ops = g.vector<fb::Offset<fb::Table>>(subgraph_f::operators);
  for (fb::uoffset_t i = 0; ops && i < ops->size(); ++i) {
    Table o(v, ops->Get(i), source + ": operator " + std::to_string(i));
    Operator op;
    op.index = int(i);
    const uint32_t ci = o.scalar<uint32_t>(operator_f::opcode_index, 0);
    if (ci >= codes.size())
      throw Error(o.what() + ": operator code " + std::to_string(ci) + " out of range (" + std::to_string(codes.size()) + " codes)");
    if (codes[ci] < 0) throw Error(o.what() + ": custom operators are not supported");
    if (!known_op(codes[ci])) throw Error(o.what() + ": " + op_name(codes[ci]) + " is not an operator osop runs");
    op.code = OpCode(codes[ci]);
    const std::string what = source + ": " + op.describe();
    op.inputs = indices(o.vector<int32_t>(operator_f::inputs), what, true);
    op.outputs = indices(o.vector<int32_t>(operator_f::outputs), what, false);
    read_options(v, o, op, what);
    try {
      check_arity(op);
    } catch (const Error& e) {
      throw Error(source + ": " + e.what());
    }
    if (op.stride_w < 0 || op.stride_h < 0 || op.dilation_w < 1 || op.dilation_h < 1 || op.filter_w < 0 || op.filter_h < 0 ||
        op.stride_w > 64 || op.stride_h > 64 || op.dilation_w > 64 || op.dilation_h > 64 || op.filter_w > 4096 || op.filter_h > 4096)
      throw Error(what + ": stride, dilation or window out of range");
    m.ops.push_back(std::move(op));
  }
  return m;
}

Model load(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw Error(path + ": cannot open the TFLite model");
  f.seekg(0, std::ios::end);
  const std::streamoff size = f.tellg();
  if (size < 0 || size >= (std::streamoff(1) << 31)) throw Error(path + ": cannot read the file (or it is over 2 GB)");
  f.seekg(0);
  std::vector<uint8_t> bytes(static_cast<size_t>(size));
  if (!f.read(reinterpret_cast<char*>(bytes.data()), size)) throw Error(path + ": read error");
  return parse(bytes.data(), bytes.size(), path);
}

}  // namespace osop::nn::tflite
