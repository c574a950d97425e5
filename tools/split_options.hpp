// The command-line options of a run over a BOP split (bop::SplitRunOptions), shared by
// `osop run-bop` and `osop-peers` so that both take the same flags with the same meaning.
#pragma once

#include <CLI/CLI.hpp>

#include "io/bop_split.hpp"

namespace osop::cli {

inline void add_split_options(CLI::App* c, bop::SplitRunOptions& o) {
  c->add_option("--dataset", o.dataset, "BOP dataset folder")->required();
  c->add_option("--split", o.split, "split folder")->capture_default_str();
  c->add_option("--targets", o.targets, "targets JSON (default: DATASET/test_targets_bop19.json)");
  c->add_option("--out", o.out, "results CSV to write (resumable)")->required();
  c->add_option("--objects", o.objects, "only these object ids");
  c->add_option("--max-images", o.max_images, "stop after this many images (default: all)")->check(CLI::Range(1, 1 << 30));
}

}  // namespace osop::cli
