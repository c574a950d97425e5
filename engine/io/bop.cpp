#include "io/bop.hpp"

#include "io/text_file.hpp"

#include <algorithm>
#include <cmath>

#include <Eigen/LU>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include <limits>
#include <sstream>

namespace osop::bop {
namespace {

using json = nlohmann::json;

// A JSON integer as an int: a float, or an integer beyond int's range, is refused (the
// library's own conversion is undefined behaviour for them; found by fuzz_bop_json with
// 5.6e113 as an id).
int as_int(const json& v) {
  if (v.is_number_unsigned()) {
    const uint64_t x = v.get<uint64_t>();
    if (x <= uint64_t(std::numeric_limits<int>::max())) return int(x);
  } else if (v.is_number_integer()) {
    const int64_t x = v.get<int64_t>();
    if (x >= std::numeric_limits<int>::min() && x <= std::numeric_limits<int>::max()) return int(x);
  }
  throw BopError("expected an integer in int range, got " + v.dump().substr(0, 40));
}

json load_json(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw BopError("cannot open '" + path + "'");
  try {
    return json::parse(in);
  } catch (const json::exception& e) {
    throw BopError("'" + path + "' is not valid JSON: " + e.what());
  }
}

Pose pose_from(const json& R, const json& t, const std::string& where) {
  if (!R.is_array() || R.size() != 9 || !t.is_array() || t.size() != 3)
    throw BopError(where + ": cam_R_m2c needs 9 values and cam_t_m2c 3");
  Pose p;
  for (int i = 0; i < 9; ++i) p.R(i / 3, i % 3) = R[i].get<double>();
  for (int i = 0; i < 3; ++i) p.t[i] = t[i].get<double>();
  return p;
}

}  // namespace

std::string id6(int id) {
  char b[16];
  std::snprintf(b, sizeof b, "%06d", id);
  return b;
}

std::map<int, ModelInfo> load_models_info(const std::string& path) {
  const json j = load_json(path);
  std::map<int, ModelInfo> out;
  for (const auto& [key, v] : j.items()) {
    ModelInfo m;
    try {
      m.diameter = v.at("diameter").get<double>();
      m.min = Eigen::Vector3d(v.at("min_x").get<double>(), v.at("min_y").get<double>(), v.at("min_z").get<double>());
      m.size = Eigen::Vector3d(v.at("size_x").get<double>(), v.at("size_y").get<double>(), v.at("size_z").get<double>());
      if (v.contains("symmetries_discrete"))
        for (const auto& s : v["symmetries_discrete"]) {
          if (s.size() != 16) throw BopError("a discrete symmetry needs 16 values");
          Symmetry sym;
          for (int r = 0; r < 3; ++r) {
            for (int c = 0; c < 3; ++c) sym.R(r, c) = s[r * 4 + c].get<double>();
            sym.t[r] = s[r * 4 + 3].get<double>();
          }
          m.discrete.push_back(sym);
        }
      if (v.contains("symmetries_continuous"))
        for (const auto& s : v["symmetries_continuous"])
          m.continuous.push_back({Eigen::Vector3d(s.at("axis")[0].get<double>(), s.at("axis")[1].get<double>(),
                                                  s.at("axis")[2].get<double>()),
                                  Eigen::Vector3d(s.at("offset")[0].get<double>(), s.at("offset")[1].get<double>(),
                                                  s.at("offset")[2].get<double>())});
    } catch (const json::exception& e) {
      throw BopError("'" + path + "', object " + key + ": " + e.what());
    }
    out[std::stoi(key)] = m;
  }
  return out;
}

DatasetCamera load_camera(const std::string& path) {
  const json j = load_json(path);
  DatasetCamera c;
  try {
    c.K = {j.at("fx").get<double>(), j.at("fy").get<double>(), j.at("cx").get<double>(), j.at("cy").get<double>()};
    c.width = as_int(j.at("width"));
    c.height = as_int(j.at("height"));
    c.depth_scale = j.value("depth_scale", 1.0);
  } catch (const json::exception& e) {
    throw BopError("'" + path + "': " + e.what());
  }
  if (!(c.K.fx > 0 && c.K.fy > 0) || c.width <= 0 || c.height <= 0)
    throw BopError("'" + path + "': focal lengths and image size must be positive");
  return c;
}

Scene load_scene(const std::string& dir, int scene_id) {
  Scene s;
  s.scene_id = scene_id;
  const std::string gt_path = dir + "/scene_gt.json", cam_path = dir + "/scene_camera.json";
  const json gt = load_json(gt_path), cam = load_json(cam_path);
  for (const auto& [key, list] : gt.items()) {
    const int im = std::stoi(key);
    for (const auto& g : list)
      s.gt[im].push_back({as_int(g.at("obj_id")),
                          pose_from(g.at("cam_R_m2c"), g.at("cam_t_m2c"), gt_path + " image " + key)});
  }
  for (const auto& [key, c] : cam.items()) {
    const auto& K = c.at("cam_K");
    if (K.size() != 9) throw BopError(cam_path + " image " + key + ": cam_K needs 9 values");
    ImageCamera ic;
    ic.K = {K[0].get<double>(), K[4].get<double>(), K[2].get<double>(), K[5].get<double>()};
    if (!(ic.K.fx > 0 && ic.K.fy > 0)) throw BopError(cam_path + " image " + key + ": focal lengths must be positive");
    ic.depth_scale = c.value("depth_scale", 1.0);
    s.camera[std::stoi(key)] = ic;
  }
  const std::string info_path = dir + "/scene_gt_info.json";
  if (std::filesystem::exists(info_path)) {
    const json info = load_json(info_path);
    for (const auto& [key, list] : info.items())
      for (const auto& g : list) {
        GtInfo gi;
        gi.visib_fract = g.value("visib_fract", 0.0);
        gi.px_count_all = g.contains("px_count_all") ? as_int(g["px_count_all"]) : 0;
        gi.px_count_visib = g.contains("px_count_visib") ? as_int(g["px_count_visib"]) : 0;
        for (int i = 0; i < 4; ++i) {
          if (g.contains("bbox_obj")) gi.bbox_obj[i] = as_int(g["bbox_obj"][i]);
          if (g.contains("bbox_visib")) gi.bbox_visib[i] = as_int(g["bbox_visib"][i]);
        }
        s.gt_info[std::stoi(key)].push_back(gi);
      }
  }
  return s;
}

std::vector<Target> load_targets(const std::string& path) {
  const json j = load_json(path);
  std::vector<Target> out;
  for (const auto& t : j)
    out.push_back({as_int(t.at("scene_id")), as_int(t.at("im_id")), as_int(t.at("obj_id")),
                   as_int(t.at("inst_count"))});
  return out;
}

std::vector<Estimate> read_results(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw BopError("cannot open results '" + path + "'");
  std::string line;
  std::getline(in, line);
  if (!line.empty() && line.back() == '\r') line.pop_back();
  if (line != "scene_id,im_id,obj_id,score,R,t,time")
    throw BopError("results '" + path + "': the header must be 'scene_id,im_id,obj_id,score,R,t,time'");
  std::vector<Estimate> out;
  for (size_t n = 2; std::getline(in, line); ++n) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    std::vector<std::string> f;
    std::stringstream ss(line);
    for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
    auto fail = [&](const std::string& why) { throw BopError("results '" + path + "' line " + std::to_string(n) + ": " + why); };
    if (f.size() != 7) fail("expected 7 comma-separated fields");
    Estimate e;
    // Every field whole: "2.5" is not a scene id, "nan" not a score, and R a rotation.
    const auto integer = [&](const std::string& x, const char* what) {
      size_t used = 0;
      int v = 0;
      try {
        v = std::stoi(x, &used);
      } catch (const std::exception&) {
        fail(std::string(what) + " '" + x + "' is not an integer");
      }
      if (used != x.size()) fail(std::string(what) + " '" + x + "' is not an integer");
      return v;
    };
    const auto numbers = [&](const std::string& x, int count, const char* what) {
      std::vector<double> v;
      std::stringstream ss(x);
      for (std::string tok; ss >> tok;) {
        size_t used = 0;
        double d = 0;
        try {
          d = std::stod(tok, &used);
        } catch (const std::exception&) {
          used = 0;
        }
        if (used != tok.size()) fail(std::string(what) + ": '" + tok + "' is not a number");
        if (!std::isfinite(d)) fail(std::string(what) + ": " + tok + " is not finite");
        v.push_back(d);
      }
      if (int(v.size()) != count) fail(std::string(what) + " needs " + std::to_string(count) + " space-separated values, got " + std::to_string(v.size()));
      return v;
    };
    e.scene_id = integer(f[0], "scene_id"), e.im_id = integer(f[1], "im_id"), e.obj_id = integer(f[2], "obj_id");
    e.score = numbers(f[3], 1, "score")[0];
    e.time = numbers(f[6], 1, "time")[0];
    const auto R = numbers(f[4], 9, "R"), t = numbers(f[5], 3, "t");
    for (int i = 0; i < 9; ++i) e.pose.R(i / 3, i % 3) = R[size_t(i)];
    for (int i = 0; i < 3; ++i) e.pose.t[i] = t[size_t(i)];
    const double ortho = (e.pose.R.transpose() * e.pose.R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
    if (ortho > 1e-3 || e.pose.R.determinant() < 0)
      fail("R is not a rotation (|R^T R - I| = " + std::to_string(ortho) + ", det " + std::to_string(e.pose.R.determinant()) + ")");
    out.push_back(e);
  }
  return out;
}

std::array<int, 4> bop_box(const int* b) {
  if (b[2] < 0 || b[3] < 0) return {b[0], b[1], b[2], b[3]};
  return {b[0], b[1], std::max(0, b[2] - 1), std::max(0, b[3] - 1)};
}

void write_results(const std::string& path, const std::vector<Estimate>& ests) {
  try {
    write_file_atomic(path, [&](std::ostream& out) {
      out << "scene_id,im_id,obj_id,score,R,t,time\n";
      char buf[64];
      auto num = [&](double v) {
        std::snprintf(buf, sizeof buf, "%.17g", v);
        return std::string(buf);
      };
      for (const auto& e : ests) {
        out << e.scene_id << "," << e.im_id << "," << e.obj_id << "," << num(e.score) << ",";
        for (int i = 0; i < 9; ++i) out << (i ? " " : "") << num(e.pose.R(i / 3, i % 3));
        out << ",";
        for (int i = 0; i < 3; ++i) out << (i ? " " : "") << num(e.pose.t[i]);
        out << "," << num(e.time) << "\n";
      }
    }, "results");
  } catch (const std::runtime_error& e) {
    throw BopError(e.what());
  }
}

}  // namespace osop::bop
