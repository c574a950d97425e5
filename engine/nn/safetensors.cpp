#include "nn/safetensors.hpp"

#include "io/text_file.hpp"

#include <Eigen/Core>
#include <xxhash.h>
#include <cstdio>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

namespace osop::nn {
namespace {

std::string shape_str(const std::vector<int64_t>& s) {
  std::string o = "[";
  for (size_t i = 0; i < s.size(); ++i) o += (i ? ", " : "") + std::to_string(s[i]);
  return o + "]";
}

uint64_t element_size(Dtype d) { return d == Dtype::F32 ? 4 : d == Dtype::F16 ? 2 : 1; }
const char* dtype_name(Dtype d) { return d == Dtype::F32 ? "F32" : d == Dtype::F16 ? "F16" : "I8"; }
// The header's dtype string as osop stores it; false for a dtype osop does not read.
bool parse_dtype(const std::string& s, Dtype* d) {
  for (const Dtype c : {Dtype::F32, Dtype::F16, Dtype::I8})
    if (s == dtype_name(c)) return *d = c, true;
  return false;
}

int64_t count(const std::vector<int64_t>& s) {
  int64_t n = 1;
  for (int64_t d : s) n *= d;
  return n;
}

}  // namespace

namespace {
constexpr const char* kChecksumKey = "osop.xxh3";
std::string checksum(const std::string& header, const char* data, size_t size) {
  XXH3_state_t* st = XXH3_createState();
  XXH3_64bits_reset(st);
  XXH3_64bits_update(st, header.data(), header.size());
  XXH3_64bits_update(st, data, size);
  const uint64_t h = XXH3_64bits_digest(st);
  XXH3_freeState(st);
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}
}  // namespace

WeightFile WeightFile::load(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw WeightError("cannot open weight file '" + path + "'");
  const uint64_t file_size = std::filesystem::file_size(path);
  uint64_t header_len = 0;
  unsigned char lenb[8];
  if (!in.read(reinterpret_cast<char*>(lenb), 8)) throw WeightError("weight file '" + path + "' is truncated (no header length)");
  for (int i = 7; i >= 0; --i) header_len = (header_len << 8) | lenb[i];
  if (header_len == 0 || header_len > file_size - 8 || header_len > (100u << 20))
    throw WeightError("weight file '" + path + "' has a bad header length " + std::to_string(header_len));
  std::string header(header_len, '\0');
  in.read(header.data(), std::streamsize(header_len));
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(header);
  } catch (const nlohmann::json::exception& e) {
    throw WeightError("weight file '" + path + "' has a malformed header: " + e.what());
  }
  const uint64_t data_start = 8 + header_len, data_size = file_size - data_start;
  std::vector<char> data(data_size);
  if (!in.read(data.data(), std::streamsize(data_size))) throw WeightError("weight file '" + path + "' is truncated");
  // osop's files carry an XXH3 of their header (without the checksum) and data: a flipped
  // byte anywhere is found here, not used. Files from elsewhere have none and load as they are.
  if (j.contains("__metadata__") && j["__metadata__"].is_object() && j["__metadata__"].contains(kChecksumKey)) {
    const std::string want = j["__metadata__"][kChecksumKey].is_string() ? j["__metadata__"][kChecksumKey].get<std::string>() : "";
    j["__metadata__"].erase(kChecksumKey);
    if (j["__metadata__"].empty()) j.erase("__metadata__");
    if (checksum(j.dump(), data.data(), data.size()) != want)
      throw WeightError("weight file '" + path + "' is corrupt: its checksum does not match its bytes");
  }
  WeightFile w;
  w.source_ = path;
  for (const auto& [name, v] : j.items()) {
    if (name == "__metadata__") {
      for (const auto& [k, m] : v.items()) w.metadata_[k] = m.is_string() ? m.get<std::string>() : m.dump();
      continue;
    }
    try {
      WeightTensor t;
      const std::string dtype = v.at("dtype");
      if (!parse_dtype(dtype, &t.dtype))
        throw WeightError("weight file '" + path + "': tensor '" + name + "' has dtype " + dtype + " (osop reads F32, F16 and I8)");
      t.shape = v.at("shape").get<std::vector<int64_t>>();
      const auto off = v.at("data_offsets").get<std::vector<uint64_t>>();
      const uint64_t esize = element_size(t.dtype), n = uint64_t(count(t.shape));
      if (off.size() != 2 || off[0] > off[1] || off[1] > data_size || off[1] - off[0] != n * esize)
        throw WeightError("weight file '" + path + "': tensor '" + name + "' has offsets outside the data or not matching " +
                          shape_str(t.shape) + " " + dtype + " (truncated file?)");
      t.values.resize(n);
      const char* src = data.data() + off[0];
      for (uint64_t i = 0; i < n; ++i) {
        if (t.dtype == Dtype::F16) {
          Eigen::half h;
          std::memcpy(&h, src + i * 2, 2);
          t.values[i] = float(h);
        } else if (t.dtype == Dtype::I8) {
          t.values[i] = float(int8_t(src[i]));
        } else {
          std::memcpy(&t.values[i], src + i * 4, 4);
        }
      }
      w.tensors_[name] = std::move(t);
    } catch (const nlohmann::json::exception& e) {
      throw WeightError("weight file '" + path + "': tensor '" + name + "': " + e.what());
    }
  }
  return w;
}

