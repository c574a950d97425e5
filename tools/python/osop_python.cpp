// The Python module `osop`: the estimator on numpy arrays.
//
//   import osop
//   dev = osop.Device()                          # lavapipe or a GPU ($OSOP_DEVICE, or name=)
//   nets = osop.Networks(dev)                    # the shipped weights and pretrained extractor
//   obj = osop.Object(nets, "obj.ply")           # onboarding (2,562 views x 6 in-plane), cached
//   res = osop.Estimator(nets).estimate(obj, rgb, K, depth=None)
//   for inst in res.instances: inst.R, inst.t, inst.score, inst.bbox, inst.mask
//
// Settings are the command line's (tools/model_options.hpp) under the same names, so the
// same settings give the same poses as `osop estimate`. Arrays are checked, not converted:
// a wrong dtype, shape or layout raises ValueError naming the argument. Onboarding,
// estimation and evaluation release the GIL; progress reaches an optional callback.
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>

#include "eval_command.hpp"
#include "io/bop_split.hpp"
#include "io/image.hpp"
#include "model_options.hpp"
#include "pipeline/estimator.hpp"
#include "pipeline/visualize.hpp"
#include "vk/context.hpp"
#include "vk/scheduler.hpp"

namespace py = pybind11;
using namespace osop;

namespace {

[[noreturn]] void bad(const std::string& arg, const std::string& what) { throw py::value_error(arg + ": " + what); }

std::string shape_str(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) s += (i ? ", " : "") + std::to_string(a.shape(i));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

// An RGB image: uint8, H x W x 3, C-contiguous.
Image8 rgb_from(const py::array& a, const std::string& arg = "rgb") {
  if (!a.dtype().is(py::dtype::of<uint8_t>())) bad(arg, "expected dtype uint8, got " + std::string(py::str(a.dtype())));
  if (a.ndim() != 3 || a.shape(2) != 3) bad(arg, "expected shape (H, W, 3), got " + shape_str(a));
  if (!(a.flags() & py::array::c_style)) bad(arg, "expected a C-contiguous array (use numpy.ascontiguousarray)");
  if (a.shape(0) < 1 || a.shape(1) < 1) bad(arg, "the image is empty " + shape_str(a));
  Image8 img;
  img.height = int(a.shape(0)), img.width = int(a.shape(1)), img.channels = 3;
  const auto* p = static_cast<const uint8_t*>(a.data());
  img.pixels.assign(p, p + a.size());
  return img;
}

// Intrinsics: a 3 x 3 camera matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] of any real dtype.
Intrinsics K_from(const py::array& a) {
  if (a.ndim() != 2 || a.shape(0) != 3 || a.shape(1) != 3) bad("K", "expected a 3 x 3 camera matrix, got shape " + shape_str(a));
  const char kind = a.dtype().kind();
  if (kind != 'f' && kind != 'i' && kind != 'u') bad("K", "expected a real dtype, got " + std::string(py::str(a.dtype())));
  const auto k = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
  const double* m = k.data();
  if (m[1] != 0 || m[3] != 0 || m[6] != 0 || m[7] != 0 || m[8] != 1)
    bad("K", "expected [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew)");
  return {m[0], m[4], m[2], m[5]};
}

// Depth: H x W, float32 in mm or uint16 in depth_scale mm per unit; 0 = missing.
std::vector<float> depth_from(const py::array& a, int w, int h, double scale) {
  if (a.ndim() != 2 || a.shape(0) != h || a.shape(1) != w)
    bad("depth", "expected shape (" + std::to_string(h) + ", " + std::to_string(w) + ") like rgb, got " + shape_str(a));
  if (!(a.flags() & py::array::c_style)) bad("depth", "expected a C-contiguous array (use numpy.ascontiguousarray)");
  if (!(scale > 0) || !std::isfinite(scale)) bad("depth_scale", "expected a positive number of mm per unit");
  std::vector<float> d(size_t(a.size()));
  if (a.dtype().is(py::dtype::of<float>())) {
    const auto* p = static_cast<const float*>(a.data());
    for (size_t i = 0; i < d.size(); ++i) d[i] = float(p[i] * scale);
  } else if (a.dtype().is(py::dtype::of<uint16_t>())) {
    const auto* p = static_cast<const uint16_t*>(a.data());
    for (size_t i = 0; i < d.size(); ++i) d[i] = float(p[i] * scale);  // as bop::load_depth_mm
  } else {
    bad("depth", "expected dtype float32 (mm) or uint16 (depth_scale mm per unit), got " + std::string(py::str(a.dtype())));
  }
  return d;
}

py::array_t<uint8_t> array_from(const Image8& img) {
  py::array_t<uint8_t> out({py::ssize_t(img.height), py::ssize_t(img.width), py::ssize_t(img.channels)});
  std::copy(img.pixels.begin(), img.pixels.end(), out.mutable_data());
  return out;
}

// The Vulkan device and its scheduler.
struct Device {
  explicit Device(const std::string& name, int validation) : ctx(vk::ContextOptions{name, validation, true}), sched(ctx) {}
  vk::Context ctx;
  vk::Scheduler sched;
};

struct Networks {
  std::shared_ptr<Device> device;
  cli::ModelArgs args;  // weights, pretrained, stage1, stage2
  std::unique_ptr<pipeline::Networks> nets;
  // One user of the networks (their activation arena and the device's scheduler) at a time:
  // calls from several Python threads queue here, taken after the GIL is released.
  std::mutex busy;
};

using Progress = std::function<void(const std::string&, size_t, size_t)>;

// An onboarded model. The stage-2 cells are weighted by the templates' masks for RGB and
// not with depth (cells_weight="auto", as the command line): each variant is loaded from
// the cache when first used.
struct Object {
  std::shared_ptr<Networks> nets;
  std::string path, units, cache;
  cli::ModelArgs args;  // views, inplane, cells_weight
  bool force = false;
  Progress progress;
  std::map<std::pair<bool, bool>, std::shared_ptr<pipeline::ObjectModel>> models;  // by cells_template_masked, stage1_grid_box

