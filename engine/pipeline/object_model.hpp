// An onboarded object as the estimator uses it: the mesh, the TemplateBank (the pose and
// camera of every template; slim: no maps), the stage-1 descriptor grid and the stage-2
// vectors of every template (normalised 8 x 8 x 16 cells, 1024 floats each), kept on the
// device for the template-matching GEMM. The maps (rgb, mask, object coordinates) of the
// few templates a hypothesis needs are rendered again on demand (bank_template).
//
// Cache: DIR/templates.osopbank (a slim bank, render/template_bank.hpp), DIR/features.safetensors
// (the descriptor and the stage-2 vectors, f16; metadata ties them to the model file's hash
// and to the backbone and stage-2 weights, so features of other weights are recomputed)
// and DIR/cells.safetensors (the pretrained-cell descriptors, keyed the same way).
#pragma once

#include <functional>
#include <map>
#include <string>

#include <memory>

#include "geometry/camera.hpp"
#include "render/mesh.hpp"
#include "pipeline/colour.hpp"
#include "pipeline/networks.hpp"
#include "render/onboarding.hpp"
#include "vk/buffer.hpp"

namespace osop {
class Rasterizer;
}

namespace osop::pipeline {



// The template stage 3 matches against: a bank template's pose rendered on demand the way
// the stage-3 network was trained (the bounding sphere framed at 0.9 of the crop, as
// tools/train frames templates), whatever framing the bank's stage-2 templates use.
struct TemplateMaps {
  Image8 rgb;                 // 64 x 64 RGB, black background
  std::vector<uint8_t> mask;  // 64 x 64, 255 on the object
  std::vector<float> xyz;     // 64 x 64 x 3 model coordinates (0 off the object)
  Intrinsics camera;
};

// A bank template's maps at the bank's size and framing, as onboarding rendered them.
struct BankTemplate {
  Image8 rgb;                      // size x size RGB, black background
  std::vector<uint8_t> mask;       // 255 on the object
  std::vector<Eigen::half> xyz;    // size x size x 3 model coordinates, mm (0 off the object)
};

// Template `i`'s maps, copied out of a bank that keeps them (onboard's, or a rendered chunk).
BankTemplate bank_template_of(const TemplateBank& bank, size_t i);

// The stage-1 descriptor grid (arch.hpp: 42 views x 4 in-plane, 64 px), framed as asked.
// The trainer renders its grid from this with BoundingBox (osop-train stage1m, trained after
// the bank's framing change, learnt on templates cropped to their box as the bank's are); the
// from-scratch stage 1 was trained before it, on the bounding sphere at 0.9.
TemplateViewOptions stage1_grid_options(TemplateViewOptions::Framing framing);

struct ObjectModel {
  ObjectModel();
  ~ObjectModel();
  ObjectModel(ObjectModel&&) noexcept;
  ObjectModel& operator=(ObjectModel&&) noexcept;
  Mesh mesh;
  TemplateBank bank;
  nets::Stage1Descriptor descriptor;
  std::unique_ptr<nets::Stage1::Object> stage1;
  vk::Buffer stage2;  // count x 1024 f32 (empty unless ObjectOptions::trained_stage2)
  vk::Buffer cells;   // count x cells->dim() f32, when the networks have the pretrained extractor
  // Per template the share of each stage-2 cell its mask covers (count x cells^2), for
  // ObjectOptions::cells_template_masked; kept in the cell cache, as the bank keeps no masks.
  std::vector<float> cell_coverage;
  // Whether `cells` went through the trained cell head (ObjectOptions::cells_head): the
  // estimator then puts the query's cells through it too.
  bool cells_headed = false;
  // Whether `cells` are weighted by each template's own mask (ObjectOptions::cells_template_masked):
  // views rendered off the grid (render_views) are described and weighted alike.
  bool cells_weighted = false;
  double onboard_seconds = 0;
  // Where a fresh onboarding's time went (0 for what came from the cache): the stage-1
  // descriptor, rendering the templates' maps for the cells, and the pretrained network on
  // them; the rest of onboard_seconds is the mesh, coverage, quantizing and saving, and with
  // the trained stage 2 (ObjectOptions::trained_stage2) its whole-bank render and vectors.
  struct OnboardTimes {
    double descriptor = 0, render = 0, cells = 0;
  } onboard_times;
  // Template `i`'s maps: rendered on first use and kept (the last few hundred); the
  // reference is valid until the next call.
  const BankTemplate& bank_template(Networks& nets, size_t i) const;
  // Template `i` for stage 3 (see TemplateMaps): rendered on first use and kept (the last
  // few hundred); the reference is valid until the next call.
  const TemplateMaps& stage3_template(Networks& nets, size_t i) const;
  // Templates [first, first + n) with their maps (render_bank_chunk), rendered by this
  // object's rasterizer: for work over every template when the bank is slim.
  TemplateBank rendered_chunk(Networks& nets, size_t first, size_t n) const;
  // The maps of any views (template_view: between the bank's, for stage 2's refinement) at
  // the bank's size and framing (render_bank_chunk), not kept.
  std::vector<BankTemplate> render_views(Networks& nets, const std::vector<TemplateView>& views) const;
  // The object's colours (pipeline/colour.hpp) over kColourTemplates of its templates spread
  // over the bank: rendered on first use and kept.
  const ColourHistogram& colours(Networks& nets) const;
  static constexpr size_t kColourTemplates = 128;

