// Backgrounds and textures for synthetic images (osop synth, the trainer): procedural
// patterns (stripes, checks, smooth waves, value noise) or random crops of photos.
// Photos are read once and kept downscaled, so that drawing a background costs a crop.
#pragma once

#include <Eigen/Core>
#include <random>
#include <string>
#include <vector>

#include "io/image.hpp"

namespace osop {

// A procedural RGB pattern of w x h.
Image8 procedural_texture(int w, int h, std::mt19937_64& rng);

// Every .png/.jpg/.jpeg below `dir`, sorted; throws naming `dir` if it is missing or has none.
std::vector<std::string> list_images(const std::string& dir);

// A uniformly random rotation.
Eigen::Matrix3d random_rotation(std::mt19937_64& rng);

class BackgroundSource {
 public:
  // No photos: procedural patterns only. Photos are downscaled to at most `max_side`.
  explicit BackgroundSource(const std::vector<std::string>& photos = {}, int max_side = 1024);
  // A w x h RGB background: a random crop (random scale) of a photo, or, with
  // probability `procedural_share` (always without photos), a procedural pattern.
  Image8 draw(int w, int h, std::mt19937_64& rng, double procedural_share = 0.0) const;
  size_t photos() const { return photos_.size(); }

 private:
  std::vector<Image8> photos_;
};

}  // namespace osop
