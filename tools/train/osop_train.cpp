// osop-train: trains the OSOP networks from scratch on images osop's rasterizer renders,
// and exports them to the engine's safetensors weights. Every step resumes:
//   osop-train data   --run RUN   renders (or reuses) the training and held-out sets
//   osop-train fit    --run RUN --stage backbone|stage1|stage2|stage3 --steps N [--minutes M]
//   osop-train all    --run RUN   data, then every stage to its default steps
//   osop-train export --run RUN --out assets/weights/osop.safetensors
// A run folder holds the data bundles, ckpt_<stage>.pt (every few minutes and at the end),
// log_<stage>.tsv (loss; "#eval" lines with held-out metrics) and the exact config.
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "io/image.hpp"
#include "io/text_file.hpp"
#include "nn/safetensors.hpp"
#include "render/backgrounds.hpp"
#include "render/procedural_mesh.hpp"
#include "train/data.hpp"
#include "train/stages.hpp"
#include "vk/context.hpp"
#include "vk/scheduler.hpp"

namespace fs = std::filesystem;
namespace F = torch::nn::functional;
using namespace osop;
using namespace osop::train;

namespace {

struct DataOptions {
  std::vector<std::string> objects{OSOP_SHARED_DATA "/ycb"};
  std::string backgrounds = "/usr/share/backgrounds";
  int procedural = 30;
  int pairs = 16000, val_pairs = 1024, scenes = 8000, val_scenes = 512;
  int cell_pairs = 0, val_cell_pairs = 0;  // box-framed pairs (stage2m); none unless asked
  SceneOptions scene;  // stage-1 scenes (size, target scales, cutting occluders)
  std::vector<double> scene_diameters;  // --scene-diameters MIN,MAX (empty: SceneOptions' defaults)
  SceneOptions scene_options() const {
    SceneOptions s = scene;
    if (scene_diameters.size() == 2) s.min_px = scene_diameters[0], s.max_px = scene_diameters[1];
    if (!(s.min_px > 0 && s.max_px >= s.min_px)) throw std::invalid_argument("--scene-diameters: need 0 < MIN <= MAX");
    return s;
  }
  uint64_t seed = 1;
};

void add_data_options(CLI::App* c, DataOptions& d) {
  c->add_option("--objects", d.objects, "folders of training meshes (metres; never the LM-O models)");
  c->add_option("--backgrounds", d.backgrounds, "folder of background photos ('' = procedural only)");
  c->add_option("--procedural", d.procedural, "procedurally generated objects");
  c->add_option("--pairs", d.pairs, "crop/template pairs (backbone, stages 2-3)");
  c->add_option("--scenes", d.scenes, "stage-1 scenes");
  c->add_option("--scene-size", d.scene.size, "stage-1 scene side, px")->check(CLI::Range(64, 512));
  c->add_option("--scene-diameters", d.scene_diameters, "target diameter range in the scene, px: MIN,MAX")->delimiter(',')->expected(2);
  c->add_flag("--scene-log-scale", d.scene.log_uniform, "target diameters log-uniform in that range (else uniform)");
  c->add_option("--scene-cut-occluders", d.scene.cut_occluder, "share of scenes with a distractor in front of part of the target")
      ->check(CLI::Range(0.0, 1.0));
  c->add_option("--scene-distractors", d.scene.distractors, "other objects drawn per batch of scenes")->check(CLI::Range(1, 16));
  c->add_option("--scene-distractor-share", d.scene.distractor_present, "chance that each distractor is in a scene")->check(CLI::Range(0.0, 1.0));
  c->add_option("--scene-target-absent", d.scene.target_absent, "share of scenes without the target")->check(CLI::Range(0.0, 0.9));
  c->add_option("--scene-touching", d.scene.touching, "chance that a distractor lies against the target, at about its depth")
      ->check(CLI::Range(0.0, 1.0));
  c->add_option("--val-pairs", d.val_pairs, "held-out pairs");
  c->add_option("--cell-pairs", d.cell_pairs, "box-framed crop/template pairs (stage2m)");
  c->add_option("--val-cell-pairs", d.val_cell_pairs, "held-out box-framed pairs");
  c->add_option("--val-scenes", d.val_scenes, "held-out scenes");
  c->add_option("--seed", d.seed, "seed of objects and data");
}

// The objects the trainer holds out (every 8th of the set `o` makes, as prepare() splits
// them), written as OBJ (millimetres, with their textures) to out/<name>/: meshes never
// trained on, for held-out scenes (osop synth --units mm).
void write_held_out_objects(const DataOptions& o, const std::string& out) {
  vk::Context ctx;
  vk::Scheduler sched(ctx);
  const BackgroundSource bg(o.backgrounds.empty() ? std::vector<std::string>{} : list_images(o.backgrounds));
  ObjectSetOptions oo;
  oo.mesh_dirs = o.objects, oo.procedural = o.procedural, oo.seed = o.seed;
  const ObjectSet objects(ctx, sched, oo, bg);
  for (size_t i = 7; i < objects.size(); i += 8) {
    const TrainObject& t = objects.objects()[i];
    // "028_skillet_lid/textured.obj" -> 028_skillet_lid, "procedural/9" -> procedural_9
    const bool procedural = t.name.rfind("procedural/", 0) == 0;
    const std::string dir = procedural ? "procedural_" + t.name.substr(11) : t.name.substr(0, t.name.find('/'));
    const fs::path path = fs::path(out) / dir / (dir + ".obj");
    fs::create_directories(path.parent_path());
    write_obj(path.string(), t.mesh);
    std::printf("held-out object %zu: %s -> %s (diameter %.1f mm)\n", i, t.name.c_str(), path.c_str(), t.mesh.diameter);
  }
}

// Renders the data sets (or loads them from the run folder).
Datasets prepare(const std::string& run, const DataOptions& o) {
  fs::create_directories(run);
  vk::Context ctx;
  vk::Scheduler sched(ctx);
  std::vector<std::string> photos;
  if (!o.backgrounds.empty()) photos = list_images(o.backgrounds);
  const BackgroundSource bg(photos);
  ObjectSetOptions oo;
  oo.mesh_dirs = o.objects;
  oo.procedural = o.procedural;
  oo.seed = o.seed;
  ObjectSet objects(ctx, sched, oo, bg);
  std::vector<int> train_ids, val_ids;  // every 8th object is held out
  for (int i = 0; i < int(objects.size()); ++i) (i % 8 == 7 ? val_ids : train_ids).push_back(i);
  {
    std::ofstream f(run + "/objects.txt");
    for (int i = 0; i < int(objects.size()); ++i)
      f << i << "\t" << (i % 8 == 7 ? "held-out" : "train") << "\t" << objects.objects()[size_t(i)].name << "\t"
        << objects.objects()[size_t(i)].mesh.diameter << "\n";
  }
  std::printf("%zu objects (%zu held out), %zu background photos\n", objects.size(), val_ids.size(), bg.photos());
  Datasets d;
  d.run_dir = run;
  std::vector<float> diam;
  for (const auto& t : objects.objects()) diam.push_back(float(t.mesh.diameter));
  d.diameters = torch::tensor(diam);
  const auto timed = [](const char* what, auto&& fn) {
    const auto t0 = std::chrono::steady_clock::now();
    fn();
    std::printf("%s: %.1f s\n", what, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    std::fflush(stdout);
  };
  const auto pairs = [&](PairSet& p, const std::string& name, int n, uint64_t seed, const std::vector<int>& ids,
                         const PairOptions& po = {}) {
    const std::string path = run + "/" + name + ".pt";
    const std::vector<std::string> names{"rgb1", "xyz1", "mask1", "rgb2", "xyz2", "mask2", "obj", "R1", "R2"};
    if (fs::exists(path)) {
      auto v = load_bundle(path, names);
      p = {v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8]};
      if (p.size() == n) return;
    }
    timed(("render " + std::to_string(n) + " " + name).c_str(), [&] { p = render_pairs(objects, bg, n, seed, ids, po); });
    save_bundle(path, {{"rgb1", p.rgb1}, {"xyz1", p.xyz1}, {"mask1", p.mask1}, {"rgb2", p.rgb2}, {"xyz2", p.xyz2},
                       {"mask2", p.mask2}, {"obj", p.obj}, {"R1", p.R1}, {"R2", p.R2}});
  };
  const auto scenes = [&](SceneSet& s, const std::string& name, int n, uint64_t seed, const std::vector<int>& ids) {
    const std::string path = run + "/" + name + ".pt", opts_path = run + "/" + name + ".options";
    const std::string want = describe(o.scene_options());
    const auto report = [&] {
      std::printf("%s: %d, the target absent from %.1f %% (%s)\n", name.c_str(), n, 100 * empty_mask_share(s), want.c_str());
    };
    // Scenes rendered with other options (or before the options were kept) are rendered anew.
    std::string had;
    if (std::ifstream f(opts_path); f) std::getline(f, had);
    if (fs::exists(path) && had == want) {
      auto v = load_bundle(path, {"rgb", "mask", "obj"});
      s = {v[0], v[1], v[2]};
      if (s.size() == n) return report();
    }
    timed(("render " + std::to_string(n) + " " + name).c_str(), [&] { s = render_scenes(objects, bg, n, o.scene_options(), seed, ids); });
    save_bundle(path, {{"rgb", s.rgb}, {"mask", s.mask}, {"obj", s.obj}});
    write_text_atomic(opts_path, want + "\n");
    report();
  };
  pairs(d.pairs, "pairs", o.pairs, o.seed * 100 + 1, train_ids);
  pairs(d.val_pairs, "val_pairs", o.val_pairs, o.seed * 100 + 2, val_ids);
  if (o.cell_pairs > 0) pairs(d.cell_pairs, "cell_pairs", o.cell_pairs, o.seed * 100 + 5, train_ids, box_pair_options());
  if (o.val_cell_pairs > 0) pairs(d.val_cell_pairs, "val_cell_pairs", o.val_cell_pairs, o.seed * 100 + 6, val_ids, box_pair_options());
  scenes(d.scenes, "scenes", o.scenes, o.seed * 100 + 3, train_ids);
  scenes(d.val_scenes, "val_scenes", o.val_scenes, o.seed * 100 + 4, val_ids);
  const std::string tpath = run + "/templates.pt";
  if (fs::exists(tpath)) {
    auto v = load_bundle(tpath, {"rgb", "mask"});
    d.templates = {v[0], v[1]};
  }
  if (!d.templates.rgb.defined() || d.templates.rgb.size(0) != int64_t(objects.size())) {
    timed("render descriptor templates", [&] { d.templates = render_descriptor_templates(objects); });
    save_bundle(tpath, {{"rgb", d.templates.rgb}, {"mask", d.templates.mask}});
  }
  return d;
}

// A montage of the first samples (crop | template | crop mask) and scenes (image | mask).
void write_preview(const std::string& run, const Datasets& d) {
  const int T = nets::kTemplateSize, n = 8, S = int(d.scenes.rgb.size(2));
  Image8 img{3 * T + 2 * S, n * std::max(T, S), 3, {}};
  img.pixels.assign(size_t(img.width) * img.height * 3, 40);
  auto put = [&](const torch::Tensor& chw, int x0, int y0, bool mask) {
    const auto a = chw.accessor<uint8_t, 3>();
    for (int y = 0; y < chw.size(1); ++y)
      for (int x = 0; x < chw.size(2); ++x)
        for (int c = 0; c < 3; ++c)
          img.pixels[(size_t(y0 + y) * img.width + x0 + x) * 3 + c] = mask ? uint8_t(a[0][y][x] * 255) : a[c][y][x];
  };
  for (int i = 0; i < n && i < d.pairs.size() && i < d.scenes.size(); ++i) {
    const int y0 = i * std::max(T, S);
    put(d.pairs.rgb1[i], 0, y0, false);
    put(d.pairs.rgb2[i], T, y0, false);
    put(d.pairs.mask1[i], 2 * T, y0, true);
    put(d.scenes.rgb[i], 3 * T, y0, false);
    put(d.scenes.mask[i], 3 * T + S, y0, true);
  }
  write_image8(run + "/preview.png", img);
  if (d.cell_pairs.size() == 0) return;
  // The box-framed pairs: 16 rows of four (crop | template | crop mask), every 97th pair.
  Image8 cp{4 * 3 * T, 16 * T, 3, {}};
  cp.pixels.assign(size_t(cp.width) * cp.height * 3, 40);
  for (int k = 0; k < 64; ++k) {
    const int64_t i = (int64_t(k) * 97) % d.cell_pairs.size();
    const int x0 = (k % 4) * 3 * T, y0 = (k / 4) * T;
    const auto put_cp = [&](const torch::Tensor& chw, int x1, bool mask) {
      const auto a = chw.accessor<uint8_t, 3>();
      for (int y = 0; y < T; ++y)
        for (int x = 0; x < T; ++x)
          for (int c = 0; c < 3; ++c) cp.pixels[(size_t(y0 + y) * cp.width + x1 + x) * 3 + c] = mask ? uint8_t(a[0][y][x] * 255) : a[c][y][x];
    };
    put_cp(d.cell_pairs.rgb1[i], x0, false);
    put_cp(d.cell_pairs.rgb2[i], x0 + T, false);
    put_cp(d.cell_pairs.mask1[i], x0 + 2 * T, true);
  }
  write_image8(run + "/preview_cell_pairs.png", cp);
}

// The tensors of stage 1's extractor copy that fine-tuning changed (compared bit for bit
// with the pretrained network), under the engine's names after kStage1PretrainedPrefix
// ("pretrained.mnv2.block12.dw.weight"); none for a frozen run. The engine runs stage 1 on
// the pretrained file with these replacing its own (nets::stage1_extractor_weights).
void export_tuned_extractor(Networks& n, std::vector<ExportTensor>& out) {
  if (!n.stage1m->extractor || !n.mnv2) return;
  const auto original = n.mnv2->named_parameters();
  for (const auto& p : n.stage1m->extractor->named_parameters()) {
    const torch::Tensor v = p.value().detach().contiguous().to(torch::kFloat32);
    if (torch::equal(v, original[p.key()])) continue;
    out.push_back({std::string(nets::kStage1PretrainedPrefix) + MobileNetV2Impl::engine_name(p.key()), v.sizes().vec(),
                   std::vector<float>(v.data_ptr<float>(), v.data_ptr<float>() + v.numel())});
  }
}

// stage1m: also stage 1 on the pretrained extractor (names kStage1PretrainedPrefix + ...).
void export_weights(Networks& n, const std::string& out, bool stage1m) {
  std::vector<ExportTensor> t;
  export_blocks(n.backbone->layers, t);
  export_blocks(n.stage1->backbone->layers, t, n.stage1->backbone->prefix);
  export_blocks(n.stage1->blocks(), t);
  if (stage1m) {
    export_blocks(n.stage1m->blocks(), t, nets::kStage1PretrainedPrefix);
    export_tuned_extractor(n, t);
  }
  export_blocks({n.stage2->proj}, t);
  std::vector<ConvBlock> s3{n.stage3->feat};
  s3.insert(s3.end(), n.stage3->head.begin(), n.stage3->head.end());
  export_blocks(s3, t);
  nn::WeightFile w;
  for (auto& e : t) w.put(e.name, e.shape, std::move(e.values), /*f16=*/false);
  w.metadata()["format"] = "osop-networks";
  w.metadata()["architecture"] = "engine/nets/arch.hpp v1";
  w.save(out);
  std::printf("wrote %zu tensors to %s\n", t.size(), out.c_str());
}

// Gives every batch norm random statistics and affine parameters, so that a parity check
// of freshly initialised networks also tests the folding.
void randomize_batch_norms(torch::nn::Module& m) {
  torch::NoGradGuard ng;
  for (auto& sub : m.modules(/*include_self=*/true))
    if (auto* bn = sub->as<torch::nn::BatchNorm2d>()) {
      bn->running_mean.uniform_(-0.5, 0.5);
      bn->running_var.uniform_(0.5, 2.0);
      bn->weight.uniform_(0.5, 1.5);
      bn->bias.uniform_(-0.2, 0.2);
    }
}

torch::Tensor image_tensor(const Image8& img) {  // 1 x 3 x H x W floats in [0, 255]
  torch::Tensor t = torch::zeros({1, 3, img.height, img.width});
  auto a = t.accessor<float, 4>();
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < img.width; ++x)
      for (int c = 0; c < 3; ++c) a[0][c][y][x] = img.at(x, y)[c];
  return t;
}