  std::shared_ptr<pipeline::ObjectModel> get(bool with_depth) {
    const pipeline::ObjectOptions o = cli::object_options(args, units, cache, with_depth);
    auto& m = models[{o.cells_template_masked, o.stage1_grid_box}];
    if (m) return m;
    std::function<void(const char*, size_t, size_t)> cb;
    if (progress)
      cb = [this](const char* stage, size_t done, size_t total) {
        py::gil_scoped_acquire gil;
        progress(stage, done, total);
      };
    py::gil_scoped_release nogil;
    std::lock_guard<std::mutex> lock(nets->busy);
    if (m) return m;  // another thread loaded it while this one waited
    pipeline::ObjectOptions oo = o;
    oo.force = force && models.size() == 1;  // rebuild once, not for the second variant
    m = std::make_shared<pipeline::ObjectModel>(pipeline::load_object(*nets->nets, path, oo, cb));
    return m;
  }
};

struct Instance {
  py::array_t<double> R, t;
  double score, similarity, colour, edge_fit;
  bool contour_refined;
  double region_fit;
  int template_index, matches, inliers;
  py::array_t<int> bbox, pose_bbox, visible_bbox;
  py::array_t<bool> mask;
};

struct Result {
  pipeline::EstimateResult r;
  Intrinsics K;
  int width, height;
  std::shared_ptr<pipeline::ObjectModel> model;
  std::vector<Instance> instances;
};

py::array_t<double> matrix(const Eigen::Matrix3d& m) {
  py::array_t<double> a({3, 3});
  for (int i = 0; i < 9; ++i) a.mutable_data()[i] = m(i / 3, i % 3);
  return a;
}

Instance instance_of(const pipeline::EstimateResult& r, const pipeline::Estimate& e, int w, int h) {
  Instance in;
  in.R = matrix(e.pose.R);
  in.t = py::array_t<double>(3);
  for (int i = 0; i < 3; ++i) in.t.mutable_data()[i] = e.pose.t[i];
  in.score = e.score, in.similarity = e.similarity, in.colour = e.colour, in.edge_fit = e.edge_fit;
  in.contour_refined = e.contour_refined;
  in.region_fit = e.region_fit;
  in.template_index = e.template_index, in.matches = e.matches, in.inliers = e.inliers;
  in.bbox = py::array_t<int>(4);
  std::copy(e.bbox, e.bbox + 4, in.bbox.mutable_data());
  in.pose_bbox = py::array_t<int>(4);
  std::copy(e.pose_bbox, e.pose_bbox + 4, in.pose_bbox.mutable_data());
  in.visible_bbox = py::array_t<int>(4);
  std::copy(e.visible_bbox, e.visible_bbox + 4, in.visible_bbox.mutable_data());
  const std::vector<uint8_t> m = pipeline::instance_mask(r, e, w, h);
  in.mask = py::array_t<bool>({py::ssize_t(h), py::ssize_t(w)});
  for (size_t i = 0; i < m.size(); ++i) in.mask.mutable_data()[i] = m[i] != 0;
  return in;
}

struct Estimator {
  std::shared_ptr<Networks> nets;
  cli::ModelArgs args;
  std::unique_ptr<pipeline::Estimator> est;

