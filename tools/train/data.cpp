#include "train/data.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <random>
#include <sstream>
#include <stdexcept>

#include "io/progress.hpp"
#include "nets/arch.hpp"
#include "pipeline/image_ops.hpp"
#include "pipeline/object_model.hpp"
#include "render/procedural_mesh.hpp"

namespace osop::train {

namespace fs = std::filesystem;
namespace F = torch::nn::functional;
namespace {

constexpr int T = nets::kTemplateSize;

// The stage-1 descriptor grid, framed by each template's bounding box as the bank's are
// (pipeline::stage1_grid_options; the engine's ObjectOptions::stage1_grid_box; the
// from-scratch stage 1 was trained on the sphere-framed grid, before the bank's framing).
TemplateViewOptions template_options() { return pipeline::stage1_grid_options(TemplateViewOptions::Framing::BoundingBox); }

// A pose that puts the mesh behind the camera: clipped away entirely (an absent instance).
Pose hidden_pose() { return {Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0, -1e5)}; }

Light random_light(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0, 1);
  Light l;
  // Draws written out last to first, the order that made every seed's data so far
  // (argument order is unspecified: GCC takes the last first, clang the first).
  const double lz = -0.3 - u(rng), ly = 2 * u(rng) - 1, lx = 2 * u(rng) - 1;
  l.direction = Eigen::Vector3d(lx, ly, lz).normalized();
  l.ambient = 0.2 + 0.3 * u(rng), l.diffuse = 0.4 + 0.5 * u(rng), l.specular = 0.3 * u(rng);
  return l;
}

// Copies view v of a render into sample s of u8 rgb (over `bg`), a visible mask of
// instance `inst` and, if wanted, its f16 model coordinates.
void store_view(const RenderOutput& out, int v, uint32_t inst, const Image8* bg, torch::Tensor& rgb, torch::Tensor& mask,
                torch::Tensor* xyz, int64_t s) {
  const int W = out.width, H = out.height;
  auto r = rgb.accessor<uint8_t, 4>();
  auto m = mask.accessor<uint8_t, 4>();
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const size_t i = out.index(v, x, y);
      const bool obj = out.instance[i] != 0;
      for (int c = 0; c < 3; ++c) r[s][c][y][x] = obj ? out.rgba[i * 4 + c] : bg ? bg->pixels[(size_t(y) * W + x) * 3 + c] : 0;
      m[s][0][y][x] = out.instance[i] == inst ? 1 : 0;
    }
  if (xyz) {
    auto X = xyz->accessor<at::Half, 4>();
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const size_t i = out.index(v, x, y);
        for (int c = 0; c < 3; ++c) X[s][c][y][x] = out.instance[i] == inst ? out.xyz[i * 4 + c] : 0.0f;
      }
  }
}

void put_rotation(torch::Tensor& R, int64_t s, const Eigen::Matrix3d& m) {
  auto a = R.accessor<float, 3>();
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) a[s][i][j] = float(m(i, j));
}

}  // namespace

ObjectSet::ObjectSet(vk::Context& ctx, vk::Scheduler& sched, const ObjectSetOptions& o, const BackgroundSource& textures)
    : raster_(ctx, sched) {
  std::vector<fs::path> files;
  for (const auto& dir : o.mesh_dirs) {
    if (!fs::is_directory(dir)) throw std::runtime_error("training objects: folder '" + dir + "' does not exist");
    for (const auto& f : list_meshes(dir)) files.push_back(f);
  }
  std::sort(files.begin(), files.end());
  for (const auto& f : files) {
    const std::string s = fs::weakly_canonical(f).string();
    if (s.find("/lmo/") != std::string::npos || s.find("lm_models") != std::string::npos)
      throw std::runtime_error("training objects: '" + s + "' is an LM-O model; those are the unseen test objects, never trained on");
  }
  MeshOptions mo;
  mo.unit = o.unit;
  const TemplateViewOptions to = template_options();
  for (const auto& f : files) {
    TrainObject t{f.parent_path().filename().string() + "/" + f.filename().string(), load_mesh(f.string(), mo), 0, {}};
    objects_.push_back(std::move(t));
  }
  std::mt19937_64 rng(o.seed);
  for (int i = 0; i < o.procedural; ++i) {
    TrainObject t{"procedural/" + std::to_string(i), procedural_mesh(rng, textures), 0, {}};
    objects_.push_back(std::move(t));
  }
  if (objects_.size() < 4) throw std::runtime_error("training objects: need at least 4 (distractors are other objects)");
  for (auto& t : objects_) {
    t.raster = raster_.add_mesh(t.mesh);
    t.frame = template_frame(t.mesh, to);
  }
}