// A template mask for the parity pairs: a random disc, 1 x 1 x T x T.
torch::Tensor disc_mask(int T, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0, 1);
  torch::Tensor m = torch::zeros({1, 1, T, T});
  auto a = m.accessor<float, 4>();
  const double cx = 20 + 24 * u(rng), cy = 20 + 24 * u(rng), r = 10 + 16 * u(rng);
  for (int y = 0; y < T; ++y)
    for (int x = 0; x < T; ++x) a[0][0][y][x] = (x - cx) * (x - cx) + (y - cy) * (y - cy) < r * r ? 1.f : 0.f;
  return m;
}

// A tensor into a parity file as f32 values (f16 on disk when asked); a leading batch of
// one is dropped from 4-D shapes.
void put_tensor(nn::WeightFile& w, const std::string& name, const torch::Tensor& t, bool f16) {
  const torch::Tensor c = t.contiguous().to(torch::kFloat32);
  std::vector<int64_t> shape = c.sizes().vec();
  if (!shape.empty() && shape[0] == 1 && shape.size() == 4) shape.erase(shape.begin());
  w.put(name, shape, std::vector<float>(c.data_ptr<float>(), c.data_ptr<float>() + c.numel()), f16);
}

// Stage 1 on the pretrained extractor: descriptors of the templates (rgb 0..255 x mask) and
// the scene's mask from MobileNetV2's taps, as "in.pdesc<k>" and "out.stage1m_mask" (plus
// the inputs, unless already there).
void put_stage1m_parity(Networks& n, const torch::Tensor& trgb, const torch::Tensor& tmask, const torch::Tensor& scene, nn::WeightFile& w) {
  torch::NoGradGuard ng;
  n.stage1m->eval();
  const auto put = [&](const std::string& name, const torch::Tensor& t, bool f16) {
    if (!w.has(name)) put_tensor(w, name, t, f16);
  };
  const torch::Tensor masked = trgb * tmask;
  MobileNetV2Impl& x = stage1m_extractor(n);  // tuned blocks included
  const auto pdesc = template_descriptors(x.levels(pretrained_input(masked / 255.0)), tmask);
  std::vector<torch::Tensor> pd;
  for (int k = 0; k < nets::kLevels; ++k) {
    put("in.pdesc" + std::to_string(k), pdesc[size_t(k)], false);
    pd.push_back(pdesc[size_t(k)].unsqueeze(0));
  }
  put("in.scene", scene, true);
  put("in.templates_rgb", masked.slice(0, 0, 4), true);
  put("in.templates_mask", tmask.slice(0, 0, 4), true);
  put("out.stage1m_mask", torch::sigmoid(n.stage1m->forward(x.levels(pretrained_input(scene / 255.0)), pd)), false);
}

