// An onboarded object as the estimator uses it: the mesh, the TemplateBank (rgb, mask and
// object coordinates of every template), the stage-1 descriptor grid and the stage-2
// vectors of every template (normalised 8 x 8 x 16 cells, 1024 floats each), kept on the
// device for the template-matching GEMM.
//
// Cache: DIR/templates.osopbank (render/template_bank.hpp) and DIR/features.safetensors
// (the descriptor and the stage-2 vectors, f16; metadata ties them to the model file's hash
// and to the backbone and stage-2 weights, so features of other weights are recomputed).
#pragma once

#include <functional>
#include <string>

#include "render/mesh.hpp"
#include "pipeline/networks.hpp"
#include "render/onboarding.hpp"
#include "vk/buffer.hpp"

namespace osop::pipeline {

struct ObjectModel {
  Mesh mesh;
  TemplateBank bank;
  nets::Stage1Descriptor descriptor;
  std::unique_ptr<nets::Stage1::Object> stage1;
  vk::Buffer stage2;  // count x 1024 f32
  double onboard_seconds = 0;
};

struct ObjectOptions {
  OnboardOptions onboard;  // views, in-plane, size (must be the networks' 64), units
  std::string cache_dir;   // empty: no cache
  bool force = false;      // rebuild even when the cache is current
};

// Loads the object from its cache when current, else onboards it (bank + features) and
// writes the cache. progress(stage, done, total).
ObjectModel load_object(Networks& nets, const std::string& model_path, const ObjectOptions& o,
                        const std::function<void(const char*, size_t, size_t)>& progress = {});

}  // namespace osop::pipeline