PairOptions box_pair_options() {
  PairOptions o;
  o.framing = PairOptions::Framing::Box;
  o.max_offset_deg = 12;
  o.side_jitter = 0.15, o.side_bias = 0.05, o.centre_jitter = 0.08;
  o.min_px = 20, o.max_px = 250;
  return o;
}

namespace {
// The bank's crop camera for a view of `obj` (render/view_sampling's bounding_box_crop of
// the projected vertices), its box scaled by `side_scale`.
Intrinsics box_camera(const TrainObject& obj, const Pose& pose, double side_scale, int size = T) {
  std::vector<Eigen::Vector2d> pts;
  pts.reserve(obj.mesh.positions.size());
  for (const auto& x : obj.mesh.positions) pts.push_back(obj.frame.camera.project(pose.apply(x.cast<double>())));
  return bounding_box_crop(obj.frame.camera, pts, 0.8 / side_scale, size);
}

// View v of an S x S render over `bg`, resampled to the T x T crop the way the estimator
// samples its crops from an image (pipeline::sample_crop: nearest sub-samples, area-averaged
// when shrinking; the mask bilinear, > 0.5): sample s of rgb and mask.
void store_resampled(const RenderOutput& out, int v, uint32_t inst, const Image8& bg, torch::Tensor& rgb, torch::Tensor& mask, int64_t s) {
  const int S = out.width;
  Image8 img{S, S, 3, std::vector<uint8_t>(size_t(S) * S * 3)};
  std::vector<float> m(size_t(S) * S);
  for (int y = 0; y < S; ++y)
    for (int x = 0; x < S; ++x) {
      const size_t i = out.index(v, x, y), p = size_t(y) * S + x;
      const bool obj = out.instance[i] != 0;
      for (int c = 0; c < 3; ++c) img.pixels[p * 3 + c] = obj ? out.rgba[i * 4 + c] : bg.pixels[p * 3 + c];
      m[p] = out.instance[i] == inst ? 1.0f : 0.0f;
    }
  pipeline::Crop c;
  c.scale = double(T) / S, c.size = T;
  const Image8 crop = pipeline::sample_crop(img, c);
  const std::vector<float> cm = pipeline::sample_crop(m, S, S, c);
  auto r = rgb.accessor<uint8_t, 4>();
  auto mk = mask.accessor<uint8_t, 4>();
  for (int y = 0; y < T; ++y)
    for (int x = 0; x < T; ++x) {
      for (int k = 0; k < 3; ++k) r[s][k][y][x] = crop.pixels[(size_t(y) * T + x) * 3 + k];
      mk[s][0][y][x] = cm[size_t(y) * T + x] > 0.5f ? 1 : 0;
    }
}
}  // namespace

