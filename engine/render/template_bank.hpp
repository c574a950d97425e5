// The TemplateBank: every template of one object — pose, crop intrinsics, and (unless the
// bank is slim) its rgb, mask and object-coordinate (xyz) maps — as produced by onboarding
// and cached on disk.
//
// File format (version 3, little-endian): a fixed header, then the payload
//   poses      count x 12 float   (R row-major, t in mm)
//   cameras    count x 4 float    (fx fy cx cy of the size x size crop)
// and, when the header says the maps are stored,
//   rgb        count x size^2 x 3 uint8
//   mask       count x size^2     uint8 (255 on the object)
//   xyz        count x size^2 x 3 float16 (model frame, mm; 0 off the object)
// A slim bank (no maps: 64 bytes a template instead of 41 KB at 64^2) is what the
// estimator's cache keeps: the maps of the few templates a hypothesis needs are rendered
// again on demand from the stored pose and camera (render_bank_templates), which gives the
// same pixels, since onboarding renders from the same float-rounded poses.
// The header records the model file's hash and the onboarding parameters (a bank built
// from another model or other parameters is stale) and an XXH3 hash of the header and
// payload (a bank any of whose bytes changed is corrupt). Writes go to a temporary file that is renamed into place.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "io/image.hpp"
#include "geometry/camera.hpp"
#include "render/view_sampling.hpp"

namespace osop {

class BankError : public std::runtime_error {
 public:
  explicit BankError(const std::string& what) : std::runtime_error(what) {}
};

struct TemplateBank {
  static constexpr uint32_t kVersion = 4;  // the file format. 2: the framing of the templates; 3: slim banks; 4: the header hashed too
  // What the templates are (the same poses and pixels): what caches computed from them are
  // keyed by. 3 since the bbox framing; a format change alone leaves it.
  static constexpr uint32_t kContentVersion = 3;
  std::string model_path;
  uint64_t model_hash = 0;
  TemplateViewOptions options;
  double diameter = 0;
  Eigen::Vector3f bbox_min{0, 0, 0}, bbox_max{0, 0, 0};
  std::vector<TemplateView> views;  // poses, cameras and view / in-plane indices
  std::vector<uint8_t> rgb, mask;
  std::vector<Eigen::half> xyz;

  size_t count() const { return views.size(); }
  bool has_maps() const { return !mask.empty(); }
  void drop_maps() { rgb = {}, mask = {}, xyz = {}; }  // what a slim bank keeps
  size_t pixels() const { return size_t(options.size) * options.size; }
  const uint8_t* rgb_of(size_t i) const { return rgb.data() + i * pixels() * 3; }
  const uint8_t* mask_of(size_t i) const { return mask.data() + i * pixels(); }
  const Eigen::half* xyz_of(size_t i) const { return xyz.data() + i * pixels() * 3; }
  Image8 rgb_image(size_t i) const {  // template i as an RGB image (black background)
    return {options.size, options.size, 3, std::vector<uint8_t>(rgb_of(i), rgb_of(i) + pixels() * 3)};
  }

  void save(const std::string& path) const;
  static TemplateBank load(const std::string& path);
  // Header only (cheap): model hash and parameters, to decide whether a cache is current.
  static TemplateBank load_header(const std::string& path);
};

uint64_t hash_file(const std::string& path);  // XXH3-64 of the file's bytes

}  // namespace osop
