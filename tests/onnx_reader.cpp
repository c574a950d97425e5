#include "onnx_reader.hpp"

#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace osop::test::onnx {
namespace {

struct Reader {
  const uint8_t* p;
  const uint8_t* end;
  bool done() const { return p >= end; }
  uint64_t varint() {
    uint64_t v = 0;
    for (int shift = 0; shift < 64; shift += 7) {
      if (p >= end) throw std::runtime_error("onnx: truncated varint");
      const uint8_t b = *p++;
      v |= uint64_t(b & 0x7f) << shift;
      if (!(b & 0x80)) return v;
    }
    throw std::runtime_error("onnx: bad varint");
  }
  Reader bytes() {
    const uint64_t n = varint();
    if (uint64_t(end - p) < n) throw std::runtime_error("onnx: truncated field");
    Reader r{p, p + n};
    p += n;
    return r;
  }
  std::string str() {
    Reader r = bytes();
    return std::string(reinterpret_cast<const char*>(r.p), size_t(r.end - r.p));
  }
  uint32_t fixed32() {
    uint32_t v;
    if (end - p < 4) throw std::runtime_error("onnx: truncated fixed32");
    std::memcpy(&v, p, 4);
    p += 4;
    return v;
  }
  void skip(int wire) {
    if (wire == 0) varint();
    else if (wire == 1) p += 8;
    else if (wire == 2) bytes();
    else if (wire == 5) p += 4;
    else throw std::runtime_error("onnx: unsupported wire type " + std::to_string(wire));
  }
};

float as_float(uint32_t u) {
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}

double half_to_double(uint16_t h) {
  const int s = h >> 15, e = (h >> 10) & 31, m = h & 1023;
  double v = e == 0 ? m / 1024.0 * std::ldexp(1.0, -14) : e == 31 ? (m ? NAN : INFINITY) : (1 + m / 1024.0) * std::ldexp(1.0, e - 15);
  return s ? -v : v;
}

// Repeated scalar field: packed (wire 2) or one element (wire 0 / 5).
template <class F>
void repeated(Reader& r, int wire, F each_varint_or_fixed) {
  if (wire == 2) {
    Reader b = r.bytes();
    while (!b.done()) each_varint_or_fixed(b);
  } else {
    each_varint_or_fixed(r);
  }
}

Tensor parse_tensor(Reader r) {
  Tensor t;
  std::string raw;
  std::vector<double> floats, ints;
  while (!r.done()) {
    const uint64_t key = r.varint();
    const int field = int(key >> 3), wire = int(key & 7);
    if (field == 1) repeated(r, wire, [&](Reader& b) { t.dims.push_back(int64_t(b.varint())); });
    else if (field == 2) t.data_type = int(r.varint());
    else if (field == 4) repeated(r, wire, [&](Reader& b) { floats.push_back(as_float(b.fixed32())); });
    else if (field == 5 || field == 7) repeated(r, wire, [&](Reader& b) { ints.push_back(double(int64_t(b.varint()))); });
    else if (field == 8) t.name = r.str();
    else if (field == 9) raw = r.str();
    else r.skip(wire);
  }
  const size_t n = t.numel();
  if (!raw.empty()) {
    const auto* d = reinterpret_cast<const uint8_t*>(raw.data());
    const auto need = [&](size_t bytes) {
      if (raw.size() != n * bytes) throw std::runtime_error("onnx: tensor '" + t.name + "' raw data size mismatch");
    };
    t.values.resize(n);
    switch (t.data_type) {
      case 1: need(4); for (size_t i = 0; i < n; ++i) { float f; std::memcpy(&f, d + 4 * i, 4); t.values[i] = f; } break;
      case 2: need(1); for (size_t i = 0; i < n; ++i) t.values[i] = d[i]; break;
      case 3: need(1); for (size_t i = 0; i < n; ++i) t.values[i] = int8_t(d[i]); break;
      case 6: need(4); for (size_t i = 0; i < n; ++i) { int32_t v; std::memcpy(&v, d + 4 * i, 4); t.values[i] = v; } break;
      case 7: need(8); for (size_t i = 0; i < n; ++i) { int64_t v; std::memcpy(&v, d + 8 * i, 8); t.values[i] = double(v); } break;
      case 9: need(1); for (size_t i = 0; i < n; ++i) t.values[i] = d[i] ? 1 : 0; break;
      case 10: need(2); for (size_t i = 0; i < n; ++i) { uint16_t v; std::memcpy(&v, d + 2 * i, 2); t.values[i] = half_to_double(v); } break;
      case 11: need(8); for (size_t i = 0; i < n; ++i) { double v; std::memcpy(&v, d + 8 * i, 8); t.values[i] = v; } break;
      default: throw std::runtime_error("onnx: tensor '" + t.name + "' has unsupported data type " + std::to_string(t.data_type));
    }
  } else {
    t.values = !floats.empty() ? floats : ints;
    if (t.values.size() != n) throw std::runtime_error("onnx: tensor '" + t.name + "' holds " + std::to_string(t.values.size()) + " values for " + std::to_string(n));
  }
  return t;
}

Attribute parse_attribute(Reader r) {
  Attribute a;
  while (!r.done()) {
    const uint64_t key = r.varint();
    const int field = int(key >> 3), wire = int(key & 7);
    if (field == 1) a.name = r.str();
    else if (field == 2) a.f = as_float(r.fixed32());
    else if (field == 3) a.i = int64_t(r.varint());
    else if (field == 4) a.s = r.str();
    else if (field == 7) repeated(r, wire, [&](Reader& b) { a.floats.push_back(as_float(b.fixed32())); });
    else if (field == 8) repeated(r, wire, [&](Reader& b) { a.ints.push_back(int64_t(b.varint())); });
    else if (field == 20) a.type = int(r.varint());
    else r.skip(wire);
  }
  return a;
}

Node parse_node(Reader r) {
  Node n;
  while (!r.done()) {
    const uint64_t key = r.varint();
    const int field = int(key >> 3), wire = int(key & 7);
    if (field == 1) n.inputs.push_back(r.str());
    else if (field == 2) n.outputs.push_back(r.str());
    else if (field == 4) n.op_type = r.str();
    else if (field == 5) {
      Attribute a = parse_attribute(r.bytes());
      n.attributes[a.name] = a;
    } else if (field == 7) n.domain = r.str();
    else r.skip(wire);
  }
  return n;
}

std::string slurp(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error("cannot read '" + path + "'");
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

}  // namespace

Model read_model(const std::string& path) {
  const std::string data = slurp(path);
  Reader r{reinterpret_cast<const uint8_t*>(data.data()), reinterpret_cast<const uint8_t*>(data.data()) + data.size()};
  Model m;
  while (!r.done()) {
    const uint64_t key = r.varint();
    const int field = int(key >> 3), wire = int(key & 7);
    if (field == 7) {  // graph
      Reader g = r.bytes();
      while (!g.done()) {
        const uint64_t k = g.varint();
        const int f = int(k >> 3), w = int(k & 7);
        if (f == 1) m.nodes.push_back(parse_node(g.bytes()));
        else if (f == 5) m.initializers.push_back(parse_tensor(g.bytes()));
        else g.skip(w);
      }
    } else if (field == 8) {  // opset_import
      Reader o = r.bytes();
      std::string domain;
      int64_t version = 0;
      while (!o.done()) {
        const uint64_t k = o.varint();
        const int f = int(k >> 3), w = int(k & 7);
        if (f == 1) domain = o.str();
        else if (f == 2) version = int64_t(o.varint());
        else o.skip(w);
      }
      if (domain.empty() || domain == "ai.onnx") m.opset = version;
    } else {
      r.skip(wire);
    }
  }
  return m;
}

Tensor read_tensor(const std::string& path) {
  const std::string data = slurp(path);
  return parse_tensor(Reader{reinterpret_cast<const uint8_t*>(data.data()), reinterpret_cast<const uint8_t*>(data.data()) + data.size()});
}

}  // namespace osop::test::onnx
