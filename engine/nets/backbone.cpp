#include "nets/backbone.hpp"

#include "vk/error.hpp"

namespace osop::nets {

Backbone::Backbone(vk::Context& ctx, vk::Scheduler& sched, const nn::WeightFile& w, const std::string& prefix) {
  for (const auto& s : kBackbone) layers_.push_back(load_conv(ctx, sched, s, w, /*sigmoid=*/false, prefix));
}

Levels Backbone::record(vk::Recorder& rec, const nn::Tensor& x, nn::Arena& arena, const std::string& prefix) const {
  if (x.channels != 3 || x.height % kInputMultiple || x.width % kInputMultiple || x.height == 0 || x.width == 0)
    throw vk::Error("backbone: input " + x.shape() + " must be 3 x H x W with H and W multiples of " + std::to_string(kInputMultiple));
  Levels levels{};
  const nn::Tensor* cur = &x;
  int ping = 0;
  for (size_t i = 0; i < layers_.size(); ++i) {
    const auto& s = layers_[i]->shape();
    int level = -1;
    for (int k = 0; k < kLevels; ++k)
      if (kLevelLayer[k] == int(i)) level = k;
    // Level outputs get their own slots; the layers between ping-pong two.
    const std::string slot = prefix + (level >= 0 ? "level" + std::to_string(level) : "tmp" + std::to_string(ping ^= 1));
    const nn::Tensor& y = arena.tensor(slot, s.out_c, s.out_h(cur->height), s.out_w(cur->width));
    layers_[i]->record(rec, *cur, y);
    if (level >= 0) levels[size_t(level)] = &y;
    cur = &y;
  }
  return levels;
}

double Backbone::flops(int h, int w) const {
  double f = 0;
  for (const auto& l : layers_) {
    const auto& s = l->shape();
    f += l->flops(s.out_h(h), s.out_w(w));
    h = s.out_h(h), w = s.out_w(w);
  }
  return f;
}

}  // namespace osop::nets