void WeightFile::save(const std::string& path) const {
  nlohmann::json j;
  std::vector<char> data;
  for (const auto& [name, t] : tensors_) {
    const uint64_t begin = data.size();
    for (float v : t.values) {
      if (t.dtype == Dtype::F16) {
        const Eigen::half h(v);
        const char* p = reinterpret_cast<const char*>(&h);
        data.insert(data.end(), p, p + 2);
      } else if (t.dtype == Dtype::I8) {
        data.push_back(char(int8_t(v)));  // put() checked the range
      } else {
        const char* p = reinterpret_cast<const char*>(&v);
        data.insert(data.end(), p, p + 4);
      }
    }
    j[name] = {{"dtype", dtype_name(t.dtype)}, {"shape", t.shape}, {"data_offsets", {begin, uint64_t(data.size())}}};
  }
  if (!metadata_.empty()) j["__metadata__"] = metadata_;
  j["__metadata__"][kChecksumKey] = checksum(j.dump(), data.data(), data.size());
  std::string header = j.dump();
  while (header.size() % 8) header += ' ';  // keep the data 8-byte aligned
  try {
    write_file_atomic(path, [&](std::ostream& out) {
      unsigned char lenb[8];
      uint64_t len = header.size();
      for (int i = 0; i < 8; ++i) lenb[i] = uint8_t(len >> (8 * i));
      out.write(reinterpret_cast<const char*>(lenb), 8);
      out.write(header.data(), std::streamsize(header.size()));
      out.write(data.data(), std::streamsize(data.size()));
    }, "weight file");
  } catch (const std::runtime_error& e) {
    throw WeightError(e.what());
  }
}

const std::vector<float>& WeightFile::get(const std::string& name, const std::vector<int64_t>& shape) const {
  const auto it = tensors_.find(name);
  if (it == tensors_.end()) throw WeightError("weight file '" + source_ + "' has no tensor '" + name + "'");
  if (it->second.shape != shape)
    throw WeightError("weight file '" + source_ + "': tensor '" + name + "' has shape " + shape_str(it->second.shape) +
                      ", expected " + shape_str(shape));
  return it->second.values;
}

void WeightFile::put(const std::string& name, std::vector<int64_t> shape, std::vector<float> values, Dtype dtype) {
  if (int64_t(values.size()) != count(shape))
    throw WeightError("tensor '" + name + "': " + std::to_string(values.size()) + " values for shape " + shape_str(shape));
  if (dtype == Dtype::I8)
    for (float v : values)
      if (!(v >= -128 && v <= 127) || v != std::nearbyint(v))
        throw WeightError("tensor '" + name + "': " + std::to_string(v) + " is not an int8 value");
  tensors_[name] = {std::move(shape), std::move(values), dtype};
}

}  // namespace osop::nn
