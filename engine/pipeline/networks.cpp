#include "pipeline/networks.hpp"

#include <xxhash.h>

namespace osop::pipeline {

namespace {
nn::WeightFile load_weights(const std::string& path) {
  try {
    return nn::WeightFile::load(path);
  } catch (const nn::WeightError& e) {
    throw nn::WeightError(std::string(e.what()) + " (the network weights; the shipped ones are assets/weights/osop.safetensors)");
  }
}
}  // namespace

Networks::Networks(vk::Context& c, vk::Scheduler& s, const std::string& path, const std::string& pretrained_path)
    : ctx(c),
      sched(s),
      weights_path(path),
      features_hash(0),
      descriptor_hash(0),
      weights(load_weights(path)),
      backbone(c, s, weights),
      stage1_backbone(c, s, weights, nets::kStage1BackbonePrefix),
      stage1(c, s, weights),
      stage2(c, s, weights),
      stage3(c, s, weights),
      arena(c) {
  const auto hash_of = [&](const std::vector<std::string>& prefixes) {
    XXH3_state_t* st = XXH3_createState();
    XXH3_64bits_reset(st);
    for (const auto& [name, t] : weights.tensors())
      for (const auto& p : prefixes)
        if (name.rfind(p, 0) == 0) {
          XXH3_64bits_update(st, name.data(), name.size());
          XXH3_64bits_update(st, t.values.data(), t.values.size() * sizeof(float));
        }
    const uint64_t h = XXH3_64bits_digest(st);
    XXH3_freeState(st);
    return h;
  };
  features_hash = hash_of({"backbone.", "stage2."});
  descriptor_hash = hash_of({std::string(nets::kStage1BackbonePrefix) + "backbone."});
  if (!pretrained_path.empty()) {
    nn::WeightFile w;
    try {
      w = nn::WeightFile::load(pretrained_path);
    } catch (const nn::WeightError& e) {
      throw nn::WeightError(std::string(e.what()) + " (the pretrained extractor; the shipped one is assets/pretrained/mobilenet_v2_imagenet.safetensors)");
    }
    cells = std::make_unique<nets::PretrainedCells>(c, s, w);
    XXH3_state_t* st = XXH3_createState();
    XXH3_64bits_reset(st);
    for (const auto& [name, t] : w.tensors()) {
      XXH3_64bits_update(st, name.data(), name.size());
      XXH3_64bits_update(st, t.values.data(), t.values.size() * sizeof(float));
    }
    const auto& po = cells->options();
    const int key[3] = {po.block, po.input, po.cells};
    XXH3_64bits_update(st, key, sizeof key);
    cells_hash = XXH3_64bits_digest(st);
    XXH3_freeState(st);
  }
}

nets::Levels Networks::features(vk::Recorder& rec, const Image8& rgb, const std::string& prefix, const nets::Backbone& net) {
  const nn::Tensor& x = arena.tensor(prefix + "input", 3, rgb.height, rgb.width);
  nets::upload_chw(sched, nets::normalized_chw(rgb), x);
  return net.record(rec, x, arena, prefix);
}

}  // namespace osop::pipeline