// The stored pair of the pretrained-feature stage 1 alone (assets/weights/parity_stage1m.safetensors),
// from a run's stage1m checkpoint: procedural templates (disc masks) and scene.
void write_stage1m_parity(Networks& n, const std::string& path) {
  std::mt19937_64 rng(6);
  const int T = nets::kTemplateSize, S = 128, N = nets::kStage1Templates;
  std::vector<torch::Tensor> timgs, tmasks;
  for (int i = 0; i < N; ++i) {
    timgs.push_back(image_tensor(procedural_texture(T, T, rng)));
    tmasks.push_back(disc_mask(T, rng));
  }
  nn::WeightFile w;
  put_stage1m_parity(n, torch::cat(timgs), torch::cat(tmasks), image_tensor(procedural_texture(S, S, rng)), w);
  w.metadata()["format"] = "osop-parity";
  w.save(path);
  std::printf("wrote the stage1m parity pair to %s\n", path.c_str());
}

// Adds (or replaces) the pretrained-feature stage 1 of a run in an existing weights file,
// leaving its other networks as they are.
void merge_stage1m(Networks& n, const std::string& into) {
  const nn::WeightFile base = nn::WeightFile::load(into);
  nn::WeightFile w;
  for (const auto& [name, t] : base.tensors())
    if (name.rfind(nets::kStage1PretrainedPrefix, 0) != 0) w.put(name, t.shape, t.values, t.dtype);
  w.metadata() = base.metadata();
  std::vector<ExportTensor> t;
  export_blocks(n.stage1m->blocks(), t, nets::kStage1PretrainedPrefix);
  export_tuned_extractor(n, t);
  for (auto& e : t) w.put(e.name, e.shape, std::move(e.values), /*f16=*/false);
  w.save(into);
  std::printf("wrote %zu stage1m tensors into %s\n", t.size(), into.c_str());
}