PairSet render_pairs(ObjectSet& objects, const BackgroundSource& bg, int count, uint64_t seed, const std::vector<int>& targets,
                     const PairOptions& po) {
  const bool box = po.framing == PairOptions::Framing::Box;
  if (box && !(std::exp(po.side_bias - po.side_jitter) > 0.8))
    throw std::invalid_argument("pair framing: the narrowest crop must still hold the box (exp(bias - jitter) > 0.8)");
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  PairSet p;
  const auto u8 = torch::TensorOptions().dtype(torch::kUInt8);
  p.rgb1 = torch::zeros({count, 3, T, T}, u8), p.mask1 = torch::zeros({count, 1, T, T}, u8);
  p.rgb2 = torch::zeros({count, 3, T, T}, u8), p.mask2 = torch::zeros({count, 1, T, T}, u8);
  p.xyz1 = torch::zeros({count, 3, T, T}, torch::kHalf), p.xyz2 = torch::zeros({count, 3, T, T}, torch::kHalf);
  p.obj = torch::zeros({count}, torch::kInt64);
  p.R1 = torch::zeros({count, 3, 3}), p.R2 = torch::zeros({count, 3, 3});
  const int batch = 32, n_obj = int(objects.size());
  std::mt19937_64 scale_rng(seed ^ 0x5ca1e);  // the crops' pixel sizes (Box), apart from the other draws
  Progress progress("rendering pairs", size_t(count));
  for (int s0 = 0; s0 < count; s0 += batch) {
    progress.update(size_t(s0));
    const int B = std::min(batch, count - s0);
    const int o = targets[size_t(u(rng) * targets.size()) % targets.size()];
    const TrainObject& obj = objects.objects()[o];
    int occ[2];
    for (int& k : occ) do k = int(u(rng) * n_obj) % n_obj; while (k == o);
    RenderBatch crop, templ;
    crop.width = crop.height = templ.width = templ.height = T;
    // Box: the crop rendered at the pixel size an image would show the object at (its box
    // side log-uniform in [min_px, max_px]), then resampled to T as the estimator samples.
    int S = T;
    if (box && po.max_px > 0) {
      const double d = po.min_px * std::exp(std::log(po.max_px / po.min_px) * std::uniform_real_distribution<double>(0, 1)(scale_rng));
      S = std::clamp(int(std::lround(d / 0.8)), 16, 512);
      crop.width = crop.height = S;
    }
    crop.light = random_light(rng);
    crop.instances = {{obj.raster, {}}, {objects.objects()[occ[0]].raster, {}}, {objects.objects()[occ[1]].raster, {}}};
    templ.instances = {{obj.raster, {}}};
    std::vector<Eigen::Matrix3d> R1(B), R2(B);
    for (int b = 0; b < B; ++b) {
      R1[b] = random_rotation(rng);
      Intrinsics K = obj.frame.camera;
      if (box) {
        const double side = std::exp(po.side_bias + po.side_jitter * (2 * u(rng) - 1));
        K = box_camera(obj, obj.frame.pose(R1[b]), side, S);
        K.cx += (2 * u(rng) - 1) * po.centre_jitter * S, K.cy += (2 * u(rng) - 1) * po.centre_jitter * S;
      } else {
        const double s = 0.75 + 0.55 * u(rng);
        K.fx *= s, K.fy *= s;
        K.cx += (2 * u(rng) - 1) * 0.12 * T, K.cy += (2 * u(rng) - 1) * 0.12 * T;
      }
      crop.cameras.push_back(K);
      crop.instances[0].poses.push_back(obj.frame.pose(R1[b]));
      for (int j = 0; j < 2; ++j) {  // occluders in front, beside the object's centre
        if (u(rng) < 0.7) {
          crop.instances[1 + j].poses.push_back(hidden_pose());
          continue;
        }
        const double z = obj.frame.distance * (0.75 + 0.17 * u(rng)), ang = 2 * M_PI * u(rng), rad = (0.35 + 0.3 * u(rng)) * S;
        const double px = K.cx + rad * std::cos(ang), py = K.cy + rad * std::sin(ang);
        const auto& om = objects.objects()[occ[j]].mesh;
        const Eigen::Vector3d oc = ((om.bbox_min + om.bbox_max) * 0.5f).cast<double>();
        Pose q;
        q.R = random_rotation(rng);
        q.t = K.unproject(px, py, z) - q.R * oc;
        crop.instances[1 + j].poses.push_back(q);
      }
      // The template: 0-25 degrees away about a random axis, rendered as the bank does.
      const double az = u(rng) - 0.5, ay = u(rng) - 0.5, ax = u(rng) - 0.5;  // last to first (random_light)
      const Eigen::Vector3d axis(ax, ay, az);
      R2[b] = Eigen::AngleAxisd(po.max_offset_deg * M_PI / 180 * u(rng), axis.normalized()).toRotationMatrix() * R1[b];
      templ.cameras.push_back(box ? box_camera(obj, obj.frame.pose(R2[b]), 1.0) : obj.frame.camera);
      templ.instances[0].poses.push_back(obj.frame.pose(R2[b]));
    }
    const RenderOutput a = objects.raster().render(crop), t = objects.raster().render(templ);
    for (int b = 0; b < B; ++b) {
      const int64_t s = s0 + b;
      const Image8 back = bg.draw(S, S, rng, 0.3);
      if (S == T) store_view(a, b, 1, &back, p.rgb1, p.mask1, &p.xyz1, s);
      else store_resampled(a, b, 1, back, p.rgb1, p.mask1, s);  // (no crop coordinates: stage2m needs none)
      store_view(t, b, 1, nullptr, p.rgb2, p.mask2, &p.xyz2, s);
      p.obj[s] = o;
      put_rotation(p.R1, s, R1[b]);
      put_rotation(p.R2, s, R2[b]);
    }
  }
  return p;
}

