// Training data for osop-train, rendered by osop's own rasterizer (lavapipe here):
//   - the training objects: mesh folders (YCB) plus procedural shapes with random textures;
//     LM-O models are refused (they are the unseen test objects);
//   - pairs: a 64x64 object crop in a random pose (jittered scale and shift, random light,
//     photo or procedural background, occluders in front) and a template of the same
//     object 0-25 degrees away rendered exactly as the bank renders templates (black
//     background, default light): the backbone's correspondence objective, stage 2's
//     anchor/puller and stage 3's patch/template;
//   - scenes: 128x128 images with a target object (absent in 10 %) among up to three
//     distractors, with the target's visible mask: stage 1;
//   - descriptor templates: the stage-1 grid (arch.hpp) of every training object.
// Every set is a bundle of CPU tensors cached in the run folder (torch::save), so that a
// resumed run trains on the same data.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <string>
#include <vector>

#include "render/backgrounds.hpp"
#include "render/mesh.hpp"
#include "render/rasterizer.hpp"
#include "render/view_sampling.hpp"
#include "vk/fwd.hpp"

namespace osop::train {

struct TrainObject {
  std::string name;
  Mesh mesh;
  int raster = 0;  // index in the rasterizer
  TemplateFrame frame;  // template camera (64 x 64)
};

struct ObjectSetOptions {
  std::vector<std::string> mesh_dirs;  // folders searched recursively for .obj/.ply/.gltf/.glb
  LengthUnit unit = LengthUnit::Metre;  // of the folders' meshes (YCB: metres)
  int procedural = 30;
  uint64_t seed = 1;
};

class ObjectSet {
 public:
  ObjectSet(vk::Context& ctx, vk::Scheduler& sched, const ObjectSetOptions& o, const BackgroundSource& textures);
  Rasterizer& raster() { return raster_; }
  const std::vector<TrainObject>& objects() const { return objects_; }
  size_t size() const { return objects_.size(); }

 private:
  Rasterizer raster_;
  std::vector<TrainObject> objects_;
};

struct PairSet {  // n samples
  torch::Tensor rgb1, xyz1, mask1;  // u8 n x 3 x 64 x 64, f16 n x 3 x 64 x 64 (mm), u8 n x 1 x 64 x 64
  torch::Tensor rgb2, xyz2, mask2;  // the template
  torch::Tensor obj;                // i64 n
  torch::Tensor R1, R2;             // f32 n x 3 x 3 (model -> camera)
  int64_t size() const { return obj.defined() ? obj.size(0) : 0; }
};

struct SceneSet {
  torch::Tensor rgb;   // u8 n x 3 x S x S
  torch::Tensor mask;  // u8 n x 1 x S x S: the target's visible pixels
  torch::Tensor obj;   // i64 n: the target object
  int64_t size() const { return obj.defined() ? obj.size(0) : 0; }
};

struct TemplateSet {  // the stage-1 descriptor grid of every object
  torch::Tensor rgb;   // u8 objects x N x 3 x 64 x 64
  torch::Tensor mask;  // u8 objects x N x 1 x 64 x 64
};

// How a pair is framed. Sphere (the first runs' pairs: backbone, stages 2-3): both views in
// the object's fixed template camera, the crop's scale and centre jittered, the template
// 0-25 degrees away. Box (stage2m, the cells head): the template framed exactly as the
// bank frames it (its projected box / 0.8 about the box's centre, render/view_sampling),
// the crop framed the way the estimator frames stage 1's mask, its side and centre
// jittered by what stage 1 gets wrong on real photos (eval-stages on real LM-O: crop side
// / GT side 0.94 / 1.06 / 1.18, centre offset 0.03-0.09 of the side), the template 0-12
// degrees away so that every crop has a template within a retrieval's tolerance, the crop
// at the object sizes the estimator sees (min_px / max_px).
struct PairOptions {
  enum class Framing { Sphere, Box } framing = Framing::Sphere;
  double max_offset_deg = 25;     // template rotation away from the crop's, uniform in [0, this]
  double side_jitter = 0.0;       // Box: crop side x exp(U(-j, +j)) ...
  double side_bias = 0.0;         // ... x exp(bias): stage 1's boxes run wide on real photos
  double centre_jitter = 0.0;     // Box: centre moved by U(-c, c) of the side on each axis
  // Box: the object's box side in the image, px, log-uniform in [min_px, max_px] (one per
  // render batch): the crop is rendered at that size and resampled to 64 as the estimator
  // resamples (small objects blocky, large ones area-averaged). max_px 0: rendered at 64.
  double min_px = 0, max_px = 0;
};
PairOptions box_pair_options();  // the stage2m data: Box framing with the jitters above
// Targets are drawn from `targets` (object indices; the split between training and held-out
// objects), occluders and distractors from every object.
PairSet render_pairs(ObjectSet& objects, const BackgroundSource& bg, int count, uint64_t seed, const std::vector<int>& targets,
                     const PairOptions& po = {});
// Stage-1 scenes: the target among distractors. The defaults are the first runs' data
// (targets 24-80 px across in 128^2, uniform); the stage1m run of scripts/train.sh asks
// for the scales the estimator sees and for occluders that cut into the target.
struct SceneOptions {
  int size = 128;                       // scene side, px
  double min_px = 24, max_px = 80;      // target diameter in the image, px
  bool log_uniform = false;             // diameters log-uniform (else uniform) in [min_px, max_px]
  double cut_occluder = 0;              // share of scenes where a distractor lies in front of the target, over part of it
  // Clutter (the defaults: the first runs' sparse scenes). Real tables such as LM-O's put
  // several objects against the target; stage 1 must tell it from them by appearance.
  int distractors = 3;                  // other objects drawn per batch of scenes
  double distractor_present = 0.6;      // chance that each is in a scene
  double target_absent = 0.1;           // share of scenes without the target (an empty mask)
  double touching = 0;                  // chance that a present distractor lies against the target, at about its depth
};
SceneSet render_scenes(ObjectSet& objects, const BackgroundSource& bg, int count, const SceneOptions& so, uint64_t seed,
                       const std::vector<int>& targets);
// The options as one line (kept beside a run's scenes, so that other options render anew).
std::string describe(const SceneOptions& so);
// Share of scenes whose target mask is empty (the target absent or wholly hidden).
double empty_mask_share(const SceneSet& s);
TemplateSet render_descriptor_templates(ObjectSet& objects);

// Brightness, contrast, per-channel gain, sensor noise and (blur) a random Gaussian
// defocus in a third of the images, for inputs meant to look like photos (never templates):
// u8 B x 3 x H x W -> floats in [0, 1].
torch::Tensor photometric(const torch::Tensor& rgb_u8, std::mt19937_64& rng, bool blur);

// torch::save / load of a named tensor bundle (atomic write).
void save_bundle(const std::string& path, const std::vector<std::pair<std::string, torch::Tensor>>& tensors);
std::vector<torch::Tensor> load_bundle(const std::string& path, const std::vector<std::string>& names);

}  // namespace osop::train
