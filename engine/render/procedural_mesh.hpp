// Procedurally generated training objects: boxes, cylinders, frusta, ellipsoids, tori and
// compounds of two or three of them (interpenetrating parts read as one object in a
// render), UV-mapped with a procedural or photographic texture. Sizes span 60-250 mm, the
// range of tabletop objects. Deterministic for a given generator state.
#pragma once

#include <random>

#include "render/backgrounds.hpp"
#include "render/mesh.hpp"

namespace osop {

Mesh procedural_mesh(std::mt19937_64& rng, const BackgroundSource& textures);

}  // namespace osop