 private:
  mutable std::unique_ptr<Rasterizer> raster_;
  mutable int raster_mesh_ = -1;
  mutable std::map<size_t, TemplateMaps> stage3_;
  mutable std::map<size_t, BankTemplate> bank_templates_;
  mutable std::unique_ptr<ColourHistogram> colours_;
  void ensure_raster(Networks& nets) const;
};

struct ObjectOptions {
  OnboardOptions onboard;  // views, in-plane, size (must be the networks' 64), units
  std::string cache_dir;   // empty: no cache
  bool force = false;      // rebuild even when the cache is current
  // Stage 2's pretrained cells of each template weighted by its own mask's cover
  // (nets::weight_cells): the query's background counts only where the template has object.
  // Applied on load; the cache keeps the unweighted cells. The command line turns it on for
  // RGB (--cells-weight auto): on held-out YCB renders stage 2's template error on stage 1's
  // own crops fell from 75.2 to 51.3 deg median; with depth it lost one of the end-to-end
  // test's eight scenes (docs/results.md), so RGB-D keeps the unweighted cells.
  bool cells_template_masked = false;
  // Stage 2's cells through the trained cell head (Networks::cell_head; the query's too, by
  // the estimator): applied on load, the cache keeps the untrained cells.
  bool cells_head = false;
  // The trained stage 2's vectors of every template (ObjectModel::stage2), which only
  // EstimatorOptions::Stage2::Trained reads: off, onboarding skips the trained backbone over
  // the bank (a fifth of its time with pretrained cells) and stage2 stays empty. The command
  // line asks for them with --stage2 trained only.
  bool trained_stage2 = true;
  // The pretrained stage 1's descriptor grid framed by each template's bounding box, as it
  // was trained (stage1_grid_options); off, by the sphere at 0.9, as every run before session
  // 27 gave it (the from-scratch stage 1 always gets the sphere, as it was trained). The
  // command line turns it on for RGB (held-out AR 0.113 -> 0.126, real LM-O 0.150 -> 0.160,
  // docs/results.md); with depth the end-to-end test lost one of its eight scenes (stage 1
  // split the driller in two) and the synthetic RGB-D set was not measured again, so RGB-D
  // keeps the sphere-framed grid until it is.
  bool stage1_grid_box = false;
};

// Every template's cell coverage (count x cells^2, nets::mask_cell_coverage) from the maps
// of a bank that has them.
std::vector<float> template_cell_coverage(const TemplateBank& bank, const nets::PretrainedCells& cells);

// Cell coverage rounded as the object's cache stores it (float16), so that templates weigh
// the same cached or not, and a view rendered at run time (describe_views) as the bank's do.
void round_coverage_as_cached(std::vector<float>& coverage);

// Weights every template's pretrained-cell descriptor (count x cells.dim(), in bank order)
// by its own mask's coverage (nets::weight_cells): ObjectOptions::cells_template_masked.
void weight_cells_by_template_masks(std::vector<float>& descriptors, const std::vector<float>& coverage,
                                    const nets::PretrainedCells& cells);

// Loads the object from its cache when current, else onboards it (bank + features) and
// writes the cache. progress(stage, done, total).
ObjectModel load_object(Networks& nets, const std::string& model_path, const ObjectOptions& o,
                        const std::function<void(const char*, size_t, size_t)>& progress = {});

}  // namespace osop::pipeline
