#include "render/template_bank.hpp"

#include "io/text_file.hpp"

#include <xxhash.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>

namespace osop {
namespace {

constexpr char kMagic[8] = {'O', 'S', 'O', 'P', 'B', 'N', 'K', '1'};

#pragma pack(push, 1)
struct Header {
  char magic[8];
  uint32_t version;
  uint32_t header_bytes;
  uint64_t model_hash;
  uint32_t views, inplane, size, count;
  double distance_factor, fill, diameter;
  uint32_t framing;  // TemplateViewOptions::Framing
  double crop_fill;
  float bbox_min[3], bbox_max[3];
  uint64_t payload_bytes;
  uint64_t payload_hash;
  uint32_t maps;  // 1: the rgb, mask and xyz maps follow the cameras; 0: a slim bank
  char model_path[512];
};
#pragma pack(pop)

// Per template a pose (12 floats) and intrinsics (4 floats), and with maps per pixel RGB,
// mask and float16 object coordinates. In double: a hostile header's counts may overflow size_t.
double payload_bytes(double count, double pixels, bool maps) {
  return count * (12 * 4 + 4 * 4 + (maps ? pixels * (3 + 1 + 3 * 2) : 0.0));
}

Header read_header(std::ifstream& in, const std::string& path) {
  Header h{};
  if (!in.read(reinterpret_cast<char*>(&h), sizeof h))
    throw BankError("template bank '" + path + "' is truncated (no complete header)");
  if (std::memcmp(h.magic, kMagic, 8) != 0) throw BankError("'" + path + "' is not an osop template bank");
  if (h.version != TemplateBank::kVersion || h.header_bytes != sizeof h)
    throw BankError("template bank '" + path + "' has version " + std::to_string(h.version) + ", this osop reads " +
                    std::to_string(TemplateBank::kVersion) + ": rebuild it with `osop onboard`");
  // The counts are checked against the file's real size before anything is allocated
  // (found by fuzz_template_bank: a 1 KB file claiming 2^32 templates asked for 580 GB).
  if (h.size < 1 || h.size > 4096 || h.inplane < 1)
    throw BankError("template bank '" + path + "' is corrupt: template size " + std::to_string(h.size) + ", " +
                    std::to_string(h.inplane) + " in-plane rotations");
  if (h.maps > 1) throw BankError("template bank '" + path + "' is corrupt: maps flag " + std::to_string(h.maps));
  const double expected = payload_bytes(h.count, double(h.size) * h.size, h.maps == 1);
  if (double(h.payload_bytes) != expected)
    throw BankError("template bank '" + path + "' is corrupt: payload size does not match its header");
  const auto file_size = std::filesystem::file_size(path);
  if (double(file_size) != double(sizeof(Header)) + expected)
    throw BankError("template bank '" + path + "' is truncated or has trailing bytes (" + std::to_string(file_size) +
                    " bytes, expected " + std::to_string(sizeof(Header) + h.payload_bytes) + ")");
  return h;
}

}  // namespace

uint64_t hash_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw BankError("cannot read '" + path + "'");
  XXH3_state_t* st = XXH3_createState();
  XXH3_64bits_reset(st);
  std::vector<char> buf(1 << 20);
  while (in) {
    in.read(buf.data(), buf.size());
    XXH3_64bits_update(st, buf.data(), size_t(in.gcount()));
  }
  const uint64_t h = XXH3_64bits_digest(st);
  XXH3_freeState(st);
  return h;
}

