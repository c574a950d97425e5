// safetensors weight files: a file built byte by byte from the format's definition, round
// trips in F32 and F16, and every kind of bad file.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "nn/safetensors.hpp"

namespace osop::test {
namespace {

namespace fs = std::filesystem;

fs::path temp(const std::string& name) { return fs::temp_directory_path() / ("osop_test_w_" + name); }

void write_raw(const fs::path& p, const std::string& header, const std::string& data, uint64_t len_override = 0) {
  std::ofstream f(p, std::ios::binary);
  uint64_t len = len_override ? len_override : header.size();
  for (int i = 0; i < 8; ++i) f.put(char(len >> (8 * i)));
  f << header << data;
}

std::string floats(std::initializer_list<float> v) {
  std::string s;
  for (float x : v) s.append(reinterpret_cast<const char*>(&x), 4);
  return s;
}

TEST(Weights, ReadsTheFormatAsSpecified) {
  const fs::path p = temp("spec.safetensors");
  write_raw(p, R"({"__metadata__":{"format":"pt"},"b":{"dtype":"F32","shape":[2],"data_offsets":[12,20]},)"
               R"("w":{"dtype":"F32","shape":[1,3],"data_offsets":[0,12]}})",
            floats({1, 2, 3}) + floats({-1, 0.5f}));
  const nn::WeightFile w = nn::WeightFile::load(p.string());
  EXPECT_EQ(w.get("w", {1, 3}), std::vector<float>({1, 2, 3}));
  EXPECT_EQ(w.get("b", {2}), std::vector<float>({-1, 0.5f}));
  fs::remove(p);
}

TEST(Weights, RoundTripF32AndF16) {
  const fs::path p = temp("rt.safetensors");
  nn::WeightFile w;
  w.put("conv.weight", {2, 1, 1, 3}, {0.1f, -0.2f, 0.3f, 4, 5, 6});
  w.put("conv.bias", {2}, {0.5f, -1.5f}, /*f16=*/true);
  w.metadata()["command"] = "osop-train --steps 10";
  w.save(p.string());
  EXPECT_FALSE(fs::exists(p.string() + ".tmp"));
  nn::WeightFile r = nn::WeightFile::load(p.string());
  EXPECT_EQ(r.get("conv.weight", {2, 1, 1, 3}), std::vector<float>({0.1f, -0.2f, 0.3f, 4, 5, 6}));
  EXPECT_EQ(r.get("conv.bias", {2}), std::vector<float>({0.5f, -1.5f}));  // exact in fp16
  EXPECT_EQ(r.tensors().at("conv.bias").dtype, nn::Dtype::F16);
  EXPECT_EQ(r.metadata().at("command"), "osop-train --steps 10");
  fs::remove(p);
}

// I8 (the template cells' quantized store): integers round-trip exactly; anything else is
// refused when put, not wrapped when saved.
TEST(Weights, RoundTripI8AndRefuseNonIntegers) {
  const fs::path p = temp("i8.safetensors");
  nn::WeightFile w;
  w.put("q", {5}, {-128, -1, 0, 1, 127}, nn::Dtype::I8);
  w.save(p.string());
  const nn::WeightFile r = nn::WeightFile::load(p.string());
  EXPECT_EQ(r.get("q", {5}), std::vector<float>({-128, -1, 0, 1, 127}));
  EXPECT_EQ(r.tensors().at("q").dtype, nn::Dtype::I8);
  EXPECT_EQ(fs::file_size(p) % 8, 5u) << "one byte per value after the 8-byte-aligned header";
  for (const float bad : {128.0f, -129.0f, 0.5f, std::nanf("")})
    EXPECT_THROW(w.put("q", {1}, {bad}, nn::Dtype::I8), nn::WeightError) << bad;
  fs::remove(p);
}

// osop's files carry a checksum of header and data: a flipped byte anywhere is refused,
// naming the file (before, 5,000 flipped bytes in the weights were used without a word).
TEST(Weights, FlippedBytesAreFoundByTheChecksum) {
  const fs::path p = fs::temp_directory_path() / "osop_test_checksum.safetensors";
  nn::WeightFile w;
  w.put("a", {4, 8}, std::vector<float>(32, 0.25f));
  w.put("b", {3}, {1.f, 2.f, 3.f}, /*f16=*/true);
  w.metadata()["k"] = "v";
  w.save(p.string());
  const nn::WeightFile back = nn::WeightFile::load(p.string());
  EXPECT_EQ(back.metadata().count("osop.xxh3"), 0u) << "the checksum is not user metadata";
  EXPECT_EQ(back.metadata().at("k"), "v");
  std::string bytes;
  {
    std::ifstream in(p, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  for (const size_t at : {bytes.size() - 3, bytes.size() - 40}) {  // in the data of b, then of a
    std::string bad = bytes;
    bad[at] = char(bad[at] ^ 0x10);
    std::ofstream(p, std::ios::binary | std::ios::trunc) << bad;
    try {
      nn::WeightFile::load(p.string());
      ADD_FAILURE() << "a flipped byte at " << at << " was not found";
    } catch (const nn::WeightError& e) {
      EXPECT_NE(std::string(e.what()).find("corrupt"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(p.filename().string()), std::string::npos) << e.what();
    }
  }
  fs::remove(p);
}

TEST(Weights, BadFilesAndLookupsNameTheProblem) {
  auto expect = [](const fs::path& p, const std::string& needle) {
    try {
      nn::WeightFile::load(p.string());
      ADD_FAILURE() << p << ": loaded";
    } catch (const nn::WeightError& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  const std::string ok_header = R"({"w":{"dtype":"F32","shape":[3],"data_offsets":[0,12]}})";
  write_raw(temp("trunc"), ok_header, floats({1, 2}));
  expect(temp("trunc"), "'w'");
  write_raw(temp("badlen"), ok_header, floats({1, 2, 3}), 1u << 30);
  expect(temp("badlen"), "header length");
  write_raw(temp("json"), "{not json", "");
  expect(temp("json"), "malformed header");
  write_raw(temp("dtype"), R"({"w":{"dtype":"I64","shape":[1],"data_offsets":[0,8]}})", std::string(8, '\0'));
  expect(temp("dtype"), "I64");
  std::ofstream(temp("tiny"), std::ios::binary) << "abc";
  expect(temp("tiny"), "truncated");
  expect(temp("missing-file"), "cannot open");
  write_raw(temp("good"), ok_header, floats({1, 2, 3}));
  const nn::WeightFile w = nn::WeightFile::load(temp("good").string());
  try {
    w.get("v", {3});
    FAIL();
  } catch (const nn::WeightError& e) {
    EXPECT_NE(std::string(e.what()).find("no tensor 'v'"), std::string::npos) << e.what();
  }
  try {
    w.get("w", {1, 3});
    FAIL();
  } catch (const nn::WeightError& e) {
    EXPECT_NE(std::string(e.what()).find("[3], expected [1, 3]"), std::string::npos) << e.what();
  }
  for (const char* n : {"trunc", "badlen", "json", "dtype", "tiny", "good"}) fs::remove(temp(n));
}

}  // namespace
}  // namespace osop::test