  std::shared_ptr<Result> estimate(Object& obj, const py::array& rgb_a, const py::array& K_a, const std::optional<py::array>& depth_a,
                                   double depth_scale) {
    if (obj.nets != nets) throw py::value_error("object: onboarded with other Networks than this Estimator's");
    auto res = std::make_shared<Result>();
    const Image8 rgb = rgb_from(rgb_a);
    res->K = K_from(K_a);
    res->width = rgb.width, res->height = rgb.height;
    try {
      pipeline::check_intrinsics(res->K, rgb.width, rgb.height);
    } catch (const std::invalid_argument& e) {
      bad("K", e.what());
    }
    std::vector<float> depth;
    if (depth_a) depth = depth_from(*depth_a, rgb.width, rgb.height, depth_scale);
    if (args.icp && !depth_a) throw py::value_error("icp: refines with the depth map; give depth too");
    res->model = obj.get(depth_a.has_value());
    {
      py::gil_scoped_release nogil;
      std::lock_guard<std::mutex> lock(nets->busy);
      res->r = est->estimate(rgb, res->K, depth_a ? &depth : nullptr, *res->model);
    }
    for (const auto& e : res->r.estimates) res->instances.push_back(instance_of(res->r, e, rgb.width, rgb.height));
    return res;
  }
};

py::dict times_of(const pipeline::StageTimes& t) {
  py::dict d;
  d["stage1"] = t.stage1, d["stage2"] = t.stage2, d["stage3"] = t.stage3, d["stage4"] = t.stage4, d["total"] = t.total;
  d["gpu_stage1_ms"] = t.gpu_stage1_ms, d["gpu_stage2_ms"] = t.gpu_stage2_ms, d["gpu_stage3_ms"] = t.gpu_stage3_ms;
  return d;
}

// Runs f, turning the engine's invalid_argument (a setting out of range) into ValueError.
template <class F>
auto checked(F&& f) {
  try {
    return f();
  } catch (const std::invalid_argument& e) {
    throw py::value_error(e.what());
  }
}

}  // namespace

