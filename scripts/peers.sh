#!/usr/bin/env bash
# The classical peers beside osop (docs/results.md, "osop and its one-shot peers"): OpenCV's
# LINE-MOD and PPF through osop-peers on the same inputs as scripts/results.sh — the LM-O
# dev subset (real RGB: LINE-MOD colour gradients only; its one real RGB-D frame: both
# peers) and the synthetic RGB-D scenes of the LM-O models — scored by osop eval. Run
# scripts/results.sh OUT first (it renders OUT/synth_lmo and lists the RGB-D frame's
# targets). Resumable; LINE-MOD template caches in OUT/linemod-cache.
#   scripts/peers.sh [OUT]      (default OUT=results-run)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-results-run}
PEERS=build/tools/osop-peers
OSOP=build/tools/osop
LMO=${OSOP_LMO:-../shared/data/lmo}
[ -d "$OUT/synth_lmo" ] && [ -f "$OUT/lmo_rgbd_targets.json" ] ||
  { echo "peers.sh: run scripts/results.sh $OUT first (it renders $OUT/synth_lmo)"; exit 1; }

score() {  # name dataset [--targets F]
  local name=$1 data=$2; shift 2
  $OSOP eval --dataset "$data" --results "$OUT/$name.csv" --detections "$OUT/$name.csv.detections.json" "$@" > "$OUT/$name.eval.txt"
  echo "== $name"; cat "$OUT/$name.eval.txt"
}
RGBD=(--targets "$OUT/lmo_rgbd_targets.json")
$PEERS linemod --dataset "$LMO" --out "$OUT/peer_lmo_linemod_rgb.csv"
score peer_lmo_linemod_rgb "$LMO"
$PEERS linemod --dataset "$OUT/synth_lmo" --depth --out "$OUT/peer_synth_linemod_rgbd.csv"
score peer_synth_linemod_rgbd "$OUT/synth_lmo"
$PEERS ppf --dataset "$OUT/synth_lmo" --out "$OUT/peer_synth_ppf.csv"
score peer_synth_ppf "$OUT/synth_lmo"
$PEERS linemod --dataset "$LMO" --depth "${RGBD[@]}" --out "$OUT/peer_lmo_rgbd_linemod.csv"
score peer_lmo_rgbd_linemod "$LMO" "${RGBD[@]}"
$PEERS ppf --dataset "$LMO" "${RGBD[@]}" --out "$OUT/peer_lmo_rgbd_ppf.csv"
score peer_lmo_rgbd_ppf "$LMO" "${RGBD[@]}"
