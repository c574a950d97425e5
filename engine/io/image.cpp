#include "io/image.hpp"

#include "io/text_file.hpp"

#include <algorithm>
#include <cmath>

#include <OpenImageIO/imageio.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <stdexcept>

namespace osop {

namespace {
// The header's size, checked before anything is allocated (a 74-byte PNG may claim 100000^2).
void check_size(const std::string& path, const OIIO::ImageSpec& spec) {
  if (spec.width <= 0 || spec.height <= 0 || spec.nchannels <= 0) throw std::runtime_error("image '" + path + "' has no pixels");
  if (int64_t(spec.width) * spec.height > kMaxImagePixels)
    throw std::runtime_error("image '" + path + "' is " + std::to_string(spec.width) + "x" + std::to_string(spec.height) +
                             ": more than osop's limit of " + std::to_string(kMaxImagePixels / 1000000) + " megapixels (8192 x 8192)");
}
// OpenImageIO 2.4's JPEG reader compares each saved APP1 and APP13 segment with its known
// identifiers ("Exif", XMP's URI, "Photoshop 3.0") by strcmp, so a segment with no zero
// byte makes it read past libjpeg's buffer (found by fuzz_image). Every identifier those
// segments carry by convention ends in a zero byte, so such a file is malformed: refused
// here, before OpenImageIO sees it. The markers are walked as libjpeg's next_marker walks
// them (bytes before a 0xFF skipped, fill bytes skipped) up to the start of scan. Applies
// to any file that starts as a JPEG, whatever its extension (OpenImageIO tries every format).
void check_jpeg_segments(const std::string& path) {
  std::ifstream f(path, std::ios::binary);  // f.get(): a byte, or -1 at the end
  if (f.get() != 0xFF || f.get() != 0xD8) return;
  for (;;) {
    int c = f.get();
    while (c != -1 && c != 0xFF) c = f.get();  // libjpeg skips (and warns of) stray bytes
    while (c == 0xFF) c = f.get();             // fill bytes
    if (c <= 0) {
      if (c == -1) return;
      continue;  // 0xFF00 is not a marker
    }
    if (c == 0xD9 || c == 0xDA || (c >= 0xD0 && c <= 0xD8) || c == 0x01) return;  // EOI, SOS, or no length
    const int hi = f.get(), lo = f.get();
    if (lo < 0) return;
    const int length = hi * 256 + lo - 2;
    if (length < 0) return;  // libjpeg refuses it itself
    const std::streamoff at = f.tellg();
    if (c == 0xE1 || c == 0xED) {
      std::vector<char> data(static_cast<size_t>(length));
      f.read(data.data(), length);
      const auto end = data.begin() + f.gcount();
      if (std::find(data.begin(), end, '\0') == end)
        throw std::runtime_error("image '" + path + "' is a malformed JPEG: its APP" + std::to_string(c - 0xE0) +
                                 " segment at byte " + std::to_string(at - 4) + " has no zero-terminated identifier");
      if (f.gcount() < length) return;
    } else if (!f.seekg(length, std::ios::cur)) {
      return;
    }
  }
}

// Opens an image for reading, or throws naming the file and what is wrong with it.
std::unique_ptr<OIIO::ImageInput> open_image(const std::string& path) {
  check_jpeg_segments(path);
  auto in = OIIO::ImageInput::open(path);
  if (!in) throw std::runtime_error("cannot read image '" + path + "': " + OIIO::geterror());
  return in;
}
}  // namespace

Image8 read_image8(const std::string& path, int max_channels) {
  auto in = open_image(path);
  const OIIO::ImageSpec& spec = in->spec();
  check_size(path, spec);
  Image8 img;
  img.width = spec.width;
  img.height = spec.height;
  img.channels = std::min(spec.nchannels, max_channels);
  img.pixels.resize(size_t(img.width) * img.height * img.channels);
  if (!in->read_image(0, 0, 0, img.channels, OIIO::TypeDesc::UINT8, img.pixels.data()))
    throw std::runtime_error("cannot decode image '" + path + "': " + in->geterror());
  return img;
}

namespace {

// Writes to a hidden temporary name in the same folder, then renames into place.
void write_atomic(const std::string& path, int w, int h, int channels, OIIO::TypeDesc type, const void* data) {
  const std::filesystem::path final_path(path);
  check_output_target(path);
  const std::string tmp = unique_temp_path(path);
  auto out = OIIO::ImageOutput::create(path);
  if (!out) throw std::runtime_error("no image writer for '" + path + "': " + OIIO::geterror());
  OIIO::ImageSpec spec(w, h, channels, type);
  if (!out->open(tmp, spec) || !out->write_image(type, data) || !out->close()) {
    std::remove(tmp.c_str());
    throw std::runtime_error("cannot write image '" + path + "': " + out->geterror());
  }
  std::filesystem::rename(tmp, final_path);
}

}  // namespace

void write_image8(const std::string& path, const Image8& img) {
  if (img.empty()) throw std::runtime_error("write_image8('" + path + "'): empty image");
  write_atomic(path, img.width, img.height, img.channels, OIIO::TypeDesc::UINT8, img.pixels.data());
}

void write_image16(const std::string& path, int width, int height, const std::vector<uint16_t>& pixels) {
  if (pixels.size() != size_t(width) * height) throw std::runtime_error("write_image16('" + path + "'): size mismatch");
  write_atomic(path, width, height, 1, OIIO::TypeDesc::UINT16, pixels.data());
}

std::vector<uint16_t> read_image16(const std::string& path, int* width, int* height) {
  auto in = open_image(path);
  const OIIO::ImageSpec& spec = in->spec();
  check_size(path, spec);
  // A depth map is one channel of 16-bit (or wider) integers: an 8-bit or colour image
  // given as depth is a mistake, not a coarse depth map.
  if (spec.nchannels != 1)
    throw std::runtime_error("depth image '" + path + "' has " + std::to_string(spec.nchannels) + " channels; a depth map has one");
  if (spec.format == OIIO::TypeDesc::UINT8 || spec.format == OIIO::TypeDesc::INT8)
    throw std::runtime_error("depth image '" + path + "' is 8-bit; a depth map is 16-bit (values in depth_scale units)");
  *width = spec.width;
  *height = spec.height;
  std::vector<uint16_t> px(size_t(spec.width) * spec.height);
  if (!in->read_image(0, 0, 0, 1, OIIO::TypeDesc::UINT16, px.data()))
    throw std::runtime_error("cannot decode image '" + path + "': " + in->geterror());
  return px;
}

namespace {
// One separable pass of PIL's resampling (ImagingResampleHorizontal/Vertical): output
// sample i is centred at (i + 0.5) * scale in the input, the triangle's support is
// max(scale, 1), weights normalised over the taps inside the image.
struct Taps {
  std::vector<int> first;
  std::vector<std::vector<double>> w;
};
Taps triangle_taps(int in, int out) {
  const double scale = double(in) / out, fs = std::max(scale, 1.0), support = fs;
  Taps t;
  for (int i = 0; i < out; ++i) {
    const double centre = (i + 0.5) * scale;
    const int x0 = std::max(int(centre - support + 0.5), 0), x1 = std::min(int(centre + support + 0.5), in);
    std::vector<double> w;
    double sum = 0;
    for (int x = x0; x < x1; ++x) {
      const double d = std::abs((x - centre + 0.5) / fs);
      w.push_back(d < 1 ? 1 - d : 0), sum += w.back();
    }
    for (double& v : w) v = sum > 0 ? v / sum : 0;
    t.first.push_back(x0), t.w.push_back(std::move(w));
  }
  return t;
}
uint8_t to_u8(double v) { return uint8_t(std::clamp(std::lround(v), 0L, 255L)); }
}  // namespace

Image8 to_rgb(const Image8& img) {
  if (img.channels == 3) return img;
  if (img.channels < 1) throw std::invalid_argument("to_rgb: an image without channels");
  Image8 out{img.width, img.height, 3, std::vector<uint8_t>(size_t(img.width) * img.height * 3)};
  for (size_t p = 0; p < size_t(img.width) * img.height; ++p)
    for (int c = 0; c < 3; ++c) out.pixels[p * 3 + c] = img.pixels[p * img.channels + (img.channels >= 3 ? c : 0)];
  return out;
}

Image8 resize_bilinear_pil(const Image8& img, int w, int h) {
  if (img.channels < 3 || w <= 0 || h <= 0) throw std::invalid_argument("resize_bilinear_pil: need an RGB image and a positive size");
  const Taps tx = triangle_taps(img.width, w), ty = triangle_taps(img.height, h);
  std::vector<uint8_t> mid(size_t(w) * img.height * 3);
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c) {
        double acc = 0;
        for (size_t k = 0; k < tx.w[size_t(x)].size(); ++k) acc += tx.w[size_t(x)][k] * img.at(tx.first[size_t(x)] + int(k), y)[c];
        mid[(size_t(y) * w + x) * 3 + c] = to_u8(acc);
      }
  Image8 out{w, h, 3, std::vector<uint8_t>(size_t(w) * h * 3)};
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c) {
        double acc = 0;
        for (size_t k = 0; k < ty.w[size_t(y)].size(); ++k)
          acc += ty.w[size_t(y)][k] * mid[(size_t(ty.first[size_t(y)] + int(k)) * w + x) * 3 + c];
        out.pixels[(size_t(y) * w + x) * 3 + c] = to_u8(acc);
      }
  return out;
}

}  // namespace osop
