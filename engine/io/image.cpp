#include "io/image.hpp"

#include <OpenImageIO/imageio.h>

#include <cstdio>
#include <filesystem>
#include <stdexcept>

namespace osop {

Image8 read_image8(const std::string& path, int max_channels) {
  auto in = OIIO::ImageInput::open(path);
  if (!in) throw std::runtime_error("cannot read image '" + path + "': " + OIIO::geterror());
  const OIIO::ImageSpec& spec = in->spec();
  if (spec.width <= 0 || spec.height <= 0 || spec.nchannels <= 0)
    throw std::runtime_error("image '" + path + "' has no pixels");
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
  std::string name = ".";  // built by appends: GCC 12 warns falsely (-Wrestrict) on "." + string
  name += final_path.filename().string();
  name += ".tmp";
  name += final_path.extension().string();
  const std::string tmp = (final_path.parent_path() / name).string();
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
  auto in = OIIO::ImageInput::open(path);
  if (!in) throw std::runtime_error("cannot read image '" + path + "': " + OIIO::geterror());
  const OIIO::ImageSpec& spec = in->spec();
  *width = spec.width;
  *height = spec.height;
  std::vector<uint16_t> px(size_t(spec.width) * spec.height);
  if (!in->read_image(0, 0, 0, 1, OIIO::TypeDesc::UINT16, px.data()))
    throw std::runtime_error("cannot decode image '" + path + "': " + in->geterror());
  return px;
}

}  // namespace osop
