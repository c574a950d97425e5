#include "render/synth.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <regex>

#include "io/bop.hpp"
#include "io/image.hpp"
#include "io/text_file.hpp"
#include "render/backgrounds.hpp"
#include "render/rasterizer.hpp"
#include "io/stopwatch.hpp"

namespace osop {
namespace {

namespace fs = std::filesystem;
using bop::id6;
using json = nlohmann::json;

struct Model {
  int obj_id;
  int mesh;
  Mesh data;
};

void write_json(const fs::path& p, const json& j) { write_text_atomic(p.string(), j.dump(1)); }

json bbox_json(int x0, int y0, int x1, int y1) {
  if (x1 < x0) return json::array({-1, -1, -1, -1});
  return json::array({x0, y0, x1 - x0, y1 - y0});
}

}  // namespace

void apply_camera_effects(Image8& img, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0, 1);
  const int W = img.width, H = img.height, C = img.channels;
  double gain[3];
  for (double& g : gain) g = 0.75 + 0.5 * u(rng);
  const double sigma_blur = 0.3 + 0.9 * u(rng), sigma_noise = 2 + 4 * u(rng);
  const int r = int(std::ceil(3 * sigma_blur));
  std::vector<double> k(size_t(2 * r + 1));
  double ks = 0;
  for (int i = -r; i <= r; ++i) ks += k[size_t(i + r)] = std::exp(-0.5 * i * i / (sigma_blur * sigma_blur));
  for (double& x : k) x /= ks;
  std::vector<double> a(img.pixels.size()), b(img.pixels.size());
  for (size_t i = 0; i < a.size(); ++i) a[i] = img.pixels[i] * gain[std::min<size_t>(i % size_t(C), 2)];
  // Separable blur, edges clamped.
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x)
      for (int c = 0; c < C; ++c) {
        double s = 0;
        for (int i = -r; i <= r; ++i) s += k[size_t(i + r)] * a[(size_t(y) * W + std::clamp(x + i, 0, W - 1)) * C + c];
        b[(size_t(y) * W + x) * C + c] = s;
      }
  std::normal_distribution<double> n(0, sigma_noise);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x)
      for (int c = 0; c < C; ++c) {
        double s = 0;
        for (int i = -r; i <= r; ++i) s += k[size_t(i + r)] * b[(size_t(std::clamp(y + i, 0, H - 1)) * W + x) * C + c];
        img.pixels[(size_t(y) * W + x) * C + c] = uint8_t(std::clamp(std::lround(s + n(rng)), 0l, 255l));
      }
}

