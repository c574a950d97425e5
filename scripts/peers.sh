#!/usr/bin/env bash
# The classical peers beside osop (docs/results.md, "osop and its one-shot peers"): OpenCV's
# LINE-MOD and PPF through osop-peers on the same inputs as scripts/results.sh — the LM-O
# dev subset (real RGB: LINE-MOD colour gradients only) and the synthetic RGB-D scenes of
# the LM-O models — scored by osop eval. Run scripts/results.sh first (it renders the
# synthetic scenes and osop's own rows). Resumable; template caches in OUT/linemod-cache.
#   scripts/peers.sh [OUT]      (default OUT=results-run)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-results-run}
PEERS=build/tools/osop-peers
OSOP=build/tools/osop
LMO=${OSOP_LMO:-../shared/data/lmo}
[ -d "$OUT/synth_lmo" ] || { echo "peers.sh: run scripts/results.sh $OUT first (it renders $OUT/synth_lmo)"; exit 1; }

score() {  # name dataset
  $OSOP eval --dataset "$2" --results "$OUT/$1.csv" --detections "$OUT/$1.csv.detections.json" > "$OUT/$1.eval.txt"
  echo "== $1"; cat "$OUT/$1.eval.txt"
}
$PEERS linemod --dataset "$LMO" --out "$OUT/peer_lmo_linemod_rgb.csv"
score peer_lmo_linemod_rgb "$LMO"
$PEERS linemod --dataset "$OUT/synth_lmo" --depth --out "$OUT/peer_synth_linemod_rgbd.csv"
score peer_synth_linemod_rgbd "$OUT/synth_lmo"
$PEERS ppf --dataset "$OUT/synth_lmo" --out "$OUT/peer_synth_ppf.csv"
score peer_synth_ppf "$OUT/synth_lmo"