// Adds (or replaces) a run's cell head (stage2m) in an existing weights file, and writes its
// parity pair: random unit cells in the engine's descriptor layout (cell major, channels
// inner, each cell unit / C), projected as templates are and as a query is.
void merge_cell_head(Networks& n, const std::string& into, const std::string& parity) {
  torch::NoGradGuard ng;
  n.cell_head->eval();
  const nn::WeightFile base = nn::WeightFile::load(into);
  nn::WeightFile w;
  for (const auto& [name, t] : base.tensors())
    if (name.rfind(nets::kCellHeadPrefix, 0) != 0) w.put(name, t.shape, t.values, t.dtype);
  w.metadata() = base.metadata();
  int count = 0;
  for (const auto& item : n.cell_head->named_parameters()) {  // "fc1.weight", ...
    const torch::Tensor v = item.value().detach().contiguous();
    w.put(std::string(nets::kCellHeadPrefix) + item.key(), v.sizes().vec(), std::vector<float>(v.data_ptr<float>(), v.data_ptr<float>() + v.numel()));
    ++count;
  }
  w.save(into);
  std::printf("wrote %d cell-head tensors into %s\n", count, into.c_str());
  const int64_t B = 4, C = nets::kStage2Cells, ch = n.cell_head->fc1->options.in_channels();
  torch::manual_seed(11);
  const torch::Tensor cells = F::normalize(torch::randn({B, ch, C, C}) + 0.5, F::NormalizeFuncOptions().dim(1));
  const torch::Tensor proj = n.cell_head->project(cells), query = proj * n.cell_head->weight(cells);
  const auto engine_layout = [&](const torch::Tensor& t) {  // B x ch x C x C -> B x (C C ch), / C
    const torch::Tensor e = (t.permute({0, 2, 3, 1}).contiguous() / double(C)).reshape({B, -1});
    return std::vector<float>(e.data_ptr<float>(), e.data_ptr<float>() + e.numel());
  };
  nn::WeightFile pw;
  pw.put("in.descriptors", {B, C * C * ch}, engine_layout(cells));
  pw.put("out.projected", {B, C * C * ch}, engine_layout(proj));
  pw.put("out.query", {B, C * C * ch}, engine_layout(query));
  pw.metadata()["format"] = "osop-parity";
  pw.save(parity);
  std::printf("wrote the cell-head parity pair to %s\n", parity.c_str());
}

