#include "eval_command.hpp"

#include <cstdio>
#include <memory>

#include "io/bop.hpp"
#include "render/rasterizer.hpp"
#include "vk/context.hpp"
#include "vk/scheduler.hpp"

namespace osop::cli {

eval::EvalResult evaluate_results(const std::string& dataset, const std::string& results, const eval::EvalOptions& o) {
  const auto ests = bop::read_results(results);
  // The rasterizer renders model depth for VSD; without a Vulkan device VSD is skipped.
  std::unique_ptr<vk::Context> ctx;
  std::unique_ptr<vk::Scheduler> sched;
  std::unique_ptr<Rasterizer> raster;
  try {
    ctx = std::make_unique<vk::Context>();
    sched = std::make_unique<vk::Scheduler>(*ctx);
    raster = std::make_unique<Rasterizer>(*ctx, *sched);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "osop: warning: %s; VSD will be skipped\n", e.what());
  }
  return eval::evaluate(dataset, ests, o, raster.get());
}

nlohmann::json eval_json(const eval::EvalResult& r) {
  nlohmann::json j;
  j["targets"] = r.targets;
  j["estimates_considered"] = r.estimates_considered;
  for (const auto& m : r.metrics) {
    j["AR_" + m.name] = m.ar;
    j["recalls_" + m.name] = m.recalls;
    for (const auto& [obj, a] : m.ar_per_object) j["per_object"][std::to_string(obj)]["AR_" + m.name] = a;
  }
  j["AR"] = r.ar;
  j["AR_note"] = r.vsd_note.empty() ? "mean of AR_VSD, AR_MSSD and AR_MSPD" : "mean of AR_MSSD and AR_MSPD; " + r.vsd_note;
  j["add_s_correct"] = r.add_correct;
  for (const auto& [obj, c] : r.add_per_object) j["per_object"][std::to_string(obj)]["add_s_correct"] = {c.first, c.second};
  j["mean_time_s"] = r.mean_time_s;
  if (r.has_detection)
    j["detection"] = {{"precision", r.detection.precision}, {"recall", r.detection.recall},
                      {"f1", r.detection.best_f1}, {"threshold", r.detection.threshold},
                      {"max_recall", r.detection.max_recall}, {"gt", r.detection.gt_count},
                      {"detections", r.detection.detection_count}};
  return j;
}

namespace {
void print_text(const eval::EvalResult& r, double visib_gt_min) {
  std::printf("targets %d, estimates considered %d (visib_gt_min %g)\n", r.targets, r.estimates_considered, visib_gt_min);
  for (const auto& m : r.metrics) std::printf("AR_%s  %.6f\n", m.name.c_str(), m.ar);
  if (r.vsd_note.empty())
    std::printf("AR      %.6f  (mean of AR_VSD, AR_MSSD and AR_MSPD)\n", r.ar);
  else
    std::printf("AR      %.6f  (mean of AR_MSSD and AR_MSPD)\n%s\n", r.ar, r.vsd_note.c_str());
  std::printf("ADD(-S)@0.1d  %d / %d correct (%.4f)\n", r.add_correct, r.targets, r.targets ? double(r.add_correct) / r.targets : 0.0);
  std::printf("%6s", "obj");
  for (const auto& m : r.metrics) std::printf(" %9s", ("AR_" + m.name).c_str());
  std::printf(" %14s\n", "ADD(-S)@0.1d");
  for (const auto& [obj, c] : r.add_per_object) {
    std::printf("%6d", obj);
    for (const auto& m : r.metrics) std::printf(" %9.4f", m.ar_per_object.at(obj));
    std::printf(" %7d / %-5d\n", c.first, c.second);
  }
  if (r.mean_time_s >= 0) std::printf("mean time per image %.3f s\n", r.mean_time_s);
  if (r.has_detection)
    std::printf("2D detection (IoU >= 0.5, %d GT boxes, %d detections): precision %.4f, recall %.4f, "
                "F1 %.4f at score >= %.4f; best recall %.4f\n",
                r.detection.gt_count, r.detection.detection_count, r.detection.precision, r.detection.recall, r.detection.best_f1,
                r.detection.threshold, r.detection.max_recall);
}
}  // namespace

int cmd_eval(const EvalArgs& a) {
  const eval::EvalResult r = evaluate_results(a.dataset, a.results, a.options);
  if (a.json)
    std::printf("%s\n", eval_json(r).dump(2).c_str());
  else
    print_text(r, a.options.visib_gt_min);
  return 0;
}

}  // namespace osop::cli
