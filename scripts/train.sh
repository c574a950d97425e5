#!/usr/bin/env bash
# Trains osop's networks from scratch to assets/weights/osop.safetensors (see
# assets/weights/REPORT.md). Resumable: every step continues from the run folder's data and
# checkpoints, so rerun the same command after an interruption.
#   needs: cmake -S . -B build -DOSOP_BUILD_TRAINER=ON && cmake --build build -j2
set -euo pipefail
cd "$(dirname "$0")/.."
RUN=${RUN:-train-run}
T=build/tools/osop-train
DATA=(--pairs 32000 --scenes 16000)
$T data --run "$RUN" "${DATA[@]}"
$T fit --run "$RUN" "${DATA[@]}" --stage backbone --steps 6000
# Stage 1 in two phases: the head on a frozen copy of the backbone, then the copy
# fine-tuned with it (held-out IoU 0.39 -> 0.48; docs/networks.md).
$T fit --run "$RUN" "${DATA[@]}" --stage stage1 --steps 4000 --backbone-lr-scale 0
$T fit --run "$RUN" "${DATA[@]}" --stage stage1 --steps 3000 --phase 2 --lr 5e-4 --backbone-lr-scale 0.2
# Stage 2: 3,000 steps of the paper's triplet loss, then 3,000 more with the ranking term
# (block top-1 within 30 deg 0.36 -> 0.42; on LM-O synthetic scenes the share of best
# templates under 15 deg went from 6 % to 20 %).
$T fit --run "$RUN" "${DATA[@]}" --stage stage2 --steps 3000 --ranking-weight 0
$T fit --run "$RUN" "${DATA[@]}" --stage stage2 --steps 6000 --ranking-weight 1
$T fit --run "$RUN" "${DATA[@]}" --stage stage3 --steps 6000
$T eval --run "$RUN" "${DATA[@]}"
$T export --run "$RUN" --out assets/weights/osop.safetensors

# Stage 1 on the pretrained MobileNetV2 (assets/pretrained; the paper's F_FE, frozen): its
# own small run folder (it needs only scenes and the descriptor templates), then merged
# into the weights file beside the networks above, with its parity pair.
RUN1M=${RUN1M:-train-run-stage1m}
DATA1M=(--pairs 256 --val-pairs 256 --scenes 12000 --val-scenes 512)
$T data --run "$RUN1M" "${DATA1M[@]}"
$T fit --run "$RUN1M" "${DATA1M[@]}" --stage stage1m --steps 6000 --eval-every 1500
$T export-stage1m --run "$RUN1M" --into assets/weights/osop.safetensors --parity assets/weights/parity_stage1m.safetensors
