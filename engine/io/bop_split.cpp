#include "io/bop_split.hpp"

#include <cmath>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

#include "io/progress.hpp"
#include "io/text_file.hpp"
#include "io/stopwatch.hpp"

namespace osop::bop {

namespace fs = std::filesystem;
using json = nlohmann::json;

std::string models_dir(const std::string& dataset) {
  const fs::path root(dataset);
  return (fs::exists(root / "models") ? root / "models" : root / "models_eval").string();
}

std::string model_path(const std::string& dataset, int obj_id) {
  return (fs::path(models_dir(dataset)) / ("obj_" + id6(obj_id) + ".ply")).string();
}

std::string source_model_path(const std::string& dataset, int obj_id) {
  const fs::path info = fs::path(models_dir(dataset)) / "models_info.json";
  std::ifstream f(info);
  if (!f) throw std::runtime_error(info.string() + " cannot be read (a model's source file is named there)");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(f);
  } catch (const std::exception& e) {
    throw std::runtime_error(info.string() + " is not valid JSON: " + e.what());
  }
  const auto it = j.find(std::to_string(obj_id));
  if (it == j.end() || !it->is_object() || !it->contains("source") || !(*it)["source"].is_string())
    throw std::runtime_error(info.string() + " names no source file for object " + std::to_string(obj_id));
  return (*it)["source"].get<std::string>();
}

std::vector<float> load_depth_mm(const std::string& path, int w, int h, double scale) {
  if (!(scale > 0) || !std::isfinite(scale))
    throw std::invalid_argument("depth map '" + path + "': the depth scale must be a positive number of mm per unit, not " + std::to_string(scale));
  int dw = 0, dh = 0;
  const std::vector<uint16_t> d = read_image16(path, &dw, &dh);
  if (dw != w || dh != h)
    throw std::runtime_error("depth map '" + path + "' is " + std::to_string(dw) + "x" + std::to_string(dh) + " but the image is " +
                             std::to_string(w) + "x" + std::to_string(h));
  std::vector<float> out(d.size());
  for (size_t i = 0; i < d.size(); ++i) out[i] = float(d[i] * scale);
  return out;
}

