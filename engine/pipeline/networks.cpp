#include "pipeline/networks.hpp"

#include <xxhash.h>

#include "pipeline/tile_tuning.hpp"

namespace osop::pipeline {

namespace {
nn::WeightFile load_weights(const std::string& path) {
  try {
    return nn::WeightFile::load(path);
  } catch (const nn::WeightError& e) {
    throw nn::WeightError(std::string(e.what()) + " (the network weights; the shipped ones are assets/weights/osop.safetensors)");
  }
}

nn::WeightFile load_pretrained(const std::string& path) {
  if (path.empty()) return {};
  try {
    return nn::WeightFile::load(path);
  } catch (const nn::WeightError& e) {
    throw nn::WeightError(std::string(e.what()) + " (the pretrained extractor; the shipped one is assets/pretrained/mobilenet_v2_imagenet.safetensors)");
  }
}

nets::Stage1Features stage1_features(const nn::WeightFile& w, const std::string& weights_path, const std::string& pretrained_path,
                                     Networks::Stage1Choice c) {
  using F = nets::Stage1Features;
  const bool can = !pretrained_path.empty() && nets::Stage1::available(w, F::Pretrained);
  if (c == Networks::Stage1Choice::Pretrained && !can)
    throw nn::WeightError(pretrained_path.empty() ? "stage 1 on pretrained features needs the pretrained extractor (--pretrained)"
                                                  : "'" + weights_path + "' holds no stage 1 for pretrained features (tensors '" +
                                                        nets::kStage1PretrainedPrefix + "stage1.*')");
  return c == Networks::Stage1Choice::Scratch || !can ? F::Scratch : F::Pretrained;
}

uint64_t hash_tensors(const nn::WeightFile& w, const std::vector<std::string>& prefixes, uint64_t extra = 0) {
  XXH3_state_t* st = XXH3_createState();
  XXH3_64bits_reset(st);
  for (const auto& [name, t] : w.tensors())
    for (const auto& p : prefixes)
      if (name.rfind(p, 0) == 0) {
        XXH3_64bits_update(st, name.data(), name.size());
        XXH3_64bits_update(st, t.values.data(), t.values.size() * sizeof(float));
      }
  XXH3_64bits_update(st, &extra, sizeof extra);
  const uint64_t h = XXH3_64bits_digest(st);
  XXH3_freeState(st);
  return h;
}
uint64_t mix(uint64_t a, uint64_t b) {
  const uint64_t v[2] = {a, b};
  return XXH3_64bits(v, sizeof v);
}
}  // namespace

Networks::Networks(vk::Context& c, vk::Scheduler& s, const std::string& path, const std::string& pretrained_path, Stage1Choice choice,
                   nets::PretrainedCellsOptions cells_options)
    : ctx(c),
      sched(s),
      weights_path(path),
      features_hash(0),
      descriptor_hash(0),
      weights_hash(0),
      weights(load_weights(path)),
      pretrained(load_pretrained(pretrained_path)),
      backbone(c, s, weights),
      stage1_backbone(c, s, weights, nets::kStage1BackbonePrefix),
      stage1(c, s, weights, stage1_features(weights, path, pretrained_path, choice)),
      stage2(c, s, weights),
      stage3(c, s, weights),
      arena(c) {
  // A short tune of the kernel tiles the first time this device runs osop (then read from
  // the tile file; it changes speed only, pipeline/tile_tuning.hpp).
  ensure_tiles(c, s);
  features_hash = hash_tensors(weights, {"backbone.", "stage2."});
  // The pretrained extractor hashed once; the keys that depend on it mix in what else
  // they depend on.
  const uint64_t pretrained_hash = hash_tensors(pretrained, {""});
  weights_hash = hash_tensors(weights, {""}, pretrained_hash);
  if (!pretrained_path.empty()) {
    cells = std::make_unique<nets::PretrainedCells>(c, s, pretrained, cells_options);
    const auto& po = cells->options();
    cells_hash = mix(pretrained_hash, (uint64_t(po.block) << 40) ^ (uint64_t(po.input) << 20) ^ uint64_t(po.cells));
    matcher = std::make_unique<nets::PretrainedMatcher>(c, s, cells->network());
    if (nets::CellHead::present(weights)) cell_head = std::make_unique<nets::CellHead>(weights, cells->channels());
  }
  const bool tuned = stage1.features() == nets::Stage1Features::Pretrained && nets::has_tuned_extractor(weights);
  if (tuned) stage1_extractor = std::make_unique<nets::MobileNetV2>(c, s, nets::stage1_extractor_weights(pretrained, weights));
  // The untuned key is what it always was, so caches of the shipped weights stay valid.
  if (stage1.features() == nets::Stage1Features::Pretrained) {
    descriptor_hash = mix(pretrained_hash, /*the pretrained variant*/ 1);
    if (tuned) descriptor_hash = mix(descriptor_hash, hash_tensors(weights, {nets::tuned_extractor_prefix()}));
  } else {
    descriptor_hash = hash_tensors(weights, {std::string(nets::kStage1BackbonePrefix) + "backbone."});
  }
}

nets::Levels Networks::features(vk::Recorder& rec, const Image8& rgb, const std::string& prefix, const nets::Backbone& net) {
  const nn::Tensor& x = arena.tensor(prefix + "input", 3, rgb.height, rgb.width);
  nets::upload_chw(sched, nets::normalized_chw(rgb), x);
  return net.record(rec, x, arena, prefix);
}

nets::Levels Networks::stage1_levels(vk::Recorder& rec, const Image8& rgb, const std::string& prefix) {
  if (stage1.features() == nets::Stage1Features::Scratch) return features(rec, rgb, prefix, stage1_backbone);
  const nn::Tensor& x = arena.tensor(prefix + "input", 3, rgb.height, rgb.width);
  nets::upload_chw(sched, nets::MobileNetV2::input_chw(rgb), x);
  const std::vector<int> taps(nets::kMobileNetV2LevelBlock.begin(), nets::kMobileNetV2LevelBlock.end());
  const auto t = (stage1_extractor ? *stage1_extractor : cells->network()).record(rec, x, arena, taps, prefix + "mnv2.");
  return {t[0], t[1], t[2]};
}

}  // namespace osop::pipeline
