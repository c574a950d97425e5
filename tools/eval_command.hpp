// osop eval: BOP19 scores of a results CSV on a BOP split, as the BOP toolkit computes them.
// The JSON form is shared with the Python module's osop.eval_bop, so both print the same numbers.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "eval/bop_eval.hpp"

namespace osop::cli {

struct EvalArgs {
  std::string dataset, results;
  eval::EvalOptions options;  // split, targets, visib_gt_min, detections
  bool json = false;
};

// Scores the results (VSD needs a Vulkan device to render model depth; without one it is
// skipped with a warning on stderr and AR is the mean of the other two).
eval::EvalResult evaluate_results(const std::string& dataset, const std::string& results, const eval::EvalOptions& o);
// The scores as `osop eval --json` prints them.
nlohmann::json eval_json(const eval::EvalResult& r);
int cmd_eval(const EvalArgs& a);

}  // namespace osop::cli
