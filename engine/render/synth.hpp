// Synthetic scenes in BOP format, rendered by osop's rasterizer: several objects from a
// folder of meshes with random poses resting on (or floating above) a table plane, seen by
// a random camera with random intrinsics and light, over a procedural or photographic
// background. Written per scene folder (BOP layout):
//   rgb/IMG.png, depth/IMG.png (uint16, depth_scale 0.1 mm; 0 where nothing was rendered),
//   mask/IMG_GT.png (the whole silhouette), mask_visib/IMG_GT.png (its visible part),
//   scene_gt.json, scene_camera.json, scene_gt_info.json (bbox_obj over the silhouette on
//   a 3x canvas as the BOP toolkit computes it, bbox_visib, px counts, visib_fract),
// plus, at the dataset root, models/obj_NNNNNN.ply (the meshes in mm as BOP PLYs) with
// models/models_info.json (diameters and boxes), camera.json and test_targets_bop19.json
// (every object with a visible instance; inst_count = its visible instances), so that
// `osop eval` scores estimates on it directly.
// Object ids come from BOP file names (obj_000005.ply -> 5), else from the sorted order.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <random>
#include <vector>

#include "io/image.hpp"
#include "geometry/camera.hpp"
#include "vk/fwd.hpp"

namespace osop {

class Rasterizer;

struct SynthOptions {
  std::string models_dir;
  std::string out_dir;
  std::string split = "test";
  std::string backgrounds_dir;  // photos; empty: procedural textures
  int scenes = 1;
  int images = 10;              // per scene
  int objects = 3;              // per image (drawn with replacement from the folder)
  int width = 640, height = 480;
  uint64_t seed = 0;
  double unit_to_mm = 1.0;      // scale of the model files (1000 for models in metres)
  // A camera's look on every image (apply_camera_effects): colour cast, exposure, defocus
  // blur, sensor noise. Drawn from their own generator, so the scenes (poses, objects,
  // cameras) of a seed stay the same with or without them.
  bool camera_effects = false;
  // Each object's size in the image: where max > 0, every instance is moved along its
  // viewing ray (its place in the image and its rotation kept) to the distance at which its
  // diameter projects to a size drawn log-uniformly in [min, max] pixels (f x diameter /
  // depth of its bounding box's centre), so that a set's sizes follow a camera's, whatever
  // the objects' own sizes. Drawn from their own generator: the scenes of a seed are the
  // same but for the distances. 0, 0: as the table and camera place them.
  double object_px_min = 0, object_px_max = 0;
  std::function<void(size_t, size_t)> progress;  // (images written, images in all), or empty
};

struct SynthStats {
  int images = 0;
  int instances = 0;
  double seconds = 0;
};

// Per-channel gain (colour cast and exposure, 0.75-1.25), a Gaussian blur of sigma
// 0.3-1.2 px, and Gaussian sensor noise of sigma 2-6 grey levels, in that order.
void apply_camera_effects(Image8& rgb, std::mt19937_64& rng);

SynthStats synthesize(vk::Context& ctx, vk::Scheduler& sched, const SynthOptions& options);

// One object alone at `pose`, rendered over a procedural background: RGB and depth (mm,
// 0 off the object). The demo's and the end-to-end test's scene.
struct ObjectScene {
  Image8 rgb;
  std::vector<float> depth;
};
ObjectScene render_object_scene(Rasterizer& raster, int mesh, const Intrinsics& K, const Pose& pose, int width, int height,
                                std::mt19937_64& rng);

}  // namespace osop
