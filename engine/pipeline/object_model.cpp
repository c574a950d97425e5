#include "pipeline/object_model.hpp"

#include <cstdio>
#include <filesystem>

#include "render/rasterizer.hpp"
#include "vk/error.hpp"
#include "vk/recorder.hpp"
#include "vk/scheduler.hpp"
#include "io/stopwatch.hpp"

namespace osop::pipeline {

namespace fs = std::filesystem;
namespace {

constexpr int T = nets::kTemplateSize;
constexpr size_t kStage3Cached = 512;  // stage-3 templates kept per object

// The stage-1 descriptor of the stage 1 in use, from the grid framed by `framing`.
nets::Stage1Descriptor compute_descriptor(Networks& n, const Mesh& mesh, TemplateViewOptions::Framing framing) {
  const auto views = template_views(mesh, stage1_grid_options(framing));
  Rasterizer raster(n.ctx, n.sched);
  const int id = raster.add_mesh(mesh);
  RenderBatch rb;
  rb.width = rb.height = T;
  rb.instances = {{id, {}}};
  for (const auto& v : views) rb.cameras.push_back(v.camera), rb.instances[0].poses.push_back(v.pose);
  const RenderOutput out = raster.render(rb);
  nets::Stage1Descriptor d;
  for (size_t v = 0; v < views.size(); ++v) {
    Image8 img{T, T, 3, std::vector<uint8_t>(size_t(T) * T * 3)};
    std::vector<float> mask(size_t(T) * T);
    for (int p = 0; p < T * T; ++p) {
      const size_t i = v * T * T + size_t(p);
      const bool on = out.instance[i] != 0;
      for (int c = 0; c < 3; ++c) img.pixels[size_t(p) * 3 + c] = on ? out.rgba[i * 4 + c] : 0;
      mask[size_t(p)] = on ? 1.f : 0.f;
    }
    vk::Recorder rec = n.sched.record();
    const auto levels = n.stage1_levels(rec, img, "desc.");
    n.sched.run(rec);
    const auto vec = nets::template_vectors(n.sched, levels, mask, T, T);
    for (int k = 0; k < nets::kLevels; ++k) d.vectors[size_t(k)].insert(d.vectors[size_t(k)].end(), vec[size_t(k)].begin(), vec[size_t(k)].end());
  }
  return d;
}

std::vector<float> compute_stage2(Networks& n, const TemplateBank& bank, vk::Buffer& out,
                                  const std::function<void(const char*, size_t, size_t)>& progress) {
  const size_t count = bank.count(), batch = 32, dim = nets::kStage2VectorSize;
  for (size_t b0 = 0; b0 < count; b0 += batch) {
    vk::Recorder rec = n.sched.record();
    for (size_t i = b0; i < std::min(count, b0 + batch); ++i) {
      const auto levels = n.features(rec, bank.rgb_image(i), "bank" + std::to_string(i - b0) + ".", n.backbone);
      n.stage2.record(rec, levels, n.arena, out, i * dim);
    }
    n.sched.run(rec);
    if (progress) progress("template features", std::min(count, b0 + batch), count);
  }
  return n.sched.download<float>(out, count * dim);
}

}  // namespace

ObjectModel::ObjectModel() = default;
ObjectModel::~ObjectModel() = default;
ObjectModel::ObjectModel(ObjectModel&&) noexcept = default;
ObjectModel& ObjectModel::operator=(ObjectModel&&) noexcept = default;

TemplateViewOptions stage1_grid_options(TemplateViewOptions::Framing framing) {
  TemplateViewOptions vo;
  vo.views = nets::kStage1Views, vo.inplane = nets::kStage1Inplane, vo.size = T;
  vo.framing = framing;
  return vo;
}

const TemplateMaps& ObjectModel::stage3_template(Networks& n, size_t i) const {
  if (i >= bank.count()) throw std::out_of_range("stage3_template: template " + std::to_string(i) + " of " + std::to_string(bank.count()));
  if (auto it = stage3_.find(i); it != stage3_.end()) return it->second;
  if (stage3_.size() >= kStage3Cached) stage3_.clear();  // bounded: ~65 KB a template
  ensure_raster(n);
  TemplateViewOptions vo = bank.options;
  vo.framing = TemplateViewOptions::Framing::Sphere;
  const TemplateFrame frame = template_frame(mesh, vo);
  RenderBatch rb;
  rb.width = rb.height = T;
  rb.near_mm = std::max(1.0, 0.01 * mesh.diameter);
  rb.cameras = {frame.camera};
  rb.instances = {{raster_mesh_, {bank.views[i].pose}}};
  const RenderOutput out = raster_->render(rb);
  TemplateMaps t{Image8{T, T, 3, std::vector<uint8_t>(size_t(T) * T * 3)}, std::vector<uint8_t>(size_t(T) * T),
                 std::vector<float>(size_t(T) * T * 3), frame.camera};
  for (int p = 0; p < T * T; ++p) {
    const bool on = out.instance[size_t(p)] != 0;
    t.mask[size_t(p)] = on ? 255 : 0;
    for (int c = 0; c < 3; ++c) {
      t.rgb.pixels[size_t(p) * 3 + c] = on ? out.rgba[size_t(p) * 4 + c] : 0;
      t.xyz[size_t(p) * 3 + c] = on ? out.xyz[size_t(p) * 4 + c] : 0.0f;
    }
  }
  return stage3_.emplace(i, std::move(t)).first->second;
}

void ObjectModel::ensure_raster(Networks& n) const {
  if (!raster_) raster_ = std::make_unique<Rasterizer>(n.ctx, n.sched), raster_mesh_ = raster_->add_mesh(mesh);
}

const BankTemplate& ObjectModel::bank_template(Networks& n, size_t i) const {
  if (i >= bank.count()) throw std::out_of_range("bank_template: template " + std::to_string(i) + " of " + std::to_string(bank.count()));
  if (auto it = bank_templates_.find(i); it != bank_templates_.end()) return it->second;
  if (bank_templates_.size() >= kStage3Cached) bank_templates_.clear();  // bounded: ~40 KB a template
  const int S = bank.options.size;
  const size_t px = bank.pixels();
  BankTemplate t{Image8{S, S, 3, std::vector<uint8_t>(px * 3)}, std::vector<uint8_t>(px), std::vector<Eigen::half>(px * 3)};
  ensure_raster(n);  // load_object keeps a slim bank: the maps are rendered again
  render_bank_templates(*raster_, raster_mesh_, bank, i, 1, t.rgb.pixels.data(), t.mask.data(), t.xyz.data());
  return bank_templates_.emplace(i, std::move(t)).first->second;
}

TemplateBank ObjectModel::rendered_chunk(Networks& n, size_t first, size_t count) const {
  ensure_raster(n);
  return render_bank_chunk(*raster_, raster_mesh_, bank, first, count);
}

const ColourHistogram& ObjectModel::colours(Networks& n) const {
  if (colours_) return *colours_;
  if (bank.count() == 0) throw std::invalid_argument("ObjectModel::colours: the object has no templates");
  std::vector<TemplateView> views;  // every step-th template: views and in-plane turns alike
  const size_t step = std::max<size_t>(1, bank.count() / kColourTemplates);
  for (size_t i = 0; i < bank.count(); i += step) views.push_back(bank.views[i]);
  auto h = std::make_unique<ColourHistogram>();
  for (const BankTemplate& t : render_views(n, views)) add_masked(*h, t.rgb, t.mask);
  colours_ = std::move(h);
  return *colours_;
}

BankTemplate bank_template_of(const TemplateBank& bank, size_t i) {
  if (i >= bank.count() || !bank.has_maps())
    throw std::out_of_range("bank_template_of: template " + std::to_string(i) + " of " + std::to_string(bank.count()) +
                            (bank.has_maps() ? "" : " (a slim bank has no maps)"));
  const size_t px = bank.pixels();
  return {bank.rgb_image(i), std::vector<uint8_t>(bank.mask_of(i), bank.mask_of(i) + px),
          std::vector<Eigen::half>(bank.xyz_of(i), bank.xyz_of(i) + px * 3)};
}

std::vector<BankTemplate> ObjectModel::render_views(Networks& n, const std::vector<TemplateView>& views) const {
  TemplateBank b;  // the bank's size and near plane, these views
  b.options = bank.options, b.diameter = bank.diameter, b.views = views;
  ensure_raster(n);
  const TemplateBank rendered = render_bank_chunk(*raster_, raster_mesh_, b, 0, views.size());
  std::vector<BankTemplate> out;
  out.reserve(views.size());
  for (size_t i = 0; i < views.size(); ++i) out.push_back(bank_template_of(rendered, i));
  return out;
}

std::vector<float> template_cell_coverage(const TemplateBank& bank, const nets::PretrainedCells& cells) {
  if (!bank.has_maps()) throw std::invalid_argument("template_cell_coverage: the bank has no masks (a slim bank)");
  const int C = cells.options().cells;
  std::vector<float> cov;
  cov.reserve(bank.count() * size_t(C) * C);
  for (size_t i = 0; i < bank.count(); ++i) {
    const std::vector<float> c = nets::mask_cell_coverage(bank.mask_of(i), bank.options.size, C);
    cov.insert(cov.end(), c.begin(), c.end());
  }
  return cov;
}

void round_coverage_as_cached(std::vector<float>& coverage) {
  for (float& w : coverage) w = float(Eigen::half(w));
}

void weight_cells_by_template_masks(std::vector<float>& d, const std::vector<float>& coverage, const nets::PretrainedCells& cells) {
  const int C = cells.options().cells;
  const size_t dim = size_t(cells.dim()), cc = size_t(C) * C;
  if (d.size() % dim || coverage.size() != d.size() / dim * cc)
    throw std::invalid_argument("weight_cells_by_template_masks: " + std::to_string(d.size()) + " floats of descriptors and " +
                                std::to_string(coverage.size()) + " of coverage do not describe the same templates");
  for (size_t i = 0; i < d.size() / dim; ++i)
    nets::weight_cells(d.data() + i * dim, std::vector<float>(coverage.begin() + long(i * cc), coverage.begin() + long((i + 1) * cc)),
                       cells.channels(), C);
}

ObjectModel load_object(Networks& n, const std::string& model_path, const ObjectOptions& o,
                        const std::function<void(const char*, size_t, size_t)>& progress) {
  const Stopwatch t0;
  if (o.onboard.views.size != T)
    throw std::invalid_argument("templates must be " + std::to_string(T) + " pixels (the networks' input), not " +
                                std::to_string(o.onboard.views.size));
  if (o.cells_head && !(n.cells && n.cell_head))  // before any onboarding work
    throw std::invalid_argument("the cell head was asked for, but the weights file '" + n.weights_path +
                                "' has none (osop-train stage2m), or the pretrained extractor is absent");
  ObjectModel m;
  m.mesh = load_mesh(model_path, o.onboard.mesh);
  const std::string bank_path = o.cache_dir.empty() ? "" : (fs::path(o.cache_dir) / "templates.osopbank").string();
  const std::string feat_path = o.cache_dir.empty() ? "" : (fs::path(o.cache_dir) / "features.safetensors").string();
  bool bank_loaded = false;
  if (!bank_path.empty() && !o.force && bank_is_current(bank_path, model_path, o.onboard)) {
    try {
      m.bank = TemplateBank::load(bank_path);
      bank_loaded = true;
    } catch (const BankError& e) {  // a corrupt cache is rebuilt, not used
      std::fprintf(stderr, "osop: %s; rebuilding it\n", e.what());
    }
  }
  const auto template_progress = [&](size_t d, size_t t) { if (progress) progress("templates", d, t); };
  if (!bank_loaded) {
    // Only the trained stage 2 reads every template's maps at once; the cells render them a
    // chunk at a time, so a fresh bank starts slim (92K templates' maps would be 3.8 GB).
    m.bank = o.trained_stage2 ? onboard(n.ctx, n.sched, m.mesh, model_path, o.onboard, template_progress)
                              : onboard_views(m.mesh, model_path, o.onboard);
    if (!o.cache_dir.empty()) fs::create_directories(o.cache_dir);  // the features are saved before the bank
  }
  // What is computed from the templates' pixels needs the maps; a slim bank from the cache
  // gets them rendered again (only when a feature cache is missing or stale).
  const auto ensure_maps = [&] {
    if (!m.bank.has_maps()) render_bank_maps(n.ctx, n.sched, m.mesh, m.bank, o.onboard.batch, template_progress);
  };
  const size_t count = m.bank.count(), dim = nets::kStage2VectorSize;
  const TemplateViewOptions::Framing grid = o.stage1_grid_box && n.stage1.features() == nets::Stage1Features::Pretrained
                                                ? TemplateViewOptions::Framing::BoundingBox
                                                : TemplateViewOptions::Framing::Sphere;
  if (o.trained_stage2) m.stage2 = vk::Buffer(n.ctx, count * dim * 4, vk::MemoryUsage::Device, "stage2 templates");
  // The cache holds two parts with their own keys: the stage-2 vectors (shared backbone +
  // stage 2; absent when onboarded without them) and the stage-1 descriptor (stage 1's
  // backbone); each is rebuilt on its own.
  // The templates' identity: the model file, and how the bank frames them (a rebuilt bank
  // of another framing has the same count but other images).
  const std::string key_model = std::to_string(m.bank.model_hash) + ":bank" + std::to_string(TemplateBank::kContentVersion) + ":framing" +
                                std::to_string(int(m.bank.options.framing)) + ":" + std::to_string(m.bank.options.crop_fill),
                    key_w = std::to_string(n.features_hash),
                    key_d = std::to_string(n.descriptor_hash) + (grid == TemplateViewOptions::Framing::BoundingBox ? ":grid-box" : "");
  const auto desc_dim = [&](int k) { return nets::stage1_level_dim(n.stage1.features(), k); };
  bool stage2_cached = !o.trained_stage2, desc_cached = false;  // not wanted: nothing to compute
  std::vector<float> stage2_host;
  if (!feat_path.empty() && !o.force && fs::exists(feat_path)) {
    nn::WeightFile f;
    try {
      f = nn::WeightFile::load(feat_path);
    } catch (const nn::WeightError& e) {  // a corrupt cache is rebuilt, not used
      std::fprintf(stderr, "osop: %s (the feature cache); rebuilding it\n", e.what());
    }
    auto& md = f.metadata();
    if (md["model_hash"] == key_model && md["count"] == std::to_string(count)) {
      if (md["features_hash"] == key_w && f.has("stage2")) {
        if (o.trained_stage2) stage2_host = f.get("stage2", {int64_t(count), int64_t(dim)});
        stage2_cached = true;
      }
      if (md["descriptor_hash"] == key_d) {
        for (int k = 0; k < nets::kLevels; ++k)
          m.descriptor.vectors[size_t(k)] = f.get("desc" + std::to_string(k), {nets::kStage1Templates, desc_dim(k)});
        desc_cached = true;
      }
    }
  }
  if (!desc_cached) {
    if (progress) progress("stage-1 descriptor", 0, 1);
    const Stopwatch td;
    m.descriptor = compute_descriptor(n, m.mesh, grid);
    m.onboard_times.descriptor = td.seconds();
  }
  const bool computed_stage2 = !stage2_cached;
  if (computed_stage2) {
    ensure_maps();
    stage2_host = compute_stage2(n, m.bank, m.stage2, progress);
  }
  if (!feat_path.empty() && (computed_stage2 || !desc_cached)) {
    nn::WeightFile f;
    if (!stage2_host.empty()) f.put("stage2", {int64_t(count), int64_t(dim)}, std::move(stage2_host), /*f16=*/true);
    for (int k = 0; k < nets::kLevels; ++k)
      f.put("desc" + std::to_string(k), {nets::kStage1Templates, desc_dim(k)}, m.descriptor.vectors[size_t(k)]);
    f.metadata()["model_hash"] = key_model;
    f.metadata()["features_hash"] = key_w;
    f.metadata()["descriptor_hash"] = key_d;
    f.metadata()["count"] = std::to_string(count);
    f.save(feat_path);
    // f16 storage: use what was stored, so a cached run and this one agree exactly.
    if (o.trained_stage2) stage2_host = nn::WeightFile::load(feat_path).get("stage2", {int64_t(count), int64_t(dim)});
  }
  // stage2_host now holds the stored (f16) vectors, unless they were just computed and not
  // saved — then compute_stage2 already left them in m.stage2.
  if (o.trained_stage2 && (stage2_cached || !feat_path.empty()))
    n.sched.upload(m.stage2, stage2_host.data(), stage2_host.size() * 4);
  m.stage1 = std::make_unique<nets::Stage1::Object>(n.ctx, n.sched, n.stage1, m.descriptor);
  if (n.cells) {
    // The untrained pretrained-cell descriptors of every template (nets/pretrained_cells.hpp).
    const int64_t cdim = n.cells->dim();
    const std::string cells_path = o.cache_dir.empty() ? "" : (fs::path(o.cache_dir) / "cells.safetensors").string();
    const std::string key_c = std::to_string(n.cells_hash);
    const int64_t cc = int64_t(n.cells->options().cells) * n.cells->options().cells;
    std::vector<float> cells;
    if (!cells_path.empty() && !o.force && fs::exists(cells_path)) {
      try {
        nn::WeightFile f = nn::WeightFile::load(cells_path);
        auto& md = f.metadata();
        if (md["model_hash"] == key_model && md["count"] == std::to_string(count) && md["cells_hash"] == key_c && f.has("coverage") &&
            f.has("cells_scale")) {  // a float16 store (before int8) is rebuilt
          cells = nets::dequantize_cells({f.get("cells", {int64_t(count), cdim}), f.get("cells_scale", {int64_t(count), cc})},
                                         n.cells->channels());
          m.cell_coverage = f.get("coverage", {int64_t(count), cc});
        }
      } catch (const nn::WeightError& e) {  // a corrupt cache is rebuilt, not used
        std::fprintf(stderr, "osop: %s (the cell-descriptor cache); rebuilding it\n", e.what());
        cells.clear();
      }
    }
    if (cells.empty()) {
      // A render call's worth of templates at a time (render_batch_views: 1,170 of 64^2
      // under its 256 MB budget, 48 MB of maps), their maps from the bank when it has them, else rendered now and
      // dropped after (the same pixels: template_bank.hpp); described 256 at a time.
      // Rendering fewer views per call costs more per view (measured: 256 a call, 2 ms a
      // template; 1,512 in one call, 0.36 ms).
      const bool whole = m.bank.has_maps();  // one pass over the bank's own maps
      const size_t render_chunk = whole ? count : render_batch_views(m.bank.options.size, o.onboard.batch);
      const size_t describe_chunk = 256;
      m.cell_coverage.clear();
      m.cell_coverage.reserve(size_t(count) * size_t(cc));
      cells.reserve(size_t(count) * size_t(cdim));
      for (size_t r0 = 0; r0 < count; r0 += render_chunk) {
        const size_t nr = std::min(render_chunk, count - r0);
        const Stopwatch tr;
        const TemplateBank rendered = whole ? TemplateBank{} : m.rendered_chunk(n, r0, nr);
        m.onboard_times.render += tr.seconds();
        const TemplateBank& maps = whole ? m.bank : rendered;
        const size_t first = whole ? r0 : 0;  // template r0's index in `maps`
        for (size_t b0 = 0; b0 < nr; b0 += describe_chunk) {
          const size_t nb = std::min(describe_chunk, nr - b0);
          std::vector<Image8> imgs;
          for (size_t i = first + b0; i < first + b0 + nb; ++i) {
            imgs.push_back(maps.rgb_image(i));
            const std::vector<float> c = nets::mask_cell_coverage(maps.mask_of(i), maps.options.size, n.cells->options().cells);
            m.cell_coverage.insert(m.cell_coverage.end(), c.begin(), c.end());
          }
          const Stopwatch tc;
          const std::vector<float> v = n.cells->describe(imgs);
          m.onboard_times.cells += tc.seconds();
          cells.insert(cells.end(), v.begin(), v.end());
          if (progress) progress("template cells", r0 + b0 + nb, count);
        }
      }
      // As the cache stores them (int8 cells, float16 coverage), cached or not, so that
      // every run of an object matches against the same values.
      nets::QuantizedCells q = nets::quantize_cells(cells, n.cells->channels());
      cells = nets::dequantize_cells(q, n.cells->channels());
      round_coverage_as_cached(m.cell_coverage);
      if (!cells_path.empty()) {
        nn::WeightFile f;
        f.put("cells", {int64_t(count), cdim}, std::move(q.q), nn::Dtype::I8);
        f.put("cells_scale", {int64_t(count), cc}, std::move(q.scale));
        // f16: coverage of a binary 64^2 mask is k/64, exact (the bank keeps no masks).
        f.put("coverage", {int64_t(count), cc}, m.cell_coverage, /*f16=*/true);
        f.metadata()["model_hash"] = key_model;
        f.metadata()["cells_hash"] = key_c;
        f.metadata()["count"] = std::to_string(count);
        fs::create_directories(o.cache_dir);
        f.save(cells_path);
      }
    }
    if (o.cells_head) {  // (checked above: the head is there)
      n.cell_head->project(cells.data(), count, n.cells->options().cells);
      m.cells_headed = true;
    }
    if (o.cells_template_masked) weight_cells_by_template_masks(cells, m.cell_coverage, *n.cells), m.cells_weighted = true;
    m.cells = vk::Buffer(n.ctx, cells.size() * 4, vk::MemoryUsage::Device, "template cells");
    n.sched.upload(m.cells, cells.data(), cells.size() * 4);
  }
  // The cache keeps a slim bank (poses and cameras), and so does the object in memory:
  // a fresh onboarding and a cached one render their templates on demand alike.
  if (!bank_loaded && !bank_path.empty()) {
    fs::create_directories(o.cache_dir);
    TemplateBank slim = m.bank;
    slim.drop_maps();
    slim.save(bank_path);
  }
  m.bank.drop_maps();
  m.onboard_seconds = t0.seconds();
  return m;
}

}  // namespace osop::pipeline
