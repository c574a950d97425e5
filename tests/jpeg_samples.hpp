// JPEG files with a segment spliced in, shared by the image tests and the fuzzers' seeds.
#pragma once

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

namespace osop::test {

// `out`: the JPEG `jpeg` with a segment (marker, length, payload) inserted after its SOI
// marker, preceded by `stray` bytes (which libjpeg skips).
inline void write_jpeg_with_segment(const std::filesystem::path& jpeg, const std::filesystem::path& out, uint8_t marker,
                                    const std::string& payload, const std::string& stray = "") {
  std::ifstream in(jpeg, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t n = payload.size() + 2;
  bytes.insert(2, stray + std::string{char(0xFF), char(marker), char(n >> 8), char(n & 0xFF)} + payload);
  std::ofstream(out, std::ios::binary).write(bytes.data(), std::streamsize(bytes.size()));
}

// A minimal Exif payload: the identifier, then an empty little-endian TIFF directory.
inline const std::string kExifPayload("Exif\0\0II*\0\x08\0\0\0\0\0", 16);

}  // namespace osop::test