void run_split(const SplitRunOptions& o, const std::function<std::vector<Detection>(const SplitImage&)>& estimate) {
  const fs::path root(o.dataset);
  const std::string targets_path = o.targets.empty() ? (root / "test_targets_bop19.json").string() : o.targets;
  std::map<std::pair<int, int>, std::vector<int>> images;  // (scene, image) -> targets, in order
  for (const auto& t : load_targets(targets_path))
    if (o.objects.empty() || std::find(o.objects.begin(), o.objects.end(), t.obj_id) != o.objects.end())
      images[{t.scene_id, t.im_id}].push_back(t.obj_id);
  for (int id : o.objects) {
    bool found = false;
    for (const auto& [key, objs] : images) found = found || std::find(objs.begin(), objs.end(), id) != objs.end();
    if (!found) throw BopError("object " + std::to_string(id) + " has no target in " + targets_path);
  }
  // Resume: images listed in OUT.done are skipped, their rows kept — if OUT.settings says
  // they were made the same way.
  std::vector<Estimate> done;
  std::set<std::pair<int, int>> finished;
  const std::string done_list = o.out + ".done", det_path = o.out + ".detections.json", settings_path = o.out + ".settings";
  std::string objects_list;
  for (int id : o.objects) objects_list += std::to_string(id) + " ";
  const std::string settings = "dataset=" + fs::weakly_canonical(root).string() + "\nsplit=" + o.split + "\ntargets=" + targets_path +
                               "\nobjects=" + objects_list + "\ndepth=" + std::to_string(o.depth) + "\n" + o.settings + "\n";
  json detections = json::array();
  if (fs::exists(o.out) && fs::exists(done_list)) {
    std::ifstream sf(settings_path);
    const std::string before((std::istreambuf_iterator<char>(sf)), std::istreambuf_iterator<char>());
    if (before != settings)
      throw BopError("'" + o.out + "' was made with other settings (" + settings_path + (sf ? "" : " is missing") +
                     "): delete it or give another --out.\nthen:\n" + before + "now:\n" + settings);
    done = read_results(o.out);
    std::ifstream f(done_list);
    int s, i;
    while (f >> s >> i) finished.insert({s, i});
    std::printf("resuming: %zu images already done\n", finished.size());
    if (fs::exists(det_path)) {
      std::ifstream d(det_path);
      d >> detections;
    }
  } else {
    fs::remove(done_list);  // a stale list without its results file
  }
  if (!fs::path(o.out).parent_path().empty()) fs::create_directories(fs::path(o.out).parent_path());
  {
    std::ofstream sf(settings_path);
    sf << settings;
    if (!sf) throw BopError("cannot write '" + settings_path + "'");
  }
  std::map<int, Scene> scenes;
  size_t n = 0;
  const size_t total = o.max_images > 0 ? std::min(images.size(), size_t(o.max_images)) : images.size();
  const Stopwatch t_all;
  // A line per image and a bar (or a line every few seconds in a log) on stderr.
  Progress progress(o.name, total);
  for (const auto& [key, objs] : images) {
    if (n >= total) break;
    ++n;
    if (finished.count(key)) {
      progress.update(n);
      continue;
    }
    SplitImage img;
    img.scene_id = key.first, img.im_id = key.second, img.obj_ids = objs;
    const fs::path sdir = root / o.split / id6(img.scene_id);
    if (!scenes.count(img.scene_id)) scenes[img.scene_id] = load_scene(sdir.string(), img.scene_id);
    const auto cam = scenes[img.scene_id].camera.find(img.im_id);
    if (cam == scenes[img.scene_id].camera.end())
      throw BopError("scene " + std::to_string(img.scene_id) + " has no camera for image " + std::to_string(img.im_id));
    img.K = cam->second.K;
    fs::path rgb_path = sdir / "rgb" / (id6(img.im_id) + ".png");
    if (!fs::exists(rgb_path)) rgb_path = sdir / "rgb" / (id6(img.im_id) + ".jpg");
    img.rgb = to_rgb(read_image8(rgb_path.string(), 3));  // a grey photo runs as grey RGB
    const fs::path dpath = sdir / "depth" / (id6(img.im_id) + ".png");
    if (o.depth && fs::exists(dpath)) img.depth_mm = load_depth_mm(dpath.string(), img.rgb.width, img.rgb.height, cam->second.depth_scale);
    const Stopwatch t_img;
    std::vector<Detection> mine = estimate(img);
    const double seconds = t_img.seconds();
    for (auto& d : mine) {
      d.estimate.scene_id = img.scene_id, d.estimate.im_id = img.im_id;
      d.estimate.time = seconds;  // BOP: the same whole-image time on every row
      done.push_back(d.estimate);
      if (d.bbox[2] >= 0) {
        nlohmann::json j = {{"scene_id", img.scene_id}, {"image_id", img.im_id}, {"category_id", d.estimate.obj_id},
                            {"score", d.estimate.score}, {"bbox", {d.bbox[0], d.bbox[1], d.bbox[2], d.bbox[3]}}};
        for (const auto& [k, v] : d.extra) j[k] = v;
        detections.push_back(std::move(j));
      }
    }
    write_results(o.out, done);
    write_text_atomic(det_path, detections.dump() + "\n");
    {
      std::ofstream f(done_list, std::ios::app);
      f << img.scene_id << " " << img.im_id << "\n";
    }
    char line[200];
    std::snprintf(line, sizeof line, "%s %zu/%zu: scene %d image %d, %zu objects, %zu estimates, %.2f s", o.name.c_str(), n, total,
                  img.scene_id, img.im_id, img.obj_ids.size(), mine.size(), seconds);
    progress.note(line);
    progress.update(n);
  }
  progress.finish();
  std::printf("wrote %zu estimates for %zu images to %s (and %s) in %.1f s\n", done.size(), total, o.out.c_str(), det_path.c_str(),
              t_all.seconds());
}

}  // namespace osop::bop
