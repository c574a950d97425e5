#include "eval/bop_eval.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <numeric>
#include <set>

#include "eval/pose_error.hpp"
#include "io/image.hpp"
#include "render/mesh.hpp"
#include "render/rasterizer.hpp"

namespace osop::eval {
namespace {

namespace fs = std::filesystem;
using bop::id6;

struct EstErrors {
  double score;
  std::map<int, std::array<double, 3>> errors;  // gt_id -> {mssd, mspd, ad}
  std::map<int, std::vector<double>> vsd;       // gt_id -> per tau
};

// Distance from the camera centre of every pixel's point (depth_im_to_dist_im).
std::vector<double> dist_image(const std::vector<float>& d, int w, int h, const Intrinsics& K) {
  std::vector<double> out(d.size());
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const double z = d[size_t(y) * w + x];
      const double X = (x - K.cx) / K.fx * z, Y = (y - K.cy) / K.fy * z;  // the toolkit's order of operations, not Intrinsics::unproject's
      out[size_t(y) * w + x] = std::sqrt(X * X + Y * Y + z * z);
    }
  return out;
}

// misc.overlapping_sphere_projections with radius = diameter / 2.
bool spheres_overlap(double radius, const Eigen::Vector3d& p1, const Eigen::Vector3d& p2) {
  if (p1.z() == 0 || p2.z() == 0) return false;
  const Eigen::Vector2d a = (p1 / p1.z()).head<2>(), b = (p2 / p2.z()).head<2>();
  return (a - b).norm() < radius * (1.0 / p1.z() + 1.0 / p2.z());
}

// Greedy matching of one (image, object): returns the number of matched valid GTs.
// metric 0..2 index EstErrors::errors; metric >= 3 is VSD at tau index metric - 3.
int match(const std::vector<EstErrors>& ests, const std::vector<bool>& valid, int metric, double th) {
  std::set<int> matched;
  int tp = 0;
  for (const auto& e : ests) {  // already in decreasing score order
    int best = -1;
    double best_err = th;
    for (const auto& [gt_id, err] : e.errors) {
      if (!valid[gt_id] || matched.count(gt_id)) continue;
      const double v = metric < 3 ? err[metric] : e.vsd.at(gt_id)[metric - 3];
      if (v < best_err) best = gt_id, best_err = v;
    }
    if (best >= 0) matched.insert(best), ++tp;
  }
  return tp;
}

}  // namespace

std::vector<double> vsd_errors(const std::vector<float>& depth_test, const std::vector<float>& depth_est,
                               const std::vector<float>& depth_gt, int w, int h, const Intrinsics& K, double delta,
                               const std::vector<double>& taus, double diameter) {
  const auto dt = dist_image(depth_test, w, h, K), de = dist_image(depth_est, w, h, K), dg = dist_image(depth_gt, w, h, K);
  // bop19 visibility: a model pixel is visible where it is not behind the test surface by
  // more than delta, or where the test depth is missing.
  auto visible = [&](const std::vector<double>& dm, size_t i) {
    return (float(dm[i]) - float(dt[i]) <= delta || depth_test[i] == 0) && dm[i] > 0;
  };
  std::vector<double> dists;
  size_t uni = 0, inter = 0;
  for (size_t i = 0; i < dt.size(); ++i) {
    const bool vg = visible(dg, i);
    const bool ve = visible(de, i) || (vg && de[i] > 0);
    if (vg || ve) ++uni;
    if (vg && ve) {
      ++inter;
      dists.push_back(std::abs(dg[i] - de[i]) / diameter);
    }
  }
  std::vector<double> out;
  for (double tau : taus) {
    if (uni == 0) {
      out.push_back(1.0);
      continue;
    }
    size_t cost = 0;
    for (double d : dists) cost += d >= tau;
    out.push_back(double(cost + (uni - inter)) / double(uni));
  }
  return out;
}