SceneSet render_scenes(ObjectSet& objects, const BackgroundSource& bg, int count, const SceneOptions& so, uint64_t seed,
                       const std::vector<int>& targets) {
  const int S = so.size;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  SceneSet sc;
  sc.rgb = torch::zeros({count, 3, S, S}, torch::kUInt8), sc.mask = torch::zeros({count, 1, S, S}, torch::kUInt8);
  sc.obj = torch::zeros({count}, torch::kInt64);
  const int batch = 16, n_obj = int(objects.size()), distractors = std::min(so.distractors, n_obj - 1);
  const double f = 1.2 * S, c = (S - 1) / 2.0;
  Progress progress("rendering scenes", size_t(count));
  for (int s0 = 0; s0 < count; s0 += batch) {
    progress.update(size_t(s0));
    const int B = std::min(batch, count - s0);
    std::vector<int> ids{targets[size_t(u(rng) * targets.size()) % targets.size()]};
    while (int(ids.size()) < 1 + distractors) {
      const int k = int(u(rng) * n_obj) % n_obj;
      if (std::find(ids.begin(), ids.end(), k) == ids.end()) ids.push_back(k);
    }
    RenderBatch rb;
    rb.width = rb.height = S;
    rb.light = random_light(rng);
    for (int id : ids) rb.instances.push_back({objects.objects()[id].raster, {}});
    for (int b = 0; b < B; ++b) {
      rb.cameras.push_back({f, f, c, c});
      // The target's image position and depth (a cutting occluder is placed from them).
      double target_px = 0, target_py = 0, target_z = 0, target_d_px = 0;
      const bool cut = so.cut_occluder > 0 && u(rng) < so.cut_occluder;
      for (size_t j = 0; j < ids.size(); ++j) {
        const bool present = j == 0 ? u(rng) >= so.target_absent : (j == 1 && cut) || u(rng) < so.distractor_present;
        if (!present) {
          rb.instances[j].poses.push_back(hidden_pose());
          continue;
        }
        const Mesh& m = objects.objects()[ids[j]].mesh;
        const double r = u(rng);
        const double d_px = so.log_uniform ? so.min_px * std::pow(so.max_px / so.min_px, r)
                            : j == 0       ? so.min_px + (so.max_px - so.min_px) * r
                                           : (20 + 70 * r) * so.max_px / 80;  // distractors: 20-90 px at the defaults
        double z = f * m.diameter / d_px;
        double px = S * (0.15 + 0.7 * u(rng)), py = S * (0.15 + 0.7 * u(rng));
        if (j == 0) target_px = px, target_py = py, target_z = z, target_d_px = d_px;
        if (j == 1 && cut && target_z > 0) {
          // In front of the target, its centre 0.3-0.8 of the target's radius away: it
          // hides part of the target, as objects in a bin do.
          const double ang = 2 * M_PI * u(rng), off = (0.3 + 0.5 * u(rng)) * target_d_px / 2;
          px = target_px + off * std::cos(ang), py = target_py + off * std::sin(ang);
          z = std::min(z, target_z * (0.55 + 0.3 * u(rng)));
        } else if (so.touching > 0 && j > 0 && target_z > 0 && u(rng) < so.touching) {  // no draw at 0: the shipped data stays reproducible
          // Against the target, at about its depth: the two outlines meet or overlap a little,
          // as objects standing side by side on a table do.
          z = target_z * (0.85 + 0.3 * u(rng));
          const double ang = 2 * M_PI * u(rng), off = (0.6 + 0.4 * u(rng)) * (target_d_px + f * m.diameter / z) / 2;
          px = target_px + off * std::cos(ang), py = target_py + off * std::sin(ang);
        }
        const Eigen::Vector3d oc = ((m.bbox_min + m.bbox_max) * 0.5f).cast<double>();
        Pose q;
        q.R = random_rotation(rng);
        q.t = Eigen::Vector3d((px - c) * z / f, (py - c) * z / f, z) - q.R * oc;
        rb.instances[j].poses.push_back(q);
      }
    }
    const RenderOutput out = objects.raster().render(rb);
    for (int b = 0; b < B; ++b) {
      const Image8 back = bg.draw(S, S, rng, 0.3);
      store_view(out, b, 1, &back, sc.rgb, sc.mask, nullptr, s0 + b);
      sc.obj[s0 + b] = ids[0];
    }
  }
  return sc;
}