void TemplateBank::save(const std::string& path) const {
  const size_t n = count(), px = pixels();
  const bool maps = has_maps();
  if (maps && (rgb.size() != n * px * 3 || mask.size() != n * px || xyz.size() != n * px * 3))
    throw BankError("template bank: map sizes do not match " + std::to_string(n) + " templates");
  std::vector<float> poses(n * 12), cams(n * 4);
  for (size_t i = 0; i < n; ++i) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) poses[i * 12 + r * 3 + c] = float(views[i].pose.R(r, c));
      poses[i * 12 + 9 + r] = float(views[i].pose.t[r]);
    }
    const Intrinsics& k = views[i].camera;
    cams[i * 4] = float(k.fx), cams[i * 4 + 1] = float(k.fy), cams[i * 4 + 2] = float(k.cx), cams[i * 4 + 3] = float(k.cy);
  }
  Header h{};
  std::memcpy(h.magic, kMagic, 8);
  h.version = kVersion;
  h.header_bytes = sizeof h;
  h.model_hash = model_hash;
  h.views = options.views, h.inplane = options.inplane, h.size = options.size, h.count = uint32_t(n);
  h.distance_factor = options.distance_factor, h.fill = options.fill, h.diameter = diameter;
  h.framing = uint32_t(options.framing), h.crop_fill = options.crop_fill;
  for (int i = 0; i < 3; ++i) h.bbox_min[i] = bbox_min[i], h.bbox_max[i] = bbox_max[i];
  h.maps = maps ? 1 : 0;
  h.payload_bytes = uint64_t(payload_bytes(double(n), double(px), maps));
  std::snprintf(h.model_path, sizeof h.model_path, "%s", model_path.c_str());
  XXH3_state_t* st = XXH3_createState();
  XXH3_64bits_reset(st);
  XXH3_64bits_update(st, &h, sizeof h);  // the header too (payload_hash still 0): every byte of the file is checked
  const std::pair<const void*, size_t> parts[] = {{poses.data(), poses.size() * 4}, {cams.data(), cams.size() * 4},
                                                  {rgb.data(), rgb.size()}, {mask.data(), mask.size()},
                                                  {xyz.data(), xyz.size() * 2}};  // empty in a slim bank
  for (const auto& [p, sz] : parts) XXH3_64bits_update(st, p, sz);
  h.payload_hash = XXH3_64bits_digest(st);
  XXH3_freeState(st);

  const std::filesystem::path final_path(path);
  if (final_path.has_parent_path()) std::filesystem::create_directories(final_path.parent_path());
  try {
    write_file_atomic(path, [&](std::ostream& out) {
      out.write(reinterpret_cast<const char*>(&h), sizeof h);
      for (const auto& [p, sz] : parts) out.write(static_cast<const char*>(p), std::streamsize(sz));
    }, "template bank");
  } catch (const std::runtime_error& e) {
    throw BankError(e.what());
  }
}

TemplateBank TemplateBank::load_header(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw BankError("template bank '" + path + "' does not exist or cannot be read");
  const Header h = read_header(in, path);
  TemplateBank b;
  b.model_path = std::string(h.model_path, strnlen(h.model_path, sizeof h.model_path));
  b.model_hash = h.model_hash;
  b.options.views = int(h.views), b.options.inplane = int(h.inplane), b.options.size = int(h.size);
  b.options.distance_factor = h.distance_factor, b.options.fill = h.fill;
  b.options.framing = TemplateViewOptions::Framing(h.framing), b.options.crop_fill = h.crop_fill;
  b.diameter = h.diameter;
  for (int i = 0; i < 3; ++i) b.bbox_min[i] = h.bbox_min[i], b.bbox_max[i] = h.bbox_max[i];
  b.views.resize(h.count);
  return b;
}

TemplateBank TemplateBank::load(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw BankError("template bank '" + path + "' does not exist or cannot be read");
  const Header h = read_header(in, path);
  TemplateBank b = load_header(path);
  const size_t n = h.count, px = size_t(h.size) * h.size;  // sizes checked by read_header
  std::vector<float> poses(n * 12), cams(n * 4);
  if (h.maps) {
    b.rgb.resize(n * px * 3);
    b.mask.resize(n * px);
    b.xyz.resize(n * px * 3);
  }
  const std::pair<void*, size_t> parts[] = {{poses.data(), poses.size() * 4}, {cams.data(), cams.size() * 4},
                                            {b.rgb.data(), b.rgb.size()}, {b.mask.data(), b.mask.size()},
                                            {b.xyz.data(), b.xyz.size() * 2}};
  XXH3_state_t* st = XXH3_createState();
  XXH3_64bits_reset(st);
  Header unhashed = h;  // the header as hashed on save: every byte but the hash itself
  unhashed.payload_hash = 0;
  XXH3_64bits_update(st, &unhashed, sizeof unhashed);
  for (const auto& [p, sz] : parts) {
    in.read(static_cast<char*>(p), std::streamsize(sz));
    XXH3_64bits_update(st, p, sz);
  }
  const uint64_t got = XXH3_64bits_digest(st);
  XXH3_freeState(st);
  if (!in || got != h.payload_hash)
    throw BankError("template bank '" + path + "' is corrupt (checksum mismatch): rebuild it with `osop onboard`");
  for (size_t i = 0; i < n; ++i) {
    TemplateView& t = b.views[i];
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) t.pose.R(r, c) = poses[i * 12 + r * 3 + c];
      t.pose.t[r] = poses[i * 12 + 9 + r];
    }
    t.camera = {cams[i * 4], cams[i * 4 + 1], cams[i * 4 + 2], cams[i * 4 + 3]};
    t.view = int(i / h.inplane);
    t.inplane = int(i % h.inplane);
  }
  return b;
}

}  // namespace osop
