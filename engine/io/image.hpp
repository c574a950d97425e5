// Images on the host: 8-bit RGB(A) or float, row-major, interleaved channels. Reading and
// writing go through OpenImageIO (PNG, JPEG, TIFF, EXR, ...).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace osop {

struct Image8 {
  int width = 0, height = 0, channels = 0;
  std::vector<uint8_t> pixels;  // width * height * channels
  bool empty() const { return pixels.empty(); }
  const uint8_t* at(int x, int y) const { return &pixels[(size_t(y) * width + x) * channels]; }
};

// Reads any OpenImageIO format as 8-bit, keeping up to `max_channels` channels.
// Throws std::runtime_error naming the file and the problem.
// Images larger than this are refused from their header, before any allocation.
inline constexpr int64_t kMaxImagePixels = int64_t(8192) * 8192;
Image8 read_image8(const std::string& path, int max_channels = 4);
// The image as 3-channel RGB: grey (1 or 2 channels) replicated, alpha dropped.
Image8 to_rgb(const Image8& img);
// Writes 8-bit pixels; the format follows the extension. Written to a temporary name and
// renamed, so a failed write leaves nothing half-written.
void write_image8(const std::string& path, const Image8& img);
// Writes a single-channel 16-bit image (BOP depth maps), atomically like write_image8.
void write_image16(const std::string& path, int width, int height, const std::vector<uint16_t>& pixels);
// Bilinear resize as PIL's Image.resize(BILINEAR) does it (the preprocessing pretrained
// classifiers are checked with): a triangle filter widened by the scale when shrinking,
// horizontal pass first, 8-bit rounding between the passes. RGB(A) -> RGB.
Image8 resize_bilinear_pil(const Image8& img, int w, int h);

// Reads a single-channel 16-bit image (BOP depth maps).
std::vector<uint16_t> read_image16(const std::string& path, int* width, int* height);

}  // namespace osop
