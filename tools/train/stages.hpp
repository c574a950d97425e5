// The training stages of osop-train: what each one optimises, on which data, and how it
// is checkpointed. Order: backbone (then frozen), then stage 1, 2 and 3 on its features.
//   backbone  dense cross-view correspondence: every foreground cell of the object crop
//             must pick, among all cells of the template (0-25 degrees away), the one that
//             shows the same 3D point (InfoNCE on Pearson correlations, both directions,
//             all three levels) — a learned replacement for the paper's ImageNet features;
//   stage1    Dice loss of the segmentation of the target in 128x128 scenes, conditioned
//             on the target's descriptor grid;
//   stage1m   the same on the frozen pretrained MobileNetV2's features (image and
//             descriptor templates alike): needs no backbone stage;
//   stage2    the paper's triplet loss, 1 - s+ / (s- + m), m = the anchor-puller angle,
//             plus (weight --ranking-weight) a ranking term among 32 templates of one object;
//   stage2m   stage 2 on the pretrained cells: a per-cell head (models.hpp CellHead) trained
//             so that a crop framed as stage 1 frames it, background in or masked, ranks
//             the bank's templates of its object within 15 degrees first (multi-positive
//             InfoNCE against every template of the object; data: box-framed pairs);
//   stage3    Dice on the patch mask + cross-entropy of the u and v bins of the template
//             pixel showing the closest 3D point (rejected beyond 3 % of the diameter).
#pragma once

#include <string>
#include <vector>

#include "train/data.hpp"
#include "train/models.hpp"

namespace osop::train {

struct Datasets {
  PairSet pairs, val_pairs;
  PairSet cell_pairs, val_cell_pairs;  // box-framed (data.hpp PairOptions): stage2m
  SceneSet scenes, val_scenes;
  TemplateSet templates;
  torch::Tensor diameters;  // f32 per object, mm
  std::string run_dir;      // where derived caches (stage2m's template cells) are kept
};

struct FitOptions {
  std::string run_dir;
  std::string stage;
  int steps = 0;             // total steps of this stage (resumed runs continue towards it)
  double minutes = 1e9;      // wall-time limit of this invocation
  double checkpoint_minutes = 3;
  int batch = 0;             // 0: the stage's default
  double lr = 1e-3;
  int eval_every = 250;
  double ranking_weight = 1.0;  // stage 2: weight of the ranking term beside the triplet loss
  double backbone_lr_scale = 0.1;  // stage 1: learning rate of its backbone copy / the head's (0: frozen)
  // stage1m: fine-tune its extractor copy's blocks from this one to the last level tap (12)
  // at backbone_lr_scale x lr; -1: the extractor stays frozen (the shipped run).
  int tune_from_block = -1;
  int phase = 1;                   // a later phase restarts the schedule from an earlier phase's checkpoint
};

// The networks of a run, loaded from its checkpoints where they exist.
struct Networks {
  Backbone backbone;
  Stage1 stage1;
  Stage2 stage2;
  Stage3 stage3;
  // Stage 1 on the pretrained extractor ("stage1m", with its own copy of it once
  // own_extractor is called), and that extractor (frozen; loaded from --pretrained when the
  // file exists; stage 2's cells).
  Stage1 stage1m = Stage1(nets::Stage1Features::Pretrained);
  MobileNetV2 mnv2{nullptr};
  std::string pretrained_path;  // its weights file (stage2m computes cells with the engine)
  CellHead cell_head;  // stage 2 on the pretrained cells ("stage2m")
};

// Trains one stage until `steps` (resuming from its checkpoint); returns the steps done.
int fit(Networks& nets, Datasets& data, const FitOptions& o);
// Loads every stage checkpoint present in the run folder into `nets`.
void load_checkpoints(Networks& nets, const std::string& run_dir);
// Held-out metrics of a stage on the validation sets (printed and returned as "k=v ...").
std::string evaluate(Networks& nets, Datasets& data, const std::string& stage);
// Stage 1's extractor (stage1m): its own copy of the pretrained MobileNetV2 where it has
// one, else the pretrained network itself.
MobileNetV2Impl& stage1m_extractor(Networks& nets);

}  // namespace osop::train
