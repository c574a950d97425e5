// osop eval-stages: per-stage held-out metrics on a BOP split (see eval_stages.cpp).
#pragma once

#include <string>
#include <vector>

#include "estimate_commands.hpp"

namespace osop::cli {

struct EvalStagesArgs {
  std::string dataset, split = "test", targets, weights, cache = "osop-cache";
  std::vector<int> objects;
  int views = 642, inplane = 12;
  int max_targets = 0;
};
int cmd_eval_stages(const EvalStagesArgs& a);

}  // namespace osop::cli