std::string describe(const SceneOptions& so) {
  std::ostringstream d;
  d << "size=" << so.size << " px=" << so.min_px << "," << so.max_px << (so.log_uniform ? " log" : " uniform") << " cut=" << so.cut_occluder
    << " distractors=" << so.distractors << " present=" << so.distractor_present << " absent=" << so.target_absent
    << " touching=" << so.touching;
  return d.str();
}

double empty_mask_share(const SceneSet& s) {
  if (s.size() == 0) return 0.0;
  const torch::Tensor any = s.mask.reshape({s.mask.size(0), -1}).amax(1);
  return (any == 0).sum().item<double>() / double(s.size());
}

TemplateSet render_descriptor_templates(ObjectSet& objects) {
  const int n = nets::kStage1Templates, O = int(objects.size());
  TemplateSet ts;
  ts.rgb = torch::zeros({O, n, 3, T, T}, torch::kUInt8), ts.mask = torch::zeros({O, n, 1, T, T}, torch::kUInt8);
  for (int o = 0; o < O; ++o) {
    const TrainObject& obj = objects.objects()[o];
    RenderBatch rb;
    rb.width = rb.height = T;
    rb.instances = {{obj.raster, {}}};
    for (const auto& v : template_views(obj.mesh, template_options())) {
      rb.cameras.push_back(v.camera);
      rb.instances[0].poses.push_back(v.pose);
    }
    const RenderOutput out = objects.raster().render(rb);
    torch::Tensor rgb = ts.rgb[o], mask = ts.mask[o];
    for (int v = 0; v < n; ++v) store_view(out, v, 1, nullptr, rgb, mask, nullptr, v);
  }
  return ts;
}

void save_bundle(const std::string& path, const std::vector<std::pair<std::string, torch::Tensor>>& tensors) {
  std::vector<torch::Tensor> values;
  for (const auto& [name, t] : tensors) values.push_back(t);
  const std::string tmp = path + ".tmp";
  torch::save(values, tmp);
  fs::rename(tmp, path);
}

std::vector<torch::Tensor> load_bundle(const std::string& path, const std::vector<std::string>& names) {
  std::vector<torch::Tensor> values;
  try {
    torch::load(values, path);
  } catch (const std::exception& e) {
    throw std::runtime_error("data bundle '" + path + "' is unreadable (" + std::string(e.what()).substr(0, 200) + "); delete it to re-render");
  }
  if (values.size() != names.size())
    throw std::runtime_error("data bundle '" + path + "' holds " + std::to_string(values.size()) + " tensors, expected " +
                             std::to_string(names.size()) + "; delete it to re-render");
  return values;
}

// Brightness, contrast, per-channel gain, sensor noise and (blur) a random Gaussian
// defocus in a third of the images; u8 B x 3 x H x W -> floats in [0, 1].
torch::Tensor photometric(const torch::Tensor& rgb_u8, std::mt19937_64& rng, bool blur) {
  const auto B = rgb_u8.size(0);
  torch::Tensor x = rgb_u8.to(torch::kFloat32) / 255.0;
  if (blur && std::uniform_real_distribution<double>(0, 1)(rng) < 0.33) {
    const double sigma = std::uniform_real_distribution<double>(0.4, 1.2)(rng);
    const torch::Tensor r = torch::arange(-2, 3).to(torch::kFloat32);
    torch::Tensor g = torch::exp(-(r * r) / (2 * sigma * sigma));
    g = g / g.sum();
    const torch::Tensor k = (g.reshape({5, 1}) * g.reshape({1, 5})).reshape({1, 1, 5, 5}).repeat({3, 1, 1, 1});
    x = F::conv2d(F::pad(x, F::PadFuncOptions({2, 2, 2, 2}).mode(torch::kReplicate)), k, F::Conv2dFuncOptions().groups(3));
  }
  const torch::Tensor bright = torch::empty({B, 1, 1, 1}).uniform_(0.7, 1.3);
  const torch::Tensor gain = torch::empty({B, 3, 1, 1}).uniform_(0.85, 1.15);
  const torch::Tensor contrast = torch::empty({B, 1, 1, 1}).uniform_(0.7, 1.3);
  const torch::Tensor mean = x.mean({1, 2, 3}, true);
  x = (x - mean) * contrast + mean;
  x = x * bright * gain;
  x = x + torch::randn_like(x) * torch::empty({B, 1, 1, 1}).uniform_(0.0, 0.04);
  return x.clamp(0, 1);
}

}  // namespace osop::train
