// Weight files in the safetensors format (https://huggingface.co/docs/safetensors):
// an 8-byte little-endian header length, a JSON header mapping tensor names to dtype,
// shape and byte offsets (plus an optional "__metadata__" string map), then the raw data.
// osop reads and writes F32, F16 and I8 tensors (I8: integers, as the template cells'
// quantized store uses them); reads are checked (bad header, offsets outside
// the file, truncation, unknown dtype) and lookups name the tensor that is missing or has
// the wrong shape.
#pragma once

#include <cstdint>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace osop::nn {

class WeightError : public std::runtime_error {
 public:
  explicit WeightError(const std::string& what) : std::runtime_error(what) {}
};

enum class Dtype { F32, F16, I8 };  // how a tensor is (or is to be) stored

struct WeightTensor {
  std::vector<int64_t> shape;
  std::vector<float> values;  // converted to f32 on load
  Dtype dtype = Dtype::F32;
};

class WeightFile {
 public:
  static WeightFile load(const std::string& path);
  void save(const std::string& path) const;  // atomic: temporary file, then rename

  // The tensor `name` with exactly `shape`; throws WeightError naming it otherwise.
  const std::vector<float>& get(const std::string& name, const std::vector<int64_t>& shape) const;
  void put(const std::string& name, std::vector<int64_t> shape, std::vector<float> values, bool f16 = false) {
    put(name, std::move(shape), std::move(values), f16 ? Dtype::F16 : Dtype::F32);
  }
  // I8: every value must be an integer in [-128, 127] (throws WeightError otherwise).
  void put(const std::string& name, std::vector<int64_t> shape, std::vector<float> values, Dtype dtype);
  bool has(const std::string& name) const { return tensors_.count(name) > 0; }
  const std::map<std::string, WeightTensor>& tensors() const { return tensors_; }
  std::map<std::string, std::string>& metadata() { return metadata_; }
  const std::map<std::string, std::string>& metadata() const { return metadata_; }
  const std::string& source() const { return source_; }

 private:
  std::map<std::string, WeightTensor> tensors_;
  std::map<std::string, std::string> metadata_;
  std::string source_;
};

}  // namespace osop::nn