// A stored input/output pair of every network (assets/weights/parity.safetensors): the
// engine's test runs the same inputs through the exported weights and must agree.
void write_parity(Networks& n, const std::string& path) {
  torch::NoGradGuard ng;
  n.backbone->eval(), n.stage1->eval(), n.stage2->eval(), n.stage3->eval();
  std::mt19937_64 rng(5);
  const int T = nets::kTemplateSize, S = 128, N = nets::kStage1Templates;
  const auto norm = [](const torch::Tensor& x) { return (x / 255.0 - nets::kInputMean) / nets::kInputStd; };
  const auto disc = [&](int count) {  // template masks: random discs
    std::vector<torch::Tensor> m;
    for (int i = 0; i < count; ++i) m.push_back(disc_mask(T, rng));
    return torch::cat(m);
  };
  std::vector<torch::Tensor> timgs;
  for (int i = 0; i < N; ++i) timgs.push_back(image_tensor(procedural_texture(T, T, rng)));
  const torch::Tensor trgb = torch::cat(timgs), tmask = disc(N);
  const auto tdesc = template_descriptors(n.stage1->backbone->forward(norm(trgb * tmask)), tmask);  // N x D_k each
  const torch::Tensor scene = image_tensor(procedural_texture(S, S, rng));
  const torch::Tensor patch = image_tensor(procedural_texture(T, T, rng)), templ = image_tensor(procedural_texture(T, T, rng));
  const auto levels = n.stage1->backbone->forward(norm(scene));  // stage 1's own backbone
  std::vector<torch::Tensor> desc;
  for (const auto& d : tdesc) desc.push_back(d.unsqueeze(0));
  const torch::Tensor mask = torch::sigmoid(n.stage1->forward(levels, desc));
  const auto pl = n.backbone->forward(norm(patch)), tl = n.backbone->forward(norm(templ));
  const torch::Tensor s2 = n.stage2->forward(pl[nets::kStage2Level]);
  const torch::Tensor s3 = n.stage3->forward(pl, tl);
  nn::WeightFile w;
  const auto put = [&](const std::string& name, const torch::Tensor& t, bool f16) { put_tensor(w, name, t, f16); };
  put("in.scene", scene, true);  // 0..255 integers: exact in f16
  put("in.patch", patch, true);
  put("in.template", templ, true);
  put("in.templates_rgb", (trgb * tmask).slice(0, 0, 4), true);
  put("in.templates_mask", tmask.slice(0, 0, 4), true);
  for (int k = 0; k < nets::kLevels; ++k) {
    put("in.desc" + std::to_string(k), tdesc[size_t(k)], false);
    put("out.scene_level" + std::to_string(k), levels[size_t(k)], false);
  }
  put("out.stage1_mask", mask, false);
  if (n.mnv2) put_stage1m_parity(n, trgb, tmask, scene, w);
  put("out.stage2", s2, false);
  put("out.stage3", s3, false);
  w.metadata()["format"] = "osop-parity";
  w.save(path);
  std::printf("wrote the parity pair to %s\n", path.c_str());
}