SynthStats synthesize(vk::Context& ctx, vk::Scheduler& sched, const SynthOptions& o) {
  const Stopwatch t0;
  if (o.width < 16 || o.height < 16 || o.images < 1 || o.scenes < 1 || o.objects < 1 || o.objects > 255)
    throw std::invalid_argument("synth: need width, height >= 16, scenes, images >= 1 and 1..255 objects per image");
  if (o.object_px_max > 0 && !(o.object_px_min >= 4 && o.object_px_min <= o.object_px_max))
    throw std::invalid_argument("synth: object sizes need 4 <= min <= max pixels");
  if (!fs::is_directory(o.models_dir)) throw std::runtime_error("synth: model folder '" + o.models_dir + "' does not exist");
  std::vector<fs::path> files;
  for (const auto& f : list_meshes(o.models_dir)) files.push_back(f);
  if (files.empty()) throw std::runtime_error("synth: no .ply/.obj/.gltf/.glb models in '" + o.models_dir + "'");
  // Photos are read once (downscaled); without a folder the backgrounds are procedural.
  const BackgroundSource backgrounds(o.backgrounds_dir.empty() ? std::vector<std::string>{} : list_images(o.backgrounds_dir));
  Rasterizer raster(ctx, sched);
  std::vector<Model> models;
  const std::regex bop_name("obj_0*([0-9]+)");
  MeshOptions mo;
  mo.unit = o.unit_to_mm == 1000 ? LengthUnit::Metre : o.unit_to_mm == 10 ? LengthUnit::Centimetre : LengthUnit::Millimetre;
  json models_info = json::object();
  for (size_t i = 0; i < files.size(); ++i) {
    std::smatch m;
    const std::string stem = files[i].stem().string();
    const int id = std::regex_match(stem, m, bop_name) ? std::stoi(m[1]) : int(i) + 1;
    for (const auto& other : models)
      if (other.obj_id == id) throw std::runtime_error("synth: two models have object id " + std::to_string(id));
    Model md{id, 0, load_mesh(files[i].string(), mo)};
    md.mesh = raster.add_mesh(md.data);
    const Eigen::Vector3f size = md.data.bbox_size();
    models_info[std::to_string(id)] = {{"diameter", md.data.diameter}, {"min_x", md.data.bbox_min.x()},
                                       {"min_y", md.data.bbox_min.y()}, {"min_z", md.data.bbox_min.z()},
                                       {"size_x", size.x()}, {"size_y", size.y()}, {"size_z", size.z()},
                                       {"source", fs::absolute(files[i]).string()}};
    models.push_back(std::move(md));
  }
  // The depth maps hold 0.1 mm steps in 16 bits (6.5 m): the largest object at the smallest
  // size and the longest focal length (1.3 x the width) must lie nearer. Checked before
  // anything is written.
  if (o.object_px_max > 0)
    for (const auto& md : models)
      if (const double z = 1.3 * o.width * md.data.diameter / o.object_px_min; z > 6000)
        throw std::invalid_argument("synth: an object of " + std::to_string(int(md.data.diameter)) + " mm spans " +
                                    std::to_string(int(o.object_px_min)) + " px only " + std::to_string(int(z)) +
                                    " mm away, beyond the depth maps' 6.5 m: raise --object-px's minimum");
  // A self-contained BOP dataset: the models as BOP PLYs (mm) with their models_info.json.
  const fs::path root(o.out_dir);
  fs::create_directories(root / "models");
  for (const auto& md : models) {
    const fs::path dst = root / "models" / ("obj_" + id6(md.obj_id) + ".ply");
    if (fs::exists(dst) && fs::equivalent(dst, md.data.source)) continue;  // the input itself
    write_ply(dst.string(), md.data);
  }
  write_json(root / "models" / "models_info.json", models_info);

  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> u(0, 1);
  const int W = o.width, H = o.height;
  SynthStats stats;
  json camera_json;
  json targets = json::array();  // test_targets_bop19.json: visible instances per object
  for (int sc = 0; sc < o.scenes; ++sc) {
    const fs::path dir = root / o.split / id6(sc);
    for (const char* sub : {"rgb", "depth", "mask", "mask_visib"}) fs::create_directories(dir / sub);
    json scene_gt = json::object(), scene_camera = json::object(), scene_info = json::object();
    for (int im = 0; im < o.images; ++im) {
      // Objects on the table (world z up), the camera above it looking at its centre.
      const double table = 120 + 150 * u(rng);
      std::vector<std::pair<const Model*, Pose>> placed;
      for (int k = 0; k < o.objects; ++k) {
        const Model& md = models[size_t(u(rng) * models.size()) % models.size()];
        Pose w;
        w.R = random_rotation(rng);
        double zmin = 1e30;
        for (const auto& p : md.data.positions) zmin = std::min(zmin, (w.R * p.cast<double>()).z());
        const double lift = u(rng) < 0.7 ? 0.0 : 100 * u(rng);  // resting, or floating above
        // Draws written out last to first, the order that made every seed's scenes so far
        // (argument order is unspecified: GCC takes the last first, clang the first).
        const double ty = (2 * u(rng) - 1) * table, tx = (2 * u(rng) - 1) * table;
        w.t = Eigen::Vector3d(tx, ty, -zmin + lift);
        placed.push_back({&md, w});
      }
      const double elev = (20 + 60 * u(rng)) * M_PI / 180, azim = 2 * M_PI * u(rng), dist = 600 + 700 * u(rng);
      const Eigen::Vector3d cam(dist * std::cos(elev) * std::cos(azim), dist * std::cos(elev) * std::sin(azim), dist * std::sin(elev));
      const double look_y = 30 * (2 * u(rng) - 1), look_x = 30 * (2 * u(rng) - 1);  // last to first, as above
      const Eigen::Vector3d zc = (Eigen::Vector3d(look_x, look_y, 0) - cam).normalized();
      const Eigen::Vector3d xc = zc.cross(Eigen::Vector3d(0, 0, 1)).normalized(), yc = zc.cross(xc);
      Eigen::Matrix3d Rcw;
      Rcw.row(0) = xc.transpose(), Rcw.row(1) = yc.transpose(), Rcw.row(2) = zc.transpose();
      const Eigen::Vector3d tcw = -Rcw * cam;
      const double f = (0.9 + 0.4 * u(rng)) * W;
      const Intrinsics K{f, f * (0.98 + 0.04 * u(rng)), W / 2.0 + 10 * (2 * u(rng) - 1), H / 2.0 + 10 * (2 * u(rng) - 1)};
      RenderBatch b;
      b.width = W, b.height = H;
      b.cameras = {K};
      const double lz = -0.3 - u(rng), ly = 2 * u(rng) - 1, lx = 2 * u(rng) - 1;  // last to first, as above
      b.light.direction = Eigen::Vector3d(lx, ly, lz).normalized();
      b.light.ambient = 0.2 + 0.3 * u(rng), b.light.diffuse = 0.4 + 0.5 * u(rng), b.light.specular = 0.3 * u(rng);
      std::vector<Pose> cam_poses;
      std::mt19937_64 sizes(o.seed * 0xD1B54A32D192ED03ull + uint64_t(sc) * 100003 + uint64_t(im));  // its own draws
      for (const auto& [md, w] : placed) {
        Pose p;
        p.R = Rcw * w.R;
        p.t = Rcw * w.t + tcw;
        if (o.object_px_max > 0) {  // along the ray through its centre, to the depth of the drawn size
          const double px = o.object_px_min * std::pow(o.object_px_max / o.object_px_min, u(sizes));
          const Eigen::Vector3d c = p.apply(((md->data.bbox_min + md->data.bbox_max) * 0.5f).cast<double>());
          if (c.z() > 0) p.t += (K.fx * md->data.diameter / px / c.z() - 1) * c;
        }
        cam_poses.push_back(p);
        b.instances.push_back({md->mesh, {p}});
      }
      const RenderOutput out = raster.render(b);
      Image8 rgb = backgrounds.draw(W, H, rng);
      std::vector<uint16_t> depth(size_t(W) * H, 0);
      for (size_t i = 0; i < depth.size(); ++i) {
        if (!out.instance[i]) continue;
        for (int c = 0; c < 3; ++c) rgb.pixels[i * 3 + c] = out.rgba[i * 4 + c];
        depth[i] = uint16_t(std::clamp(std::lround(out.depth[i] / 0.1), 0l, 65535l));
      }
      if (o.camera_effects) {
        std::mt19937_64 fx(o.seed * 0x9E3779B97F4A7C15ull + uint64_t(sc) * 100003 + uint64_t(im));  // its own draws
        apply_camera_effects(rgb, fx);
      }
      const std::string name = id6(im);
      write_image8((dir / "rgb" / (name + ".png")).string(), rgb);
      write_image16((dir / "depth" / (name + ".png")).string(), W, H, depth);

      json gts = json::array(), infos = json::array();
      for (size_t k = 0; k < placed.size(); ++k) {
        const Pose& p = cam_poses[k];
        // The whole silhouette: this instance alone, on the window of the 3x canvas that
        // holds its projected vertices (bbox_obj covers the part outside the image).
        double u0 = 1e30, v0 = 1e30, u1 = -1e30, v1 = -1e30;
        bool in_front = true;
        for (const auto& x : placed[k].first->data.positions) {
          const Eigen::Vector3d c = p.apply(x.cast<double>());
          in_front = in_front && c.z() > b.near_mm;
          const Eigen::Vector2d q = K.project(c);
          u0 = std::min(u0, q.x()), u1 = std::max(u1, q.x()), v0 = std::min(v0, q.y()), v1 = std::max(v1, q.y());
        }
        int bx0 = 1 << 30, by0 = 1 << 30, bx1 = -1, by1 = -1, px_all = 0, px_visib = 0;
        int vx0 = 1 << 30, vy0 = 1 << 30, vx1 = -1, vy1 = -1;
        Image8 mask{W, H, 1, std::vector<uint8_t>(size_t(W) * H, 0)}, mask_visib = mask;
        const int wx0 = in_front ? std::max(-W, int(std::floor(u0)) - 2) : -W;
        const int wx1 = in_front ? std::min(2 * W - 1, int(std::ceil(u1)) + 2) : 2 * W - 1;
        const int wy0 = in_front ? std::max(-H, int(std::floor(v0)) - 2) : -H;
        const int wy1 = in_front ? std::min(2 * H - 1, int(std::ceil(v1)) + 2) : 2 * H - 1;
        if (wx1 >= wx0 && wy1 >= wy0) {
          RenderBatch alone = b;
          alone.width = wx1 - wx0 + 1, alone.height = wy1 - wy0 + 1;
          alone.cameras = {{K.fx, K.fy, K.cx - wx0, K.cy - wy0}};
          alone.instances = {b.instances[k]};
          const RenderOutput a = raster.render(alone);
          for (int y = 0; y < alone.height; ++y)
            for (int x = 0; x < alone.width; ++x) {
              if (!a.instance[a.index(0, x, y)]) continue;
              const int X = x + wx0, Y = y + wy0;
              bx0 = std::min(bx0, X), bx1 = std::max(bx1, X), by0 = std::min(by0, Y), by1 = std::max(by1, Y);
              if (X < 0 || Y < 0 || X >= W || Y >= H) continue;
              mask.pixels[size_t(Y) * W + X] = 255;
              ++px_all;
            }
        }
        for (int y = 0; y < H; ++y)
          for (int x = 0; x < W; ++x)
            if (out.instance[size_t(y) * W + x] == k + 1) {
              mask_visib.pixels[size_t(y) * W + x] = 255;
              ++px_visib;
              vx0 = std::min(vx0, x), vx1 = std::max(vx1, x), vy0 = std::min(vy0, y), vy1 = std::max(vy1, y);
            }
        write_image8((dir / "mask" / (name + "_" + id6(int(k)) + ".png")).string(), mask);
        write_image8((dir / "mask_visib" / (name + "_" + id6(int(k)) + ".png")).string(), mask_visib);
        json R = json::array(), t = json::array();
        for (int i = 0; i < 9; ++i) R.push_back(p.R(i / 3, i % 3));
        for (int i = 0; i < 3; ++i) t.push_back(p.t[i]);
        gts.push_back({{"cam_R_m2c", R}, {"cam_t_m2c", t}, {"obj_id", placed[k].first->obj_id}});
        infos.push_back({{"bbox_obj", bbox_json(bx0, by0, bx1, by1)}, {"bbox_visib", bbox_json(vx0, vy0, vx1, vy1)},
                         {"px_count_all", px_all}, {"px_count_valid", px_all}, {"px_count_visib", px_visib},
                         {"visib_fract", px_all > 0 ? double(px_visib) / px_all : 0.0}});
        ++stats.instances;
      }
      const std::string key = std::to_string(im);
      std::map<int, int> visible_per_obj;
      for (size_t k = 0; k < placed.size(); ++k)
        if (infos[k]["px_count_visib"].get<int>() > 0) ++visible_per_obj[placed[k].first->obj_id];
      for (const auto& [obj, n] : visible_per_obj)
        targets.push_back({{"scene_id", sc}, {"im_id", im}, {"obj_id", obj}, {"inst_count", n}});
      scene_gt[key] = gts;
      scene_info[key] = infos;
      scene_camera[key] = {{"cam_K", {K.fx, 0.0, K.cx, 0.0, K.fy, K.cy, 0.0, 0.0, 1.0}}, {"depth_scale", 0.1}};
      if (camera_json.is_null())
        camera_json = {{"fx", K.fx}, {"fy", K.fy}, {"cx", K.cx}, {"cy", K.cy}, {"width", W}, {"height", H}, {"depth_scale", 0.1}};
      ++stats.images;
      if (o.progress) o.progress(size_t(stats.images), size_t(o.scenes) * size_t(o.images));
    }
    write_json(dir / "scene_gt.json", scene_gt);
    write_json(dir / "scene_camera.json", scene_camera);
    write_json(dir / "scene_gt_info.json", scene_info);
  }
  write_json(root / "camera.json", camera_json);
  write_json(root / "test_targets_bop19.json", targets);
  stats.seconds = t0.seconds();
  return stats;
}

ObjectScene render_object_scene(Rasterizer& raster, int mesh, const Intrinsics& K, const Pose& pose, int width, int height,
                                std::mt19937_64& rng) {
  RenderBatch rb;
  rb.width = width, rb.height = height;
  rb.cameras = {K};
  rb.instances = {{mesh, {pose}}};
  const RenderOutput out = raster.render(rb);
  ObjectScene s{BackgroundSource().draw(width, height, rng), std::vector<float>(size_t(width) * height, 0.0f)};
  for (size_t i = 0; i < s.depth.size(); ++i)
    if (out.instance[i]) {
      for (int k = 0; k < 3; ++k) s.rgb.pixels[i * 3 + k] = out.rgba[i * 4 + k];
      s.depth[i] = out.depth[i];
    }
  return s;
}

}  // namespace osop
