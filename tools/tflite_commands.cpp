#include "tflite_commands.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "nets/layers.hpp"
#include "nets/mobilenet_v2.hpp"
#include "nets/tflite_net.hpp"
#include "vk/context.hpp"
#include "vk/recorder.hpp"
#include "vk/scheduler.hpp"

namespace osop::cli {
namespace {

std::vector<std::string> read_lines(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("labels file '" + path + "' cannot be read");
  std::vector<std::string> lines;
  for (std::string l; std::getline(in, l);) lines.push_back(l);
  return lines;
}

// The labels: --labels, else the first file beside the model whose name ends in
// "labels.txt" and that has one line per class; empty when there is none.
std::vector<std::string> find_labels(const std::string& model, const std::string& given, size_t classes) {
  if (!given.empty()) return read_lines(given);
  const auto dir = std::filesystem::path(model).parent_path();
  std::vector<std::string> candidates;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(dir.empty() ? "." : dir, ec)) {
    const std::string n = e.path().filename().string();
    if (n.size() >= 10 && n.compare(n.size() - 10, 10, "labels.txt") == 0) candidates.push_back(e.path().string());
  }
  std::sort(candidates.begin(), candidates.end());
  for (const auto& c : candidates)
    if (auto l = read_lines(c); l.size() == classes) return l;
  return {};
}

}  // namespace

int cmd_classify(const ClassifyArgs& a) {
  if (a.images.empty()) throw std::invalid_argument("classify: give at least one image");
  if (a.top < 1) throw std::invalid_argument("classify: --top must be at least 1");
  const nn::tflite::Model model = nn::tflite::load(a.tflite);
  vk::Context ctx;
  vk::Scheduler sched(ctx);
  nets::TfliteNet net(ctx, sched, model);
  if (net.kept().size() != 1) throw std::runtime_error(a.tflite + ": the classifier should have one output");
  const nets::Chw oc = nets::chw_of(model, net.kept()[0]);
  if (oc.h != 1 || oc.w != 1) throw std::runtime_error(a.tflite + ": the output " + model.describe_tensor(net.kept()[0]) + " is not a class vector");
  const std::vector<std::string> labels = find_labels(a.tflite, a.labels, size_t(oc.c));
  if (!a.labels.empty() && labels.size() != size_t(oc.c))
    std::fprintf(stderr, "osop: warning: %zu labels for %d classes\n", labels.size(), oc.c);
  nn::Arena arena(ctx);
  const nn::Tensor& x = arena.tensor("input", net.input_channels(), net.input_height(), net.input_width());
  nlohmann::json out = nlohmann::json::array();
  for (const std::string& path : a.images) {
    const Image8 img = to_rgb(read_image8(path, 3));  // a grey photo is classified as grey RGB
    const Image8 in = resize_bilinear_pil(img, net.input_width(), net.input_height());
    nets::upload_chw(sched, net.input_from_rgb(in), x);
    const bool profile = a.profile && &path == &a.images.front();
    vk::Recorder rec = sched.record(profile ? vk::Profiling::PerCommand : vk::Profiling::Total);
    const auto outs = net.record(rec, x, arena);
    const auto prof = rec.profile();
    sched.run(rec);
    if (prof) std::fprintf(stderr, "%s: %.2f ms on the device (%.2f GFLOP)\n", path.c_str(), prof->total_ms, net.flops() * 1e-9);
    if (profile)
      for (const auto& e : prof->entries) std::fprintf(stderr, "  %-24s %8.3f ms\n", e.label.c_str(), e.ms);
    const std::vector<float> p = nets::download_chw(sched, *outs[0]);
    std::vector<int> order(p.size());
    std::iota(order.begin(), order.end(), 0);
    const size_t k = std::min(size_t(a.top), p.size());
    std::partial_sort(order.begin(), order.begin() + long(k), order.end(), [&](int i, int j) { return p[size_t(i)] > p[size_t(j)]; });
    nlohmann::json j{{"image", path}, {"top", nlohmann::json::array()}};
    if (!a.json) std::printf("%s\n", path.c_str());
    for (size_t r = 0; r < k; ++r) {
      const int c = order[r];
      const std::string name = size_t(c) < labels.size() ? labels[size_t(c)] : "class " + std::to_string(c);
      if (!a.json) std::printf("  %zu. %-40s %.4f  (class %d)\n", r + 1, name.c_str(), p[size_t(c)], c);
      j["top"].push_back({{"class", c}, {"label", name}, {"probability", p[size_t(c)]}});
    }
    out.push_back(j);
  }
  if (a.json) std::printf("%s\n", out.dump(2).c_str());
  return 0;
}

int cmd_tflite_info(const std::string& path) {
  const nn::tflite::Model m = nn::tflite::load(path);
  std::printf("%s: %zu operators, %zu tensors, %zu buffers%s%s\n", path.c_str(), m.ops.size(), m.tensors.size(), m.buffers.size(),
              m.description.empty() ? "" : ", description: ", m.description.c_str());
  for (int t : m.inputs) std::printf("input  %s\n", m.describe_tensor(t).c_str());
  for (int t : m.outputs) std::printf("output %s\n", m.describe_tensor(t).c_str());
  for (const auto& op : m.ops) {
    std::printf("%3d %-18s", op.index, nn::tflite::op_name(int(op.code)));
    if (op.code == nn::tflite::OpCode::Conv2d || op.code == nn::tflite::OpCode::DepthwiseConv2d ||
        op.code == nn::tflite::OpCode::AveragePool2d || op.code == nn::tflite::OpCode::MaxPool2d)
      std::printf(" %s s%dx%d d%dx%d act%d", op.padding == nn::tflite::Padding::Same ? "SAME" : "VALID", op.stride_h, op.stride_w,
                  op.dilation_h, op.dilation_w, int(op.activation));
    std::printf("\n      in:");
    for (int t : op.inputs) std::printf(" %s", t < 0 ? "-" : m.describe_tensor(t).c_str());
    std::printf("\n      out: %s\n", m.describe_tensor(op.outputs[0]).c_str());
  }
  return 0;
}

int cmd_import_tflite(const std::string& path, const std::string& out, int blocks, bool f16) {
  const nn::tflite::Model m = nn::tflite::load(path);
  nn::WeightFile w = nets::import_mobilenet_v2(m, blocks);
  size_t params = 0;
  nn::WeightFile stored;
  for (const auto& [name, t] : w.tensors()) {
    params += t.values.size();
    stored.put(name, t.shape, t.values, f16);
  }
  for (const auto& [k, v] : w.metadata()) stored.metadata()[k] = v;
  stored.metadata()["format"] = "osop-mobilenet-v2";
  stored.save(out);
  std::printf("imported %d MobileNetV2 blocks (%s) from %s: %zu tensors, %zu parameters, %s -> %s\n", blocks,
              w.metadata().at("mnv2.dilated") == "1" ? "dilated DeepLab encoder" : "ImageNet", path.c_str(), w.tensors().size(), params,
              f16 ? "float16" : "float32", out.c_str());
  return 0;
}

}  // namespace osop::cli