// The pretrained MobileNetV2's stored input/output pair (assets/pretrained/parity.safetensors):
// random inputs at two sizes (an odd one exercises TF SAME's asymmetric padding) through
// the libtorch MobileNetV2 built from arch.hpp; the engine must reproduce the level taps.
void write_mobilenet_parity(const std::string& weights, const std::string& path) {
  torch::NoGradGuard ng;
  const nn::WeightFile w = nn::WeightFile::load(weights);
  MobileNetV2 net(w);
  net->eval();
  torch::manual_seed(11);
  nn::WeightFile out;
  const auto put = [&](const std::string& name, const torch::Tensor& t) {
    const torch::Tensor c = t.contiguous().to(torch::kFloat32);
    std::vector<int64_t> shape = c.sizes().vec();
    shape.erase(shape.begin());  // batch 1
    out.put(name, shape, std::vector<float>(c.data_ptr<float>(), c.data_ptr<float>() + c.numel()));
  };
  const std::vector<int> taps(nets::kMobileNetV2LevelBlock.begin(), nets::kMobileNetV2LevelBlock.end());
  for (const auto& [h, wd] : {std::pair{128, 128}, std::pair{67, 45}}) {
    const std::string key = std::to_string(h) + "x" + std::to_string(wd);
    const torch::Tensor x = torch::rand({1, 3, h, wd}) * 2 - 1;
    put("in." + key, x);
    const auto levels = net->forward(x, taps);
    for (size_t k = 0; k < taps.size(); ++k) put("out." + key + ".block" + std::to_string(taps[k]), levels[k]);
  }
  out.metadata()["format"] = "osop-mobilenet-v2-parity";
  out.metadata()["weights"] = fs::path(weights).filename().string();
  out.save(path);
  std::printf("wrote the MobileNetV2 parity pair to %s\n", path.c_str());
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"osop-train: trains the OSOP networks on images osop renders"};
  app.require_subcommand(1);
  std::string run = "train-run";
  DataOptions data;
  FitOptions fo;
  std::string out = "assets/weights/osop.safetensors";
  int threads = 2;
  app.add_option("--threads", threads, "libtorch threads");
  std::string pretrained = "assets/pretrained/mobilenet_v2_imagenet.safetensors";
  app.add_option("--pretrained", pretrained, "the pretrained MobileNetV2 (osop import-tflite) that stage1m runs on")->capture_default_str();

  auto* c_data = app.add_subcommand("data", "render the training and held-out sets into the run folder");
  c_data->add_option("--run", run, "run folder")->required();
  add_data_options(c_data, data);

  auto* c_fit = app.add_subcommand("fit", "train one stage (resumes from its checkpoint)");
  c_fit->add_option("--run", run, "run folder")->required();
  c_fit->add_option("--stage", fo.stage, "backbone, stage1, stage1m (stage 1 on the pretrained extractor), stage2, stage2m (stage 2 on it) or stage3")->required();
  c_fit->add_option("--steps", fo.steps, "total steps of the stage")->required();
  c_fit->add_option("--minutes", fo.minutes, "stop (with a checkpoint) after this long");
  c_fit->add_option("--batch", fo.batch, "batch size (0 = the stage's default)");
  c_fit->add_option("--lr", fo.lr, "Adam learning rate");
  c_fit->add_option("--eval-every", fo.eval_every, "held-out evaluation interval, steps");
  c_fit->add_option("--phase", fo.phase, "training phase: a higher one restarts the step count from the checkpoint's weights");
  c_fit->add_option("--backbone-lr-scale", fo.backbone_lr_scale, "stage 1: learning rate of its backbone copy relative to --lr (stage1m: of its tuned extractor blocks)");
  c_fit->add_option("--tune-from-block", fo.tune_from_block,
                    "stage1m: fine-tune stage 1's copy of MobileNetV2 from this block to block 12 (-1: frozen)")
      ->check(CLI::Range(-1, 12));
  c_fit->add_option("--ranking-weight", fo.ranking_weight, "stage 2: weight of the ranking term (0 = the paper's triplet loss alone)");
  add_data_options(c_fit, data);

  auto* c_eval = app.add_subcommand("eval", "held-out metrics of every trained stage");
  c_eval->add_option("--run", run, "run folder")->required();
  add_data_options(c_eval, data);

  auto* c_export = app.add_subcommand("export", "write the trained networks as engine weights (safetensors)");
  c_export->add_option("--run", run, "run folder")->required();
  c_export->add_option("--out", out, "output .safetensors");

  auto* c_parity = app.add_subcommand("parity", "write weights and a stored input/output pair for the engine's parity test");
  bool random_init = false;
  std::string parity_out = "assets/weights/parity.safetensors";
  c_parity->add_option("--run", run, "run folder (its checkpoints)");
  c_parity->add_flag("--random", random_init, "freshly initialised networks (random batch-norm statistics) instead");
  c_parity->add_option("--weights", out, "where to write the weights");
  c_parity->add_option("--out", parity_out, "where to write the pair");
  std::string cells_parity;
  c_parity->add_option("--cells-parity", cells_parity, "also put the cell head (stage2m) into the weights and write its pair here");

  auto* c_s1m = app.add_subcommand("export-stage1m", "add a run's pretrained-feature stage 1 to a weights file, and write its parity pair");
  std::string s1m_into = "assets/weights/osop.safetensors", s1m_parity = "assets/weights/parity_stage1m.safetensors";
  c_s1m->add_option("--run", run, "run folder (its ckpt_stage1m.pt)")->required();
  c_s1m->add_option("--into", s1m_into, "weights file to add the tensors to")->capture_default_str();
  c_s1m->add_option("--parity", s1m_parity, "where to write the stage1m parity pair")->capture_default_str();

  auto* c_s2m = app.add_subcommand("export-stage2m", "add a run's cell head (stage 2 on the pretrained cells) to a weights file, and write its parity pair");
  std::string s2m_into = "assets/weights/osop.safetensors", s2m_parity = "assets/weights/parity_cells.safetensors";
  c_s2m->add_option("--run", run, "run folder (its ckpt_stage2m.pt)")->required();
  c_s2m->add_option("--into", s2m_into, "weights file to add the tensors to")->capture_default_str();
  c_s2m->add_option("--parity", s2m_parity, "where to write the cell-head parity pair")->capture_default_str();

  auto* c_mparity = app.add_subcommand("parity-mobilenet", "a stored input/output pair of the pretrained MobileNetV2 for the engine's parity test");
  std::string mnv2_weights = "assets/pretrained/mobilenet_v2_imagenet.safetensors", mnv2_out = "assets/pretrained/parity.safetensors";
  c_mparity->add_option("--weights", mnv2_weights, "MobileNetV2 weights (osop import-tflite)")->capture_default_str();
  c_mparity->add_option("--out", mnv2_out, "where to write the pair")->capture_default_str();

  auto* c_held = app.add_subcommand("held-out-objects", "write the objects the trainer holds out (every 8th), as OBJ in mm, for held-out scenes");
  std::string held_out = "held-out-objects";
  c_held->add_option("--out", held_out, "folder to write them to")->capture_default_str();
  add_data_options(c_held, data);

  auto* c_demo = app.add_subcommand("demo-object", "write a procedural object never trained on (assets/demo)");
  std::string demo_out = "assets/demo/demo_object.obj";
  uint64_t demo_seed = 2026;
  c_demo->add_option("--out", demo_out, "OBJ to write (with .mtl and .png)");
  c_demo->add_option("--seed", demo_seed, "generator seed (training objects use --seed 1)");

  CLI11_PARSE(app, argc, argv);
  torch::set_num_threads(threads);
  try {
    Networks n{Backbone(), Stage1(), Stage2(), Stage3()};
    // Stage 1's own copy of the extractor beside it (fit --tune-from-block tunes the copy).
    const auto attach_pretrained = [&](Networks& nets) {
      if (pretrained.empty() || !fs::exists(pretrained)) return;
      const nn::WeightFile w = nn::WeightFile::load(pretrained);
      nets.mnv2 = MobileNetV2(w), nets.pretrained_path = pretrained;
      nets.stage1m->own_extractor(std::make_shared<MobileNetV2Impl>(w));
    };
    attach_pretrained(n);
    if (c_held->parsed()) {
      write_held_out_objects(data, held_out);
      return 0;
    }
    if (c_demo->parsed()) {
      std::mt19937_64 rng(demo_seed);
      Mesh m;
      // A tabletop-sized compound (several parts: no symmetry that would make the demo's
      // ADD ambiguous, as a lone ellipsoid or box would).
      const BackgroundSource textures(list_images("/usr/share/backgrounds"));
      do m = procedural_mesh(rng, textures);
      while (m.diameter < 120 || m.positions.size() < 900);
      fs::create_directories(fs::path(demo_out).parent_path());
      write_obj(demo_out, m);
      std::printf("wrote %s: %zu vertices, diameter %.1f mm\n", demo_out.c_str(), m.positions.size(), m.diameter);
      return 0;
    }
    if (c_s1m->parsed()) {
      if (!n.mnv2) throw std::runtime_error("export-stage1m: the pretrained extractor '" + pretrained + "' is absent");
      if (!fs::exists(run + "/ckpt_stage1m.pt")) throw std::runtime_error("export-stage1m: " + run + " has no ckpt_stage1m.pt");
      load_checkpoints(n, run);
      merge_stage1m(n, s1m_into);
      write_stage1m_parity(n, s1m_parity);
      return 0;
    }
    if (c_s2m->parsed()) {
      if (!n.mnv2) throw std::runtime_error("export-stage2m: the pretrained extractor '" + pretrained + "' is absent");
      if (!fs::exists(run + "/ckpt_stage2m.pt")) throw std::runtime_error("export-stage2m: " + run + " has no ckpt_stage2m.pt");
      load_checkpoints(n, run);
      merge_cell_head(n, s2m_into, s2m_parity);
      return 0;
    }
    if (c_mparity->parsed()) {
      if (!fs::path(mnv2_out).parent_path().empty()) fs::create_directories(fs::path(mnv2_out).parent_path());
      write_mobilenet_parity(mnv2_weights, mnv2_out);
      return 0;
    }
    if (c_parity->parsed()) {
      if (random_init) {
        torch::manual_seed(3);
        n = Networks{Backbone(), Stage1(), Stage2(), Stage3()};
        attach_pretrained(n);
        for (torch::nn::Module* m : std::initializer_list<torch::nn::Module*>{n.backbone.get(), n.stage1.get(), n.stage1m.get(),
                                                                              n.stage2.get(), n.stage3.get()})
          randomize_batch_norms(*m);
        torch::NoGradGuard ng;  // a head whose every layer acts (a trained one's last layers start at zero)
        for (auto& p : n.cell_head->parameters()) p.normal_(0.0, 0.3);
        // Stage 1's extractor copy as if its upper blocks were tuned (blocks 10-12 perturbed
        // by a few per cent), so the pair also checks the engine's tuned-block merge.
        if (n.stage1m->extractor)
          for (auto& p : n.stage1m->extractor->named_parameters())
            if (MobileNetV2Impl::block_of(p.key()) >= 10) p.value().mul_(1.0 + 0.05 * torch::randn_like(p.value()));
      } else {
        load_checkpoints(n, run);
      }
      for (const auto& f : {out, parity_out})
        if (!fs::path(f).parent_path().empty()) fs::create_directories(fs::path(f).parent_path());
      export_weights(n, out, /*stage1m=*/bool(n.mnv2));
      write_parity(n, parity_out);
      if (!cells_parity.empty()) merge_cell_head(n, out, cells_parity);
      return 0;
    }
    if (c_export->parsed()) {
      load_checkpoints(n, run);
      fs::create_directories(fs::path(out).parent_path().empty() ? "." : fs::path(out).parent_path());
      export_weights(n, out, fs::exists(run + "/ckpt_stage1m.pt"));
      return 0;
    }
    Datasets d = prepare(run, data);
    if (c_data->parsed()) {
      write_preview(run, d);
      return 0;
    }
    load_checkpoints(n, run);
    if (c_eval->parsed()) {
      for (const char* st : {"backbone", "stage1", "stage1m", "stage2", "stage2m", "stage3"})
        if (fs::exists(run + "/ckpt_" + st + ".pt")) std::printf("%s: %s\n", st, evaluate(n, d, st).c_str());
      return 0;
    }
    fo.run_dir = run;
    fit(n, d, fo);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "osop-train: %s\n", e.what());
    return 1;
  }
}
