#include "render/onboarding.hpp"

#include <algorithm>
#include <cstdio>
#include <stdexcept>
#include <filesystem>

#include "render/rasterizer.hpp"

namespace osop {
namespace {
std::string gigabytes(double bytes) {
  char b[32];
  std::snprintf(b, sizeof b, "%.1f", bytes / 1e9);
  return b;
}

// The bank's size from the options alone, before anything is allocated: 10 bytes a
// template pixel (RGB, mask, f16 coordinates). The paper's 92K templates of 64^2 need
// 3.8 GB; beyond kMaxBankBytes is refused instead of failing with bad_alloc.
void check_bank_fits(const OnboardOptions& o) {
  const double bytes = double(o.views.views) * o.views.inplane * (double(o.views.size) * o.views.size * 10 + 256);
  if (!(o.views.views >= 1 && o.views.inplane >= 1 && o.views.size >= 8))
    throw std::invalid_argument("onboarding: " + std::to_string(o.views.views) + " views x " + std::to_string(o.views.inplane) +
                                " in-plane templates of " + std::to_string(o.views.size) +
                                "^2 pixels: at least 1 view, 1 in-plane rotation and 8 pixels are needed");
  if (bytes > double(kMaxBankBytes))
    throw std::invalid_argument("onboarding: " + std::to_string(o.views.views) + " views x " + std::to_string(o.views.inplane) +
                                " in-plane templates of " + std::to_string(o.views.size) + "^2 pixels need " +
                                gigabytes(bytes) + " GB; osop's limit is " +
                                std::to_string(kMaxBankBytes >> 30) + " GiB (fewer --views or --inplane, or a smaller --size)");
}
// Every template's maps of `bank` into the bank, render_batch_views(size, batch_views)
// views a render call; progress(done, total) after each call.
void render_all_maps(Rasterizer& raster, int mesh_id, TemplateBank& bank, int batch_views,
                     const std::function<void(size_t, size_t)>& progress) {
  const size_t n = bank.count(), px = bank.pixels();
  bank.rgb.resize(n * px * 3), bank.mask.resize(n * px), bank.xyz.resize(n * px * 3);
  const size_t batch = render_batch_views(bank.options.size, batch_views);
  for (size_t b0 = 0; b0 < n; b0 += batch) {
    const size_t nb = std::min(batch, n - b0);
    render_bank_templates(raster, mesh_id, bank, b0, nb, bank.rgb.data() + b0 * px * 3, bank.mask.data() + b0 * px,
                          bank.xyz.data() + b0 * px * 3);
    if (progress) progress(b0 + nb, n);
  }
}
}  // namespace

TemplateBank onboard(vk::Context& ctx, vk::Scheduler& sched, const std::string& model_path,
                     const OnboardOptions& o, const std::function<void(size_t, size_t)>& progress) {
  check_bank_fits(o);  // before reading a possibly large model file
  return onboard(ctx, sched, load_mesh(model_path, o.mesh), model_path, o, progress);
}

TemplateBank onboard(vk::Context& ctx, vk::Scheduler& sched, const Mesh& mesh, const std::string& model_path,
                     const OnboardOptions& o, const std::function<void(size_t, size_t)>& progress) {
  TemplateBank bank = onboard_views(mesh, model_path, o);
  render_bank_maps(ctx, sched, mesh, bank, o.batch, progress);
  return bank;
}

TemplateBank onboard_views(const Mesh& mesh, const std::string& model_path, const OnboardOptions& o) {
  check_bank_fits(o);  // the same refusal whether the maps are held at once or a chunk at a time
  TemplateBank bank;
  bank.model_path = std::filesystem::absolute(model_path).string();
  bank.model_hash = hash_file(model_path);
  bank.options = o.views;
  bank.diameter = mesh.diameter;
  bank.bbox_min = mesh.bbox_min;
  bank.bbox_max = mesh.bbox_max;
  bank.views = template_views(mesh, o.views);
  // The poses and cameras as the bank file stores them (float), so templates rendered
  // again from a loaded bank have the pixels rendered here.
  for (TemplateView& v : bank.views) {
    v.pose.R = v.pose.R.cast<float>().cast<double>();
    v.pose.t = v.pose.t.cast<float>().cast<double>();
    v.camera = {double(float(v.camera.fx)), double(float(v.camera.fy)), double(float(v.camera.cx)), double(float(v.camera.cy))};
  }
  return bank;
}

TemplateBank render_bank_chunk(Rasterizer& raster, int mesh_id, const TemplateBank& bank, size_t first, size_t n) {
  if (first > bank.count() || n > bank.count() - first)
    throw std::out_of_range("render_bank_chunk: templates " + std::to_string(first) + " + " + std::to_string(n) + " of " +
                            std::to_string(bank.count()));
  TemplateBank c;
  c.model_path = bank.model_path, c.model_hash = bank.model_hash, c.options = bank.options, c.diameter = bank.diameter;
  c.bbox_min = bank.bbox_min, c.bbox_max = bank.bbox_max;
  c.views.assign(bank.views.begin() + long(first), bank.views.begin() + long(first + n));
  render_all_maps(raster, mesh_id, c, int(n), {});
  return c;
}

void render_bank_maps(vk::Context& ctx, vk::Scheduler& sched, const Mesh& mesh, TemplateBank& bank, int batch_views,
                      const std::function<void(size_t, size_t)>& progress) {
  Rasterizer raster(ctx, sched);
  render_all_maps(raster, raster.add_mesh(mesh), bank, batch_views, progress);
}

void render_bank_templates(Rasterizer& raster, int mesh_id, const TemplateBank& bank, size_t first, size_t n,
                           uint8_t* rgb, uint8_t* mask, Eigen::half* xyz) {
  const size_t px = bank.pixels();
  RenderBatch rb;
  rb.width = rb.height = bank.options.size;
  rb.near_mm = std::max(1.0, 0.01 * bank.diameter);
  RenderInstance inst{mesh_id, {}};
  for (size_t i = 0; i < n; ++i) {
    rb.cameras.push_back(bank.views[first + i].camera);
    inst.poses.push_back(bank.views[first + i].pose);
  }
  rb.instances = {inst};
  const RenderOutput out = raster.render(rb);
  for (size_t i = 0; i < n * px; ++i) {
    for (int c = 0; c < 3; ++c) rgb[i * 3 + c] = out.rgba[i * 4 + c];
    const bool on = out.instance[i] != 0;
    mask[i] = on ? 255 : 0;
    for (int c = 0; c < 3; ++c) xyz[i * 3 + c] = Eigen::half(on ? out.xyz[i * 4 + c] : 0.0f);
  }
}

size_t render_batch_views(int size, int requested) {
  constexpr size_t kBudget = size_t(256) << 20, kBytesPerPixel = 4 + 4 + 16 + 12 + 16 + 4;  // RenderOutput's maps
  const size_t by_memory = kBudget / (size_t(std::max(1, size)) * size_t(std::max(1, size)) * kBytesPerPixel);
  return std::max<size_t>(1, std::min(size_t(std::max(1, requested)), by_memory));
}

bool bank_is_current(const std::string& bank_path, const std::string& model_path, const OnboardOptions& o) {
  if (!std::filesystem::exists(bank_path)) return false;
  try {
    const TemplateBank h = TemplateBank::load_header(bank_path);
    const TemplateViewOptions& a = h.options;
    const TemplateViewOptions& b = o.views;
    return h.model_hash == hash_file(model_path) && a.views == b.views && a.inplane == b.inplane && a.size == b.size &&
           a.distance_factor == b.distance_factor && a.fill == b.fill && a.framing == b.framing && a.crop_fill == b.crop_fill;
  } catch (const BankError&) {
    return false;  // unreadable or another version: not current
  }
}

}  // namespace osop