PYBIND11_MODULE(osop, m) {
  m.doc() = "osop: one-shot 6-DoF object pose estimation on a Vulkan compute engine (docs/python.md)";
  m.attr("__version__") = OSOP_VERSION;

  m.def("devices", [] {
    py::list out;
    for (const auto& d : vk::list_devices()) {
      py::dict e;
      e["index"] = d.index, e["name"] = d.caps.device_name, e["driver"] = d.caps.driver_name;
      out.append(e);
    }
    return out;
  }, "Every Vulkan device the loader sees: index, name, driver.");

  py::class_<Device, std::shared_ptr<Device>>(m, "Device", "A Vulkan device (a GPU, or lavapipe on the CPU).")
      .def(py::init([](const std::string& name, int validation) {
             py::gil_scoped_release nogil;
             return std::make_shared<Device>(name, validation);
           }),
           py::arg("name") = "", py::arg("validation") = -1,
           "name: an index or a name substring ('' = $OSOP_DEVICE, else a GPU if present, else lavapipe); "
           "validation: 1 = the Vulkan validation layer, 0 = off, -1 = $OSOP_VALIDATION")
      .def_property_readonly("index", [](const Device& d) { return d.ctx.device_index(); })
      .def_property_readonly("name", [](const Device& d) { return d.ctx.caps().device_name; })
      .def_property_readonly("validation_messages", [](const Device& d) { return d.ctx.validation_messages(); })
      .def("__repr__", [](const Device& d) { return "<osop.Device " + std::to_string(d.ctx.device_index()) + ": " + d.ctx.caps().device_name + ">"; });

  py::class_<Networks, std::shared_ptr<Networks>>(m, "Networks", "The shipped networks (or other weights) on a device.")
      .def(py::init([](std::shared_ptr<Device> dev, const std::string& weights, const std::string& pretrained, const std::string& stage1,
                       const std::string& stage2) {
             auto n = std::make_shared<Networks>();
             n->device = std::move(dev);
             n->args.weights = weights, n->args.pretrained = pretrained, n->args.stage1 = stage1, n->args.stage2 = stage2;
             checked([&] { cli::check_model_args(n->args); return 0; });
             py::gil_scoped_release nogil;
             n->nets = cli::make_networks(n->device->ctx, n->device->sched, n->args);
             return n;
           }),
           py::arg("device"), py::arg("weights") = "", py::arg("pretrained") = "", py::arg("stage1") = "auto", py::arg("stage2") = "cells",
           "weights / pretrained: '' = $OSOP_WEIGHTS / $OSOP_PRETRAINED, else the shipped files in assets/; "
           "stage1: auto | pretrained | scratch; stage2: cells | trained (as osop estimate)")
      .def_property_readonly("weights_hash", [](const Networks& n) { return n.nets->weights_hash; });

  py::class_<Object, std::shared_ptr<Object>>(m, "Object", "A textured model onboarded: its templates and their features (cached).")
      .def(py::init([](std::shared_ptr<Networks> nets, const std::string& path, const std::string& units, int views, int inplane,
                       std::optional<std::string> cache, const std::string& cells_weight, bool force, Progress progress) {
             auto o = std::make_shared<Object>();
             o->nets = std::move(nets), o->path = path, o->units = units, o->force = force, o->progress = std::move(progress);
             o->args = o->nets->args;
             o->args.views = views, o->args.inplane = inplane, o->args.cells_weight = cells_weight;
             o->cache = cache ? *cache : cli::default_cache_dir(path);
             checked([&] { cli::check_model_args(o->args); return parse_length_unit(units); });
             o->get(false);  // onboard now (RGB's variant); depth's is loaded from the cache when first used
             return o;
           }),
           py::arg("networks"), py::arg("model"), py::arg("units") = "mm", py::arg("views") = cli::ModelArgs{}.views, py::arg("inplane") = cli::ModelArgs{}.inplane,
           py::arg("cache") = py::none(), py::arg("cells_weight") = "auto", py::arg("force") = false, py::arg("progress") = nullptr,
           "model: .ply, .obj, .gltf or .glb in units mm | cm | m; views x inplane templates; cache: a folder "
           "(None = MODEL's folder / STEM.osop, '' = none); progress(stage, done, total) is called during onboarding")
      .def_property_readonly("templates", [](Object& o) { return o.get(false)->bank.count(); })
      .def_property_readonly("diameter", [](Object& o) { return o.get(false)->mesh.diameter; }, "mm")
      .def_property_readonly("onboard_seconds", [](Object& o) { return o.get(false)->onboard_seconds; })
      .def_property_readonly("points", [](Object& o) {
        const auto& p = o.get(false)->mesh.positions;
        py::array_t<float> a({py::ssize_t(p.size()), py::ssize_t(3)});
        for (size_t i = 0; i < p.size(); ++i)
          for (int k = 0; k < 3; ++k) a.mutable_data()[i * 3 + k] = p[i][k];
        return a;
      }, "the model's vertices (N x 3, mm)");

  py::class_<Instance>(m, "Instance", "One estimated instance.")
      .def_readonly("R", &Instance::R, "rotation, 3 x 3 (model -> camera)")
      .def_readonly("t", &Instance::t, "translation (mm)")
      .def_readonly("score", &Instance::score)
      .def_readonly("bbox", &Instance::bbox, "x, y, w, h in the image (from the stage-1 mask)")
      .def_readonly("pose_bbox", &Instance::pose_bbox, "x, y, w, h of the model projected at the pose, clipped to the image")
      .def_readonly("visible_bbox", &Instance::visible_bbox, "x, y, w, h of the pose's silhouette where the image's colours are the object's (0s: too few pixels)")
      .def_readonly("mask", &Instance::mask, "H x W bool: the instance's stage-1 segment")
      .def_readonly("template", &Instance::template_index)
      .def_readonly("similarity", &Instance::similarity, "stage 2's similarity of that template")
      .def_readonly("colour", &Instance::colour, "its colour agreement with the object, [0, 1] (scored by colour_weight)")
      .def_readonly("edge_fit", &Instance::edge_fit, "how well the model's outline at the pose lies on the image's edges, [0, 1]")
      .def_readonly("contour_refined", &Instance::contour_refined, "the RGB pose was refined on the image (contour_refine)")
      .def_readonly("region_fit", &Instance::region_fit, "rgb_verify='region': how well the silhouette at the pose splits the image's colours (nats); 0 otherwise")
      .def_readonly("matches", &Instance::matches)
      .def_readonly("inliers", &Instance::inliers)
      .def("__repr__", [](const Instance& i) {
        return "<osop.Instance score " + std::to_string(i.score) + ", t = (" + std::to_string(i.t.at(0)) + ", " + std::to_string(i.t.at(1)) +
               ", " + std::to_string(i.t.at(2)) + ") mm>";
      });

  py::class_<Result, std::shared_ptr<Result>>(m, "Result", "Every instance found in one image, best score first.")
      .def_readonly("instances", &Result::instances)
      .def_property_readonly("times", [](const Result& r) { return times_of(r.r.times); }, "seconds per stage; GPU ms from timestamp queries")
      .def_property_readonly("stage1_mask", [](const Result& r) {
        py::array_t<float> a({py::ssize_t(r.r.mask_height), py::ssize_t(r.r.mask_width)});
        std::copy(r.r.mask.begin(), r.r.mask.end(), a.mutable_data());
        return a;
      }, "stage 1's object probabilities at its own resolution");

  py::class_<Estimator>(m, "Estimator", "The OSOP stages with these settings (as osop estimate's options).")
      .def(py::init([](std::shared_ptr<Networks> nets, int hypotheses, bool icp, const std::string& rgb_pose, const std::string& rgb_verify,
                       std::vector<double> crop_scales, float mask_grow, double stage1_scale, bool cells_unmasked,
                       double stage1_second_scale, const std::string& stage1_fuse, int refine_view, int query_rotations,
                       double stage1_third_scale, int reframe, double colour_weight, double rgb_distance_scale, double rgb_rank_exponent, double merge_gap,
                       double complete_window, double stage1_third_grows_from, int contour_refine) {
             Estimator e;
             e.nets = std::move(nets);
             e.args = e.nets->args;
             e.args.hypotheses = hypotheses, e.args.icp = icp, e.args.rgb_pose = rgb_pose, e.args.rgb_verify = rgb_verify;
             e.args.crop_scales = std::move(crop_scales), e.args.mask_grow = mask_grow, e.args.stage1_scale = stage1_scale;
             e.args.cells_unmasked = cells_unmasked;
             e.args.stage1_second_scale = stage1_second_scale, e.args.stage1_fuse = stage1_fuse;
             e.args.refine_view = refine_view;
             e.args.query_rotations = query_rotations;
             e.args.stage1_third_scale = stage1_third_scale;
             e.args.reframe = reframe;
             e.args.colour_weight = colour_weight;
             e.args.rgb_distance_scale = rgb_distance_scale;
             e.args.rgb_rank_exponent = rgb_rank_exponent;
             e.args.merge_gap = merge_gap;
             e.args.complete_window = complete_window;
             e.args.stage1_third_grows_from = stage1_third_grows_from;
             e.args.contour_refine = contour_refine;
             checked([&] { cli::check_model_args(e.args); return 0; });
             e.est = std::make_unique<pipeline::Estimator>(*e.nets->nets, cli::estimator_options(e.args));
             return e;
           }),
           py::arg("networks"), py::arg("hypotheses") = 0, py::arg("icp") = false, py::arg("rgb_pose") = "aligned",
           py::arg("rgb_verify") = cli::ModelArgs{}.rgb_verify, py::arg("crop_scales") = std::vector<double>{1.0}, py::arg("mask_grow") = 0.25f,
           py::arg("stage1_scale") = 0.0, py::arg("cells_unmasked") = false,
           py::arg("stage1_second_scale") = cli::ModelArgs{}.stage1_second_scale, py::arg("stage1_fuse") = cli::ModelArgs{}.stage1_fuse,
           py::arg("refine_view") = cli::ModelArgs{}.refine_view, py::arg("query_rotations") = cli::ModelArgs{}.query_rotations,
           py::arg("stage1_third_scale") = cli::ModelArgs{}.stage1_third_scale, py::arg("reframe") = cli::ModelArgs{}.reframe,
           py::arg("colour_weight") = cli::ModelArgs{}.colour_weight,
           py::arg("rgb_distance_scale") = cli::ModelArgs{}.rgb_distance_scale,
           py::arg("rgb_rank_exponent") = cli::ModelArgs{}.rgb_rank_exponent, py::arg("merge_gap") = cli::ModelArgs{}.merge_gap,
           py::arg("complete_window") = cli::ModelArgs{}.complete_window,
           py::arg("stage1_third_grows_from") = cli::ModelArgs{}.stage1_third_grows_from,
           py::arg("contour_refine") = cli::ModelArgs{}.contour_refine)
      .def("estimate", &Estimator::estimate, py::arg("object"), py::arg("rgb"), py::arg("K"), py::arg("depth") = py::none(),
           py::arg("depth_scale") = 1.0,
           "rgb: uint8 H x W x 3; K: 3 x 3; depth: H x W float32 mm or uint16 (x depth_scale mm), 0 = missing");

  m.def("overlay", [](const py::array& rgb_a, const Result& r, const py::object& gt_R, const py::object& gt_t) {
    const Image8 rgb = rgb_from(rgb_a);
    if (rgb.width != r.width || rgb.height != r.height) bad("rgb", "not the size of the image the result was estimated on");
    std::optional<Pose> gt;
    if (gt_R.is_none() != gt_t.is_none()) throw py::value_error("gt_R, gt_t: give both or neither");
    if (!gt_R.is_none()) {
      using Doubles = py::array_t<double, py::array::c_style | py::array::forcecast>;
      const Doubles R = Doubles::ensure(gt_R), t = Doubles::ensure(gt_t);
      if (!R || R.ndim() != 2 || R.shape(0) != 3 || R.shape(1) != 3) bad("gt_R", "expected a 3 x 3 rotation");
      if (!t || t.size() != 3) bad("gt_t", "expected 3 values (mm)");
      Pose p;
      for (int i = 0; i < 9; ++i) p.R(i / 3, i % 3) = R.data()[i];
      for (int i = 0; i < 3; ++i) p.t[i] = t.data()[i];
      gt = p;
    }
    Image8 out;
    {
      py::gil_scoped_release nogil;
      out = pipeline::overlay(rgb, r.K, r.r, *r.model, gt);
    }
    return array_from(out);
  }, py::arg("rgb"), py::arg("result"), py::arg("gt_R") = py::none(), py::arg("gt_t") = py::none(),
     "The picture osop estimate --vis writes: estimated (blue) and ground-truth (green) cuboids, the mask, "
     "and beside it the best instance's crop, matches and template (uint8 H x W' x 3).");

  m.def("read_image", [](const std::string& path) { return array_from(to_rgb(read_image8(path, 3))); }, py::arg("path"),
        "An image file as uint8 H x W x 3 (grey images as grey RGB), as osop estimate reads it.");
  m.def("write_image", [](const std::string& path, const py::array& rgb) { write_image8(path, rgb_from(rgb)); }, py::arg("path"),
        py::arg("rgb"), "Writes uint8 H x W x 3 (PNG, JPEG, ... by the extension).");
  m.def("read_depth", [](const std::string& path, int width, int height, double depth_scale) {
    const std::vector<float> d = bop::load_depth_mm(path, width, height, depth_scale);
    py::array_t<float> a({py::ssize_t(height), py::ssize_t(width)});
    std::copy(d.begin(), d.end(), a.mutable_data());
    return a;
  }, py::arg("path"), py::arg("width"), py::arg("height"), py::arg("depth_scale") = 1.0,
     "A 16-bit depth PNG as float32 mm (x depth_scale), checked to be width x height.");

  m.def("eval_bop", [](const std::string& dataset, const std::string& results, const std::string& split, const std::string& targets,
                       double visib_gt_min, const std::string& detections) {
    eval::EvalOptions o;
    o.split = split, o.targets_file = targets, o.visib_gt_min = visib_gt_min, o.detections_file = detections;
    std::string text;
    {
      py::gil_scoped_release nogil;
      text = cli::eval_json(cli::evaluate_results(dataset, results, o)).dump();
    }
    return py::module_::import("json").attr("loads")(text);
  }, py::arg("dataset"), py::arg("results"), py::arg("split") = "test", py::arg("targets") = "", py::arg("visib_gt_min") = -1.0,
     py::arg("detections") = "",
     "BOP19 scores of a results CSV, as osop eval --json prints them (AR, AR_VSD/MSSD/MSPD, recalls, per object, detection).");
}
