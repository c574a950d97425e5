// Onboarding: render every template of a model into a TemplateBank (see template_bank.hpp),
// in batches of views on the engine's rasterizer. Features computed from the templates are
// added by the network stages.
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "render/template_bank.hpp"
#include "vk/fwd.hpp"

namespace osop {

struct OnboardOptions {
  TemplateViewOptions views;
  MeshOptions mesh;
  int batch = 2048;  // views per render call, at most (render_batch_views caps it by memory)
};

// Views rendered per call for templates of side `size`: at most `requested`, and few
// enough that one call's RenderOutput (56 bytes a pixel) stays under 256 MB. 2,048 views
// of 256^2 would need 7.5 GB beside the bank.
size_t render_batch_views(int size, int requested);

// Template banks larger than this are refused from the options, before allocating.
inline constexpr int64_t kMaxBankBytes = int64_t(8) << 30;
// progress(done, total) is called after every batch.
TemplateBank onboard(vk::Context& ctx, vk::Scheduler& sched, const std::string& model_path,
                     const OnboardOptions& options,
                     const std::function<void(size_t, size_t)>& progress = {});
// The same from a mesh already loaded from `model_path` with options.mesh (the file is
// still hashed, to key the bank).
TemplateBank onboard(vk::Context& ctx, vk::Scheduler& sched, const Mesh& mesh, const std::string& model_path,
                     const OnboardOptions& options,
                     const std::function<void(size_t, size_t)>& progress = {});

// The bank's poses and cameras only (a slim bank, no maps): what onboard() renders, for
// callers that render the maps a chunk at a time (render_bank_chunk).
TemplateBank onboard_views(const Mesh& mesh, const std::string& model_path, const OnboardOptions& options);

class Rasterizer;

// Templates [first, first + n) of `bank` as a bank of their own with their maps rendered:
// work over every template's pixels (onboarding's cells) holds one chunk's maps at a time
// instead of the whole bank's (92,232 templates of 64^2: 3.8 GB).
TemplateBank render_bank_chunk(Rasterizer& raster, int mesh_id, const TemplateBank& bank, size_t first, size_t n);

// Renders every template's maps into `bank` (its views and options; a slim bank gets its
// maps back), in batches of at most `batch_views`; progress(done, total) after each.
void render_bank_maps(vk::Context& ctx, vk::Scheduler& sched, const Mesh& mesh, TemplateBank& bank, int batch_views = 2048,
                      const std::function<void(size_t, size_t)>& progress = {});

// Renders templates [first, first + n) of `bank` (its poses, cameras and size) with the
// mesh `mesh_id` of `raster` into rgb (n x size^2 x 3), mask (n x size^2, 255 on the
// object) and xyz (n x size^2 x 3, f16; 0 off the object): the maps onboarding stores, and
// the same pixels again for a slim bank's templates (template_bank.hpp). At most
// render_batch_views views per call.
void render_bank_templates(Rasterizer& raster, int mesh_id, const TemplateBank& bank, size_t first, size_t n,
                           uint8_t* rgb, uint8_t* mask, Eigen::half* xyz);

// True when `bank_path` holds a bank of this model file with these parameters.
bool bank_is_current(const std::string& bank_path, const std::string& model_path, const OnboardOptions& options);

}  // namespace osop
