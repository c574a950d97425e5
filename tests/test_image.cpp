// Image readers on hostile files (sizes are checked from the header before anything is
// allocated; depth maps must be one 16-bit channel) and the writers every output goes
// through (io/text_file.hpp).
#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <tuple>
#include <vector>

#include "io/image.hpp"
#include "io/text_file.hpp"
#include "jpeg_samples.hpp"

#include <sys/stat.h>
#include <unistd.h>

namespace osop::test {
namespace {

namespace fs = std::filesystem;

uint32_t crc32(const uint8_t* p, size_t n) {  // PNG's CRC (ISO 3309)
  uint32_t c = 0xffffffffu;
  for (size_t i = 0; i < n; ++i) {
    c ^= p[i];
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xedb88320u & (0u - (c & 1u)));
  }
  return c ^ 0xffffffffu;
}

void put32(std::vector<uint8_t>& v, uint32_t x) {
  for (int s = 24; s >= 0; s -= 8) v.push_back(uint8_t(x >> s));
}

// A valid PNG signature and IHDR claiming w x h RGB, then an empty IDAT and IEND: a few
// dozen bytes that ask for w * h * 3 bytes.
fs::path tiny_png_claiming(uint32_t w, uint32_t h, const std::string& name) {
  std::vector<uint8_t> f{0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  const auto chunk = [&](const char* type, const std::vector<uint8_t>& data) {
    put32(f, uint32_t(data.size()));
    std::vector<uint8_t> td(type, type + 4);
    td.insert(td.end(), data.begin(), data.end());
    f.insert(f.end(), td.begin(), td.end());
    put32(f, crc32(td.data(), td.size()));
  };
  std::vector<uint8_t> ihdr;
  put32(ihdr, w), put32(ihdr, h);
  ihdr.insert(ihdr.end(), {8, 2, 0, 0, 0});  // 8-bit RGB
  chunk("IHDR", ihdr);
  chunk("IDAT", {});
  chunk("IEND", {});
  const fs::path p = fs::temp_directory_path() / name;
  std::ofstream(p, std::ios::binary).write(reinterpret_cast<const char*>(f.data()), std::streamsize(f.size()));
  return p;
}

TEST(Image, HugeHeaderIsRefusedBeforeAllocating) {
  const fs::path p = tiny_png_claiming(100000, 100000, "osop_huge_header.png");
  ASSERT_LT(fs::file_size(p), 100u);
  try {
    read_image8(p.string(), 3);
    FAIL() << "a 100000^2 header was accepted";
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("osop_huge_header.png"), std::string::npos) << m;
    EXPECT_NE(m.find("100000x100000"), std::string::npos) << m;
    EXPECT_NE(m.find("megapixels"), std::string::npos) << m;
  }
  int w = 0, h = 0;
  EXPECT_THROW(read_image16(p.string(), &w, &h), std::runtime_error);
}

TEST(Image, DepthMustBeOneSixteenBitChannel) {
  const fs::path rgb = fs::temp_directory_path() / "osop_rgb_as_depth.png";
  write_image8(rgb.string(), Image8{8, 8, 3, std::vector<uint8_t>(8 * 8 * 3, 7)});
  const fs::path grey = fs::temp_directory_path() / "osop_grey8_as_depth.png";
  write_image8(grey.string(), Image8{8, 8, 1, std::vector<uint8_t>(8 * 8, 7)});
  int w = 0, h = 0;
  for (const auto& [p, needle] : {std::pair{rgb, std::string("3 channels")}, std::pair{grey, std::string("8-bit")}}) {
    try {
      read_image16(p.string(), &w, &h);
      ADD_FAILURE() << p << " was read as depth";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  }
  const fs::path d16 = fs::temp_directory_path() / "osop_depth16.png";
  write_image16(d16.string(), 8, 8, std::vector<uint16_t>(64, 1234));
  const auto d = read_image16(d16.string(), &w, &h);
  ASSERT_EQ(d.size(), 64u);
  EXPECT_EQ(d[5], 1234);
}

// A small JPEG with a segment (marker, then payload) spliced in after its SOI marker.
fs::path jpeg_with_segment(const std::string& name, uint8_t marker, const std::string& payload, const std::string& stray = "") {
  const fs::path plain = fs::temp_directory_path() / "osop_plain.jpg";
  Image8 img{8, 6, 3, std::vector<uint8_t>(8 * 6 * 3)};
  for (size_t i = 0; i < img.pixels.size(); ++i) img.pixels[i] = uint8_t(i * 5);
  write_image8(plain.string(), img);
  const fs::path p = fs::temp_directory_path() / name;
  write_jpeg_with_segment(plain, p, marker, payload, stray);
  return p;
}

// OpenImageIO 2.4 strcmp's APP1 and APP13 identifiers, reading past a segment with no zero
// byte (fuzz_image found it): osop refuses such files by name, whatever their extension,
// and still reads the well-formed ones.
TEST(Image, JpegSegmentWithoutTerminatedIdentifierIsRefused) {
  const Image8 ok = read_image8(jpeg_with_segment("osop_exif.jpg", 0xE1, kExifPayload).string(), 3);
  EXPECT_EQ(ok.width, 8);
  EXPECT_EQ(ok.height, 6);
  const std::string unterminated = "E" + std::string(40, '{') + "xif";
  const std::vector<std::tuple<fs::path, std::string>> bad{
      {jpeg_with_segment("osop_app1.jpg", 0xE1, unterminated), "APP1"},
      {jpeg_with_segment("osop_app1_as.png", 0xE1, unterminated), "APP1"},
      {jpeg_with_segment("osop_app13.jpg", 0xED, "Photoshop 3.0"), "APP13"},
      {jpeg_with_segment("osop_app1_stray.jpg", 0xE1, "Exif", std::string("\x12\x34\xFF", 3)), "APP1"},
  };
  for (const auto& [p, needle] : bad) {
    for (int depth = 0; depth < 2; ++depth) {
      try {
        int w = 0, h = 0;
        if (depth) read_image16(p.string(), &w, &h);
        else read_image8(p.string(), 3);
        ADD_FAILURE() << p << " was read";
      } catch (const std::runtime_error& e) {
        const std::string m = e.what();
        EXPECT_NE(m.find(p.filename().string()), std::string::npos) << m;
        EXPECT_NE(m.find("malformed JPEG"), std::string::npos) << m;
        EXPECT_NE(m.find(needle + " segment"), std::string::npos) << m;
      }
    }
  }
}

TEST(Image, GreyPhotoBecomesGreyRgb) {
  const Image8 g{4, 2, 1, {0, 50, 100, 150, 200, 250, 10, 20}};
  const Image8 rgb = to_rgb(g);
  ASSERT_EQ(rgb.channels, 3);
  EXPECT_EQ(rgb.pixels[3 * 3 + 0], 150);
  EXPECT_EQ(rgb.pixels[3 * 3 + 2], 150);
}

// Outputs: a symlink, FIFO or directory as the target is refused (renaming a temporary
// over it replaced it before), a failed write leaves no temporary, temporaries are unique.
TEST(Output, NonRegularTargetsAndFailedWrites) {
  const fs::path dir = fs::temp_directory_path() / ("osop_out_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path real = dir / "real.txt", link = dir / "link.txt", fifo = dir / "fifo.txt";
  write_text_atomic(real.string(), "keep\n");
  fs::create_symlink(real, link);
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  for (const auto& [p, needle] : {std::pair{link, std::string("symbolic link")}, std::pair{fifo, std::string("not a regular file")},
                                  std::pair{dir, std::string("not a regular file")}}) {
    try {
      write_text_atomic(p.string(), "x");
      ADD_FAILURE() << p << " was written";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  }
  EXPECT_TRUE(fs::is_symlink(fs::symlink_status(link)));
  EXPECT_TRUE(fs::is_fifo(fs::status(fifo)));
  std::ifstream kept(real);
  std::string line;
  std::getline(kept, line);
  EXPECT_EQ(line, "keep");
  // A writer that fails half-way: the target is untouched and no temporary is left.
  EXPECT_THROW(write_file_atomic(real.string(), [](std::ostream& o) { o << "half"; throw std::runtime_error("boom"); }), std::runtime_error);
  size_t files = 0;
  for (const auto& e : fs::directory_iterator(dir)) (void)e, ++files;
  EXPECT_EQ(files, 3u) << "a temporary was left behind";
  EXPECT_NE(unique_temp_path(real.string()), unique_temp_path(real.string()));
  // Writing a result over an input is refused, by any path to it.
  EXPECT_THROW(check_not_an_input((dir / "." / "real.txt").string(), {real.string()}), std::runtime_error);
  EXPECT_NO_THROW(check_not_an_input((dir / "new.txt").string(), {real.string()}));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace osop::test