EvalResult evaluate(const std::string& root, const std::vector<bop::Estimate>& results, const EvalOptions& o,
                    Rasterizer* raster) {
  const std::string targets_path = o.targets_file.empty() ? root + "/test_targets_bop19.json" : o.targets_file;
  const std::vector<bop::Target> targets = bop::load_targets(targets_path);
  const std::string models_dir = fs::exists(root + "/models_eval/models_info.json") ? root + "/models_eval" : root + "/models";
  const auto infos = bop::load_models_info(models_dir + "/models_info.json");
  const int im_width = fs::exists(root + "/camera.json") ? bop::load_camera(root + "/camera.json").width : 640;

  // Estimates by (scene, im, obj) in file order; an object the dataset lacks is a mistake
  // (another dataset's results), not an estimate to ignore.
  std::map<std::tuple<int, int, int>, std::vector<const bop::Estimate*>> ests;
  for (const auto& e : results) {
    if (!infos.count(e.obj_id))
      throw bop::BopError("the results name object " + std::to_string(e.obj_id) + " (scene " + std::to_string(e.scene_id) + ", image " +
                          std::to_string(e.im_id) + "), which " + models_dir + "/models_info.json does not have");
    ests[{e.scene_id, e.im_id, e.obj_id}].push_back(&e);
  }

  std::map<int, Points> points;
  std::map<int, std::vector<bop::Symmetry>> syms;
  std::map<int, int> raster_mesh;
  auto model = [&](int obj) -> const Points& {
    if (!points.count(obj)) {
      if (!infos.count(obj)) throw bop::BopError("object " + std::to_string(obj) + " is not in " + models_dir + "/models_info.json");
      const Mesh m = load_mesh(models_dir + "/obj_" + id6(obj) + ".ply");
      Points& p = points[obj];
      for (const auto& v : m.positions) p.push_back(v.cast<double>());
      syms[obj] = symmetry_transformations(infos.at(obj));
      if (raster) raster_mesh[obj] = raster->add_mesh(m);
    }
    return points[obj];
  };
  // Depth of one object at one pose, full image (for VSD).
  auto render_depth = [&](int obj, const Pose& p, const Intrinsics& K, int w, int h) {
    RenderBatch b;
    b.width = w, b.height = h;
    b.cameras = {K};
    b.instances = {{raster_mesh.at(obj), {p}}};
    return raster->render(b).depth;
  };
  std::vector<double> vsd_taus, vsd_ths;
  for (int i = 0; i < 10; ++i) vsd_taus.push_back(0.05 + i * 0.05), vsd_ths.push_back(0.05 + i * 0.05);

  // Targets grouped by scene and image.
  std::map<int, std::map<int, std::vector<bop::Target>>> by_scene;
  for (const auto& t : targets) by_scene[t.scene_id][t.im_id].push_back(t);

  struct Group {  // one (image, object) target
    int obj;
    std::vector<EstErrors> ests;
    std::vector<bool> valid;  // per GT of the image
  };
  std::vector<Group> groups;
  EvalResult r;
  std::map<int, int> obj_targets;
  bool all_depth = true;
  for (const auto& [scene_id, images] : by_scene)
    for (const auto& [im_id, t] : images)
      all_depth = all_depth && fs::exists(root + "/" + o.split + "/" + id6(scene_id) + "/depth/" + id6(im_id) + ".png");
  const bool do_vsd = all_depth && raster;
  std::vector<GtBox> gt_boxes;
  std::map<std::pair<int, int>, double> image_time;
  for (const auto& [scene_id, images] : by_scene) {
    const std::string scene_dir = root + "/" + o.split + "/" + id6(scene_id);
    const bop::Scene scene = bop::load_scene(scene_dir, scene_id);
    for (const auto& [im_id, im_targets] : images) {
      if (!scene.gt.count(im_id) || !scene.camera.count(im_id))
        throw bop::BopError(scene_dir + ": no ground truth or camera for image " + std::to_string(im_id));
      const auto& gts = scene.gt.at(im_id);
      const auto* info = scene.gt_info.count(im_id) ? &scene.gt_info.at(im_id) : nullptr;
      if (!info) throw bop::BopError(scene_dir + "/scene_gt_info.json: missing image " + std::to_string(im_id));
      const Intrinsics& K = scene.camera.at(im_id).K;
      std::vector<float> depth_test;
      int dw = 0, dh = 0;
      if (do_vsd) {
        const auto raw = read_image16(scene_dir + "/depth/" + id6(im_id) + ".png", &dw, &dh);
        const double scale = scene.camera.at(im_id).depth_scale;
        depth_test.resize(raw.size());
        for (size_t i = 0; i < raw.size(); ++i) depth_test[i] = float(raw[i] * scale);
      }
      std::map<int, std::vector<float>> gt_depth;  // rendered once per GT
      for (const auto& t : im_targets) {
        Group g;
        g.obj = t.obj_id;
        g.valid.assign(gts.size(), false);
        // Valid GT instances of this object.
        std::vector<int> ids;
        for (size_t i = 0; i < gts.size(); ++i)
          if (gts[i].obj_id == t.obj_id) ids.push_back(int(i));
        if (o.visib_gt_min < 0) {
          std::stable_sort(ids.begin(), ids.end(), [&](int a, int b) { return (*info)[a].visib_fract > (*info)[b].visib_fract; });
          for (size_t k = 0; k < ids.size() && int(k) < t.inst_count; ++k) g.valid[ids[k]] = true;
        } else {
          for (int i : ids) g.valid[i] = (*info)[i].visib_fract >= o.visib_gt_min;
        }
        const int n_valid = int(std::count(g.valid.begin(), g.valid.end(), true));
        for (size_t i = 0; i < gts.size(); ++i)
          if (g.valid[i]) {
            const auto& bb = (*info)[i].bbox_visib;
            gt_boxes.push_back({scene_id, im_id, t.obj_id, {double(bb[0]), double(bb[1]), double(bb[2]), double(bb[3])}});
          }
        r.targets += n_valid;
        obj_targets[t.obj_id] += n_valid;

        // The inst_count best-scored estimates (stable: ties keep file order, as Python's sort).
        std::vector<const bop::Estimate*> list;
        if (auto it = ests.find({scene_id, im_id, t.obj_id}); it != ests.end()) list = it->second;
        std::stable_sort(list.begin(), list.end(), [](const auto* a, const auto* b) { return a->score > b->score; });
        if (int(list.size()) > t.inst_count) list.resize(t.inst_count);
        r.estimates_considered += int(list.size());
        const Points& pts = model(t.obj_id);
        const bop::ModelInfo& mi = infos.at(t.obj_id);
        for (const auto* e : list) {
          if (e->time >= 0) image_time[{scene_id, im_id}] = e->time;
          EstErrors ee{e->score, {}};
          for (int gid : ids) {
            const Pose& gp = gts[gid].pose;
            // The toolkit's early exit: a translation a diameter away is infinitely wrong.
            const bool far = (e->pose.t - gp.t).norm() > mi.diameter;
            const double inf = std::numeric_limits<double>::infinity();
            const double e_mssd = far ? inf : mssd(e->pose, gp, pts, syms[t.obj_id]);
            const double e_mspd = mspd(e->pose, gp, pts, syms[t.obj_id], K);
            const double e_ad = far ? inf : (mi.symmetric() ? adi(e->pose, gp, pts) : add(e->pose, gp, pts));
            ee.errors[gid] = {e_mssd, e_mspd, e_ad};
            if (do_vsd) {
              if (!spheres_overlap(mi.diameter / 2, e->pose.t, gp.t)) {
                ee.vsd[gid] = std::vector<double>(vsd_taus.size(), 1.0);
              } else {
                if (!gt_depth.count(gid)) gt_depth[gid] = render_depth(t.obj_id, gp, K, dw, dh);
                const auto de = render_depth(t.obj_id, e->pose, K, dw, dh);
                ee.vsd[gid] = vsd_errors(depth_test, de, gt_depth[gid], dw, dh, K, 15.0, vsd_taus, mi.diameter);
              }
            }
          }
          g.ests.push_back(ee);
        }
        groups.push_back(std::move(g));
      }
    }
  }

  auto score_metric = [&](const std::string& name, int metric, const std::vector<double>& factors, bool per_diameter,
                          double scale) {
    MetricScores m;
    m.name = name;
    std::map<int, double> obj_sum;
    for (double f : factors) {
      int tp = 0;
      std::map<int, int> obj_tp;
      for (const auto& g : groups) {
        const double th = per_diameter ? f * infos.at(g.obj).diameter : f * scale;
        const int n = match(g.ests, g.valid, metric, th);
        tp += n;
        obj_tp[g.obj] += n;
      }
      m.thresholds.push_back(per_diameter ? f : f * scale);
      m.recalls.push_back(r.targets ? double(tp) / r.targets : 0.0);
      for (const auto& [obj, n] : obj_targets) obj_sum[obj] += n ? double(obj_tp[obj]) / n : 0.0;
    }
    m.ar = std::accumulate(m.recalls.begin(), m.recalls.end(), 0.0) / double(m.recalls.size());
    for (const auto& [obj, s] : obj_sum) m.ar_per_object[obj] = s / double(factors.size());
    return m;
  };
  std::vector<double> mssd_th, mspd_th;
  for (int i = 0; i < 10; ++i) mssd_th.push_back(0.05 + i * 0.05);  // numpy.arange(0.05, 0.51, 0.05)
  for (int i = 0; i < 10; ++i) mspd_th.push_back(5.0 + i * 5.0);
  r.metrics.push_back(score_metric("MSSD", 0, mssd_th, true, 1.0));
  r.metrics.push_back(score_metric("MSPD", 1, mspd_th, false, im_width / 640.0));
  if (do_vsd) {
    // Every (tau, theta) pair is one recall; AR_VSD is their mean.
    MetricScores v;
    v.name = "VSD";
    std::map<int, double> obj_sum;
    for (size_t ti = 0; ti < vsd_taus.size(); ++ti) {
      const MetricScores m = score_metric("VSD", 3 + int(ti), vsd_ths, false, 1.0);
      v.recalls.insert(v.recalls.end(), m.recalls.begin(), m.recalls.end());
      v.thresholds.insert(v.thresholds.end(), m.thresholds.begin(), m.thresholds.end());
      for (const auto& [obj, a] : m.ar_per_object) obj_sum[obj] += a / double(vsd_taus.size());
    }
    v.ar = std::accumulate(v.recalls.begin(), v.recalls.end(), 0.0) / double(v.recalls.size());
    v.ar_per_object = obj_sum;
    r.metrics.insert(r.metrics.begin(), v);
    r.ar = (r.metrics[0].ar + r.metrics[1].ar + r.metrics[2].ar) / 3.0;
  } else {
    r.vsd_note = !all_depth ? "VSD skipped: the split has no depth image for every target image"
                            : "VSD skipped: no rasterizer (Vulkan device) was given to render model depth";
    r.ar = (r.metrics[0].ar + r.metrics[1].ar) / 2.0;
  }

  // ADD(-S)@0.1d.
  for (const auto& g : groups) {
    const int n = match(g.ests, g.valid, 2, 0.1 * infos.at(g.obj).diameter);
    r.add_correct += n;
    r.add_per_object[g.obj].first += n;
  }
  for (const auto& [obj, n] : obj_targets) r.add_per_object[obj].second = n;
  if (!o.detections_file.empty()) {
    r.has_detection = true;
    r.detection = detection_scores(read_detections(o.detections_file), gt_boxes);
  }
  if (!image_time.empty()) {
    double s = 0;
    for (const auto& [k, v] : image_time) s += v;
    r.mean_time_s = s / double(image_time.size());
  }
  return r;
}

}  // namespace osop::eval
