#!/usr/bin/env bash
# Reproduces docs/results.md: osop on the LM-O dev subset (real RGB, one real RGB-D frame)
# and on synthetic RGB-D scenes of the LM-O models, scored by osop eval (= BOP toolkit).
#   scripts/results.sh [OUT]      (default OUT=results-run; resumable, every step caches)
# Since session 13 stage 1 sees the whole image for RGB by default: the RGB rows of the
# sessions before it were made at --stage1-scale 0.5 (OSOP_STAGE1_SCALE=0.5 adds that to
# every run below). Since session 14 RGB adds a second stage-1 pass at half the image, fused
# by the maximum; the rows before it had none (OSOP_STAGE1_SECOND=0 adds
# --stage1-second-scale 0 to every run below). Since session 23 each instance is cropped again where its pose puts
# the model (--reframe, auto): the rows before the session-23 block pin --reframe 0 (RF). Since
# session 37 each final RGB pose is refined on the image (--contour-refine 3): the rows before the
# session-37 block pin it off (CR). Since session 38 an RGB instance's hypotheses are each
# finished and the one whose silhouette best splits the image's colours is chosen (--rgb-verify
# region): the rows before the session-38 block pin --rgb-verify alignment (VF), where a row
# asks for no other.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-results-run}
OSOP=build/tools/osop
LMO=${OSOP_LMO:-../shared/data/lmo}
mkdir -p "$OUT"
# 1,944 templates per object (the paper: 92K; see docs/results.md), the crop as it is: since
# session 22 the default --query-rotations 0 (auto) would turn 12-in-plane crops 3 times.
TPL=(--views 162 --inplane 12 --query-rotations 1)
CACHE=(--cache "$OUT/cache")
RF=(--reframe 0)
CR=(--contour-refine 0)
VF=(--rgb-verify alignment)

# Synthetic RGB-D scenes of the LM-O models (rendered by osop, photo backgrounds).
if [ ! -d "$OUT/synth_lmo" ]; then
  $OSOP synth --models "$LMO/models" --out "$OUT/synth_lmo" --scenes 1 --images 20 --objects 4 \
    --backgrounds /usr/share/backgrounds --seed 3
  # The same model files as LM-O's (synth rewrites them): one onboarding cache serves both.
  for f in "$LMO"/models/obj_*.ply; do ln -sf "$(realpath "$f")" "$OUT/synth_lmo/models/"; done
fi

run() {  # name dataset extra-args...   (TARGETS=file: only those targets)
  local name=$1 data=$2; shift 2
  local T=(); [ -n "${TARGETS:-}" ] && T=(--targets "$TARGETS")
  local S=(); [ -n "${OSOP_STAGE1_SCALE:-}" ] && S=(--stage1-scale "$OSOP_STAGE1_SCALE")
  [ -n "${OSOP_STAGE1_SECOND:-}" ] && S+=(--stage1-second-scale "$OSOP_STAGE1_SECOND")
  local V=("${VF[@]}") x
  for x in "$@"; do if [ "$x" = --rgb-verify ]; then V=(); fi; done  # a row's own --rgb-verify wins
  $OSOP run-bop --dataset "$data" --out "$OUT/$name.csv" "${CACHE[@]}" "${TPL[@]}" "${RF[@]}" "${CR[@]}" "${V[@]}" "${T[@]}" "${S[@]}" "$@"
  $OSOP eval --dataset "$data" --results "$OUT/$name.csv" --detections "$OUT/$name.csv.detections.json" "${T[@]}" > "$OUT/$name.eval.txt"
  $OSOP eval --dataset "$data" --results "$OUT/$name.csv" --json "${T[@]}" > "$OUT/$name.eval.json"
  echo "== $name"; cat "$OUT/$name.eval.txt"
}
run lmo_rgb_pnp "$LMO"
run lmo_rgb_pnp_hyp5 "$LMO" --hypotheses 5
run lmo_rgb_pnp_trained "$LMO" --stage2 trained   # osop's own trained stage 2 instead of the pretrained cells
run lmo_rgb_pnp_scratch_stage1 "$LMO" --stage1 scratch  # the from-scratch stage 1 instead of the pretrained-feature one

# The subset's one real RGB-D frame: the targets of the images that have a depth map.
python3 - "$LMO" "$OUT/lmo_rgbd_targets.json" <<'PY'
import json, os, sys
root, out = sys.argv[1], sys.argv[2]
t = json.load(open(os.path.join(root, "test_targets_bop19.json")))
keep = [x for x in t if os.path.exists(os.path.join(root, "test", "%06d" % x["scene_id"], "depth", "%06d.png" % x["im_id"]))]
json.dump(keep, open(out, "w"))
PY
TARGETS="$OUT/lmo_rgbd_targets.json" run lmo_rgbd_kabsch "$LMO" --depth
TARGETS="$OUT/lmo_rgbd_targets.json" run lmo_rgbd_kabsch_hyp5_icp "$LMO" --depth --hypotheses 5 --icp
TARGETS="$OUT/lmo_rgbd_targets.json" run lmo_rgbd_kabsch_hyp25_icp "$LMO" --depth --hypotheses 25 --icp
run synth_rgbd_kabsch "$OUT/synth_lmo" --depth
run synth_rgbd_kabsch_hyp5 "$OUT/synth_lmo" --depth --hypotheses 5
run synth_rgbd_kabsch_hyp5_icp "$OUT/synth_lmo" --depth --hypotheses 5 --icp
run synth_rgbd_kabsch_hyp25_icp "$OUT/synth_lmo" --depth --hypotheses 25 --icp  # the end-to-end test's configuration

# Held-out stage metrics (GT-fed), real LM-O and synthetic; then textured renders of six
# YCB training objects (the evidence stage 2's default was chosen on, docs/networks.md).
$OSOP eval-stages "${RF[@]}" --dataset "$LMO" "${CACHE[@]}" "${TPL[@]}" | tee "$OUT/stages_lmo.txt"
# Session 15: the same with stage 1's whole-image pass alone (session 13's default), to see
# per stage what the second pass does on real photos (docs/results.md, session 15).
$OSOP eval-stages "${RF[@]}" --dataset "$LMO" "${CACHE[@]}" "${TPL[@]}" --stage1-second-scale 0 | tee "$OUT/stages_lmo_one_pass.txt"
$OSOP eval-stages "${RF[@]}" --dataset "$OUT/synth_lmo" "${CACHE[@]}" "${TPL[@]}" | tee "$OUT/stages_synth.txt"
if [ ! -d "$OUT/synth_ycb" ]; then
  mkdir -p "$OUT/ycb6"
  for o in 011_banana 037_scissors 050_medium_clamp 072-c_toy_airplane 033_spatula 051_large_clamp; do
    mkdir -p "$OUT/ycb6/$o" && cp ../shared/data/ycb/$o/* "$OUT/ycb6/$o/"
  done
  $OSOP synth --models "$OUT/ycb6" --out "$OUT/synth_ycb" --scenes 1 --images 15 --objects 3 --units m --seed 3
fi
$OSOP eval-stages "${RF[@]}" --dataset "$OUT/synth_ycb" --from-source --source-units m --cache "$OUT/cache_ycb" "${TPL[@]}" | tee "$OUT/stages_ycb.txt"

# Stage 1's selection evidence: synthetic scenes of the three YCB objects the trainer held
# out (028_skillet_lid, 044_flat_screwdriver, 062_dice; never trained on), per stage 1.
if [ ! -d "$OUT/synth_ycb_heldout" ]; then
  for o in 028_skillet_lid 044_flat_screwdriver 062_dice; do
    mkdir -p "$OUT/ycb_heldout/$o" && cp ../shared/data/ycb/$o/* "$OUT/ycb_heldout/$o/"
  done
  $OSOP synth --models "$OUT/ycb_heldout" --out "$OUT/synth_ycb_heldout" --scenes 1 --images 20 --objects 3 --units m --seed 5 \
    --backgrounds /usr/share/backgrounds
fi
for s1 in pretrained scratch; do
  $OSOP eval-stages "${RF[@]}" --dataset "$OUT/synth_ycb_heldout" --from-source --source-units m --cache "$OUT/cache_ycb_heldout" "${TPL[@]}" \
    --stage1 $s1 | tee "$OUT/stages_ycb_heldout_$s1.txt"
done

# Session 6's comparison (RGB hypotheses ranked with the silhouette, two crop sizes; the
# retrained stage 1 of assets/weights/REPORT.md is compared by passing its weights with
# --weights): 80 renders of the same three held-out objects, per stage and end to end (RGB).
if [ ! -d "$OUT/synth_ycb_heldout80" ]; then
  $OSOP synth --models "$OUT/ycb_heldout" --out "$OUT/synth_ycb_heldout80" --scenes 4 --images 20 --objects 3 --units m --seed 11 \
    --backgrounds /usr/share/backgrounds
fi
HO=(--from-source --source-units m --cache "$OUT/cache_ycb_heldout80")
$OSOP eval-stages "${RF[@]}" --dataset "$OUT/synth_ycb_heldout80" "${HO[@]}" "${TPL[@]}" | tee "$OUT/stages_ycb_heldout80.txt"
CACHE=("${HO[@]}")
run ycb_heldout80_rgb_pnp "$OUT/synth_ycb_heldout80"
run ycb_heldout80_rgb_pnp_hyp5 "$OUT/synth_ycb_heldout80" --hypotheses 5
run ycb_heldout80_rgb_pnp_hyp5_inliers "$OUT/synth_ycb_heldout80" --hypotheses 5 --rgb-verify inliers
run ycb_heldout80_rgb_pnp_crops "$OUT/synth_ycb_heldout80" --crop-scales 1,1.3

# Session 8's choice (template-masked cells, the template pose; docs/results.md): both
# held-out sets (80 images above, 160 more with seed 13), then LM-O once per configuration.
if [ ! -d "$OUT/synth_ycb_heldout160" ]; then
  $OSOP synth --models "$OUT/ycb_heldout" --out "$OUT/synth_ycb_heldout160" --scenes 8 --images 20 --objects 3 --units m --seed 13 \
    --backgrounds /usr/share/backgrounds
fi
if [ ! -d "$OUT/synth_ycb_heldout80fx" ]; then  # a camera's look and more occlusion
  $OSOP synth --models "$OUT/ycb_heldout" --out "$OUT/synth_ycb_heldout80fx" --scenes 4 --images 20 --objects 5 --units m --seed 17 \
    --backgrounds /usr/share/backgrounds --camera-effects
fi
for w in none template; do
  for ho in 80 80fx; do
    $OSOP eval-stages "${RF[@]}" --dataset "$OUT/synth_ycb_heldout$ho" "${HO[@]}" "${TPL[@]}" --cells-weight $w | tee "$OUT/stages_ycb_heldout${ho}_$w.txt"
  done
done
for ho in 80 160 80fx; do
  run ycb_heldout${ho}_s7 "$OUT/synth_ycb_heldout$ho" --cells-weight none --rgb-pose matches
  run ycb_heldout${ho}_weighted "$OUT/synth_ycb_heldout$ho" --cells-weight template --rgb-pose matches
  run ycb_heldout${ho}_template_pose "$OUT/synth_ycb_heldout$ho" --cells-weight none --rgb-pose template
  run ycb_heldout${ho}_default "$OUT/synth_ycb_heldout$ho"
  run ycb_heldout${ho}_guided "$OUT/synth_ycb_heldout$ho" --cells-weight template --rgb-pose guided
done
CACHE=(--cache "$OUT/cache")
for w in none template; do
  $OSOP eval-stages "${RF[@]}" --dataset "$LMO" "${CACHE[@]}" "${TPL[@]}" --cells-weight $w | tee "$OUT/stages_lmo_$w.txt"
done
run lmo_rgb_s7 "$LMO" --cells-weight none --rgb-pose matches
run lmo_rgb_weighted "$LMO" --cells-weight template --rgb-pose matches
run lmo_rgb_template_pose "$LMO" --cells-weight none --rgb-pose template

# Session 9: 23,112 templates per object (642 views x 36 in-plane, the paper's in-plane
# step of 10 deg) against session 8's 1,944, on the three held-out sets, then LM-O once per
# configuration (docs/results.md).
TPL=(--views 642 --inplane 36)
CACHE=(--from-source --source-units m --cache "$OUT/cache_ycb_heldout_642x36")
for ho in 80 160 80fx; do
  run ycb_heldout${ho}_642x36_default "$OUT/synth_ycb_heldout$ho"
  run ycb_heldout${ho}_642x36_matches "$OUT/synth_ycb_heldout$ho" --rgb-pose matches
done
CACHE=(--cache "$OUT/cache_642x36")
run lmo_rgb_642x36_default "$LMO"
run lmo_rgb_642x36_matches "$LMO" --rgb-pose matches

# Session 11: template-pose estimates scored (stage 1 x similarity; the session-9 block above
# now gives the scored rows), int8 cells; the 64^2 cell input measured against the default
# on the held-out sets, and where LM-O's errors lie.
CACHE=(--from-source --source-units m --cache "$OUT/cache_ycb_heldout_642x36_in64")
for ho in 80 160 80fx; do
  run ycb_heldout${ho}_642x36_in64 "$OUT/synth_ycb_heldout$ho" --cells-input 64
done
python3 scripts/pose_errors.py "$LMO" "$OUT/lmo_rgb_642x36_default.csv" | tee "$OUT/lmo_rgb_642x36_default.errors.txt"

# Session 13: which instance wins (scores studied offline from one --max-instances 8 run,
# scripts/rescore.py), and stage 1's input size; held-out first, then LM-O once
# (docs/results.md). The whole-image stage 1 for RGB is the default since this session, so
# the 0.5 rows name their scale.
CACHE=(--from-source --source-units m --cache "$OUT/cache_ycb_heldout_642x36")
for ho in 80 160 80fx; do
  run ycb_heldout${ho}_642x36_s05_mi8 "$OUT/synth_ycb_heldout$ho" --stage1-scale 0.5 --stage1-second-scale 0 --max-instances 8
  for v in "s1*sim 3 default" "sim 3 sim" "math.sqrt(s1)*sim 3 sqrt" "s1*sim 8 mi8" "sim 8 mi8_sim"; do
    read -r f k tag <<< "$v"
    python3 scripts/rescore.py "$OUT/ycb_heldout${ho}_642x36_s05_mi8.csv" "$OUT/ycb_heldout${ho}_642x36_s05_$tag" "$f" "$k"
    $OSOP eval --dataset "$OUT/synth_ycb_heldout$ho" --results "$OUT/ycb_heldout${ho}_642x36_s05_$tag.csv" \
      --detections "$OUT/ycb_heldout${ho}_642x36_s05_$tag.csv.detections.json" | tee "$OUT/ycb_heldout${ho}_642x36_s05_$tag.eval.txt"
  done
  run ycb_heldout${ho}_642x36_s075 "$OUT/synth_ycb_heldout$ho" --stage1-scale 0.75 --stage1-second-scale 0
  run ycb_heldout${ho}_642x36_s1 "$OUT/synth_ycb_heldout$ho" --stage1-second-scale 0
done
CACHE=(--cache "$OUT/cache_642x36")
run lmo_rgb_642x36_s05_mi8 "$LMO" --stage1-scale 0.5 --stage1-second-scale 0 --max-instances 8
python3 scripts/rescore.py "$OUT/lmo_rgb_642x36_s05_mi8.csv" "$OUT/lmo_rgb_642x36_s05" "s1*sim" 3
$OSOP eval --dataset "$LMO" --results "$OUT/lmo_rgb_642x36_s05.csv" --detections "$OUT/lmo_rgb_642x36_s05.csv.detections.json" | tee "$OUT/lmo_rgb_642x36_s05.eval.txt"
run lmo_rgb_642x36_s1 "$LMO" --stage1-second-scale 0

# Session 14: stage 1 at two scales for RGB (the whole image and half of it, the maps fused
# by max, mean, or max with instances seeded by the whole-image pass only); held-out first,
# then LM-O once for max (the held-out choice, the default since) and for grow.
CACHE=(--from-source --source-units m --cache "$OUT/cache_ycb_heldout_642x36")
for ho in 80 160 80fx; do
  for f in max mean grow; do
    run ycb_heldout${ho}_642x36_two_$f "$OUT/synth_ycb_heldout$ho" --stage1-second-scale 0.5 --stage1-fuse $f
  done
done
CACHE=(--cache "$OUT/cache_642x36")
run lmo_rgb_642x36_two_max "$LMO"
run lmo_rgb_642x36_two_grow "$LMO" --stage1-fuse grow
run lmo_rgb_642x36_two_max_pnp_h25 "$LMO" --rgb-pose matches --hypotheses 25

# Session 14: a cluttered held-out set (the 3 held-out objects among 9 seen YCB objects, 8
# objects per image; targets the held-out objects only), to ask whether clutter explains
# why LM-O ranks one stage-1 pass above two while the renders rank them the other way.
if [ ! -d "$OUT/synth_clutter80" ]; then
  for o in 028_skillet_lid 044_flat_screwdriver 062_dice; do  # sorted first: object ids 1-3, as in ycb_heldout
    mkdir -p "$OUT/ycb_clutter/0_$o" && cp ../shared/data/ycb/$o/* "$OUT/ycb_clutter/0_$o/"
  done
  for o in 011_banana 013_apple 017_orange 037_scissors 050_medium_clamp 056_tennis_ball 061_foam_brick \
           070-b_colored_wood_blocks 077_rubiks_cube; do
    mkdir -p "$OUT/ycb_clutter/1_$o" && cp ../shared/data/ycb/$o/* "$OUT/ycb_clutter/1_$o/"
  done
  $OSOP synth --models "$OUT/ycb_clutter" --out "$OUT/synth_clutter80" --scenes 4 --images 20 --objects 8 --units m --seed 19 \
    --backgrounds /usr/share/backgrounds
  python3 -c "import json, sys; t = json.load(open(sys.argv[1])); json.dump([x for x in t if x['obj_id'] <= 3], open(sys.argv[2], 'w'))" \
    "$OUT/synth_clutter80/test_targets_bop19.json" "$OUT/synth_clutter80/targets_heldout.json"
fi
CACHE=(--from-source --source-units m --cache "$OUT/cache_ycb_heldout_642x36")
TARGETS="$OUT/synth_clutter80/targets_heldout.json" run ycb_clutter80_642x36_one "$OUT/synth_clutter80" --stage1-second-scale 0
TARGETS="$OUT/synth_clutter80/targets_heldout.json" run ycb_clutter80_642x36_two_max "$OUT/synth_clutter80"
TARGETS="$OUT/synth_clutter80/targets_heldout.json" run ycb_clutter80_642x36_two_grow "$OUT/synth_clutter80" --stage1-fuse grow

# Session 15: --stage1-fuse frame (max finds the instances, the whole-image pass frames and
# masks each), the candidate the per-stage LM-O figures point to; held-out 80 first (behind
# max by 0.040 there, so not adopted and the other two sets not run), then LM-O once.
CACHE=(--from-source --source-units m --cache "$OUT/cache_ycb_heldout_642x36")
run ycb_heldout80_642x36_two_frame "$OUT/synth_ycb_heldout80" --stage1-fuse frame
CACHE=(--cache "$OUT/cache_642x36")
run lmo_rgb_642x36_two_frame "$LMO" --stage1-fuse frame

# Session 21: stage 2 on turned crops (--query-rotations 6) over a bank of 2,562 views x 6
# in-plane rotations, which answers as the paper's 2,562 x 36: the driller's onboarding,
# stage 2 on real GT crops (the driller against its full 92,232-template bank, then all
# eight objects), and the held-out 80 renders end to end against the 642 x 36 rows above.
/usr/bin/time -v $OSOP onboard "$LMO/models/obj_000008.ply" --views 2562 --inplane 6 --out "$OUT/driller_2562x6" 2>&1 | tail -25
for q in 1 6; do
  $OSOP eval-stages "${RF[@]}" --dataset "$LMO" --objects 8 --views 2562 --inplane 6 --query-rotations $q --cache "$OUT/cache_2562x6" --no-floors \
    | tee "$OUT/stages_lmo_driller_2562x6_q$q.txt"
done
$OSOP eval-stages "${RF[@]}" --dataset "$LMO" --objects 8 --views 2562 --inplane 36 --cache "$OUT/cache_2562x36" --no-floors | tee "$OUT/stages_lmo_driller_2562x36.txt"
$OSOP eval-stages "${RF[@]}" --dataset "$LMO" --views 2562 --inplane 6 --query-rotations 6 --cache "$OUT/cache_2562x6" --no-floors | tee "$OUT/stages_lmo_2562x6_q6.txt"
TPL=(--views 2562 --inplane 6)
CACHE=(--from-source --source-units m --cache "$OUT/cache_ycb_heldout_2562x6")
run ycb_heldout80_2562x6_q6 "$OUT/synth_ycb_heldout80" --query-rotations 6

# Session 22: the paper-scale default (2,562 x 6 templates answered through 6 turned crops,
# what the rows above call 2562x6_q6, is now what a run with no bank option gets) against the default it
# replaced (642 x 12 = 7,704 templates, the crop as it is) on the three held-out sets; and
# where a fresh onboarding's time goes (osop onboard prints its parts).
TPL=(--views 642 --inplane 12 --query-rotations 1)
CACHE=(--from-source --source-units m --cache "$OUT/cache_ycb_heldout_642x12")
for ho in 80 160 80fx; do run ycb_heldout${ho}_642x12 "$OUT/synth_ycb_heldout$ho"; done
TPL=()
CACHE=(--from-source --source-units m --cache "$OUT/cache_ycb_heldout_2562x6")
for ho in 80 160 80fx; do run ycb_heldout${ho}_2562x6_default "$OUT/synth_ycb_heldout$ho"; done
/usr/bin/time -v $OSOP onboard "$LMO/models/obj_000008.ply" --out "$OUT/driller_default" --force 2>&1 | tail -25
# The third stage-1 pass (--stage1-third-scale 0.25) on the three held-out sets at the default
# bank, then LM-O once (not adopted: docs/results.md, session 22).
for ho in 80 160 80fx; do run ycb_heldout${ho}_third25 "$OUT/synth_ycb_heldout$ho" --stage1-third-scale 0.25; done
CACHE=(--cache "$OUT/cache_2562x6")  # eval-stages' caches of the session-21 block
run lmo_rgb_default "$LMO"
run lmo_rgb_third25 "$LMO" --stage1-third-scale 0.25

# Session 23: each instance cropped again where its pose puts the model (--reframe 1; auto,
# the default now, is one round except where depth verifies several hypotheses or ICP) on
# the three held-out sets (RGB) and the 80 and 160 sets (RGB-D), then LM-O once; a crowded
# held-out set (10 objects an image, the 3 held-out objects among 9 training-object
# distractors) as a proxy for LM-O's clutter.
RF=()
CACHE=(--from-source --source-units m --cache "$OUT/cache_ycb_heldout_2562x6")
for ho in 80 160 80fx; do run ycb_heldout${ho}_reframe1 "$OUT/synth_ycb_heldout$ho" --reframe 1; done
for ho in 80 160; do
  run ycb_heldout${ho}_rgbd_reframe0 "$OUT/synth_ycb_heldout$ho" --depth --reframe 0
  run ycb_heldout${ho}_rgbd_reframe1 "$OUT/synth_ycb_heldout$ho" --depth --reframe 1
done
for rf in 0 1; do run ycb_heldout80_rgbd_h25_icp_reframe$rf "$OUT/synth_ycb_heldout80" --depth --hypotheses 25 --icp --reframe $rf; done
if [ ! -d "$OUT/synth_ycb_crowd80" ]; then
  mkdir -p "$OUT/ycb_crowd"
  i=0; for o in 028_skillet_lid 044_flat_screwdriver 062_dice; do  # sorted first: object ids 1-3, as the held-out sets'
    l=$(printf "\\x$(printf %x $((97 + i)))"); mkdir -p "$OUT/ycb_crowd/00${l}_$o"; cp ../shared/data/ycb/$o/* "$OUT/ycb_crowd/00${l}_$o/"; i=$((i + 1))
  done
  for o in 011_banana 013_apple 030_fork 037_scissors 050_medium_clamp 056_tennis_ball 061_foam_brick 072-c_toy_airplane 077_rubiks_cube; do
    mkdir -p "$OUT/ycb_crowd/$o"; cp ../shared/data/ycb/$o/* "$OUT/ycb_crowd/$o/"
  done
  $OSOP synth --models "$OUT/ycb_crowd" --out "$OUT/synth_ycb_crowd80" --scenes 4 --images 20 --objects 10 --units m --seed 23 \
    --backgrounds /usr/share/backgrounds --camera-effects
  python3 -c "import json,sys; d=sys.argv[1]; json.dump([t for t in json.load(open(d+'/test_targets_bop19.json')) if t['obj_id'] <= 3], open(d+'/targets_heldout.json','w'))" "$OUT/synth_ycb_crowd80"
fi
TARGETS="$OUT/synth_ycb_crowd80/targets_heldout.json" run ycb_crowd80_reframe0 "$OUT/synth_ycb_crowd80" --reframe 0
TARGETS="$OUT/synth_ycb_crowd80/targets_heldout.json" run ycb_crowd80_third25 "$OUT/synth_ycb_crowd80" --reframe 0 --stage1-third-scale 0.25
TARGETS="$OUT/synth_ycb_crowd80/targets_heldout.json" run ycb_crowd80_reframe1 "$OUT/synth_ycb_crowd80" --reframe 1
CACHE=(--cache "$OUT/cache_2562x6")
run lmo_rgb_reframe1 "$LMO" --reframe 1

# Session 24: every estimate's colour agreement with the object (written to the detections
# file; scores as the default's) on the three held-out sets, the crowded one and LM-O, then
# score x colour^w rescored offline (scripts/rescore.py: exactly what --colour-weight w gives,
# the weight changing scores only); and --align centred on the 80 set.
RF=()
CACHE=(--from-source --source-units m --cache "$OUT/cache_ycb_heldout_2562x6")
rescore() {  # name dataset
  for w in 0.5 1 2 3; do
    python3 scripts/rescore.py "$OUT/$1.csv" "$OUT/$1_colour$w" "score*colour**$w"
    $OSOP eval --dataset "$2" --results "$OUT/$1_colour$w.csv" --detections "$OUT/$1_colour$w.csv.detections.json" "${T[@]}" > "$OUT/$1_colour$w.eval.txt"
    echo "== $1, score x colour^$w"; cat "$OUT/$1_colour$w.eval.txt"
  done
}
for ho in 80 160 80fx; do
  run ycb_heldout${ho}_s24 "$OUT/synth_ycb_heldout$ho"; T=(); rescore ycb_heldout${ho}_s24 "$OUT/synth_ycb_heldout$ho"
done
run ycb_heldout80_centred "$OUT/synth_ycb_heldout80" --align centred
TARGETS="$OUT/synth_ycb_crowd80/targets_heldout.json" run ycb_crowd80_s24 "$OUT/synth_ycb_crowd80"
T=(--targets "$OUT/synth_ycb_crowd80/targets_heldout.json"); rescore ycb_crowd80_s24 "$OUT/synth_ycb_crowd80"; T=()
CACHE=(--cache "$OUT/cache_2562x6")
run lmo_rgb_s24 "$LMO"; rescore lmo_rgb_s24 "$LMO"

# Session 25: the RGB template pose's distance x k (--rgb-distance-scale; default 1.018 since
# this session). k from the 160 set's well-placed estimates of >= 40 px at k = 1
# (scripts/pose_errors.py prints the signed depth error by box size), judged on the 80,
# camera-effects and crowded sets; LM-O once; the per-stage depth rows on LM-O.
CACHE=(--from-source --source-units m --cache "$OUT/cache_ycb_heldout_2562x6")
for ho in 160 80 80fx; do
  for k in 1 1.018 1.041; do run ycb_heldout${ho}_k$k "$OUT/synth_ycb_heldout$ho" --rgb-distance-scale $k; done
  python3 scripts/pose_errors.py "$OUT/synth_ycb_heldout$ho" "$OUT/ycb_heldout${ho}_k1.csv" | tee "$OUT/ycb_heldout${ho}_k1.depth.txt"
done
for k in 1 1.018 1.041; do
  TARGETS="$OUT/synth_ycb_crowd80/targets_heldout.json" run ycb_crowd80_k$k "$OUT/synth_ycb_crowd80" --rgb-distance-scale $k
done
CACHE=(--cache "$OUT/cache_2562x6")
for k in 1 1.018 1.041; do run lmo_rgb_k$k "$LMO" --rgb-distance-scale $k; done
python3 scripts/pose_errors.py "$LMO" "$OUT/lmo_rgb_k1.csv" | tee "$OUT/lmo_rgb_k1.depth.txt"
$OSOP eval-stages --dataset "$LMO" "${CACHE[@]}" --no-floors --max-targets 120 | tee "$OUT/stages_lmo_s25.txt"
# The centred alignment per stage (a lead, nothing chosen): LM-O and the held-out 80 set.
$OSOP eval-stages --dataset "$LMO" "${CACHE[@]}" --no-floors --max-targets 120 --stage3-align-centred | tee "$OUT/stages_lmo_s25_centred.txt"
HO80=(--from-source --source-units m --cache "$OUT/cache_ycb_heldout_2562x6")
for c in "" --stage3-align-centred; do
  $OSOP eval-stages --dataset "$OUT/synth_ycb_heldout80" "${HO80[@]}" --no-floors --max-targets 120 $c | tee "$OUT/stages_ycb_heldout80_s25${c:+_centred}.txt"
done

# Session 26: the chosen RGB pose's template placed again on centred cosines (--align final,
# the default since this session), beside plain and --align centred (every placement centred,
# hypotheses ranked by the plain alignment's score) on every held-out set; compare_runs.py
# tells a placement change from a change of which estimates reach the top; k recalibrated
# from the 160 set at k = 1; LM-O once per alignment.
CACHE=(--from-source --source-units m --cache "$OUT/cache_ycb_heldout_2562x6")
for ho in 80 80fx 160; do
  for a in plain centred final; do run ycb_heldout${ho}_$a "$OUT/synth_ycb_heldout$ho" --align $a; done
  for a in centred final; do python3 scripts/compare_runs.py "$OUT/synth_ycb_heldout$ho" "$OUT/ycb_heldout${ho}_plain.csv" "$OUT/ycb_heldout${ho}_$a.csv"; done
done
for a in plain centred final; do
  TARGETS="$OUT/synth_ycb_crowd80/targets_heldout.json" run ycb_crowd80_$a "$OUT/synth_ycb_crowd80" --align $a
done
run ycb_heldout160_final_k1 "$OUT/synth_ycb_heldout160" --align final --rgb-distance-scale 1
python3 scripts/pose_errors.py "$OUT/synth_ycb_heldout160" "$OUT/ycb_heldout160_final_k1.csv" | tee "$OUT/ycb_heldout160_final_k1.depth.txt"
CACHE=(--cache "$OUT/cache_2562x6")
for a in plain centred final; do run lmo_rgb_$a "$LMO" --align $a; done
python3 scripts/compare_runs.py "$LMO" "$OUT/lmo_rgb_plain.csv" "$OUT/lmo_rgb_final.csv"

# Session 32 (sessions 27-31 changed no RGB default after session 27's box-framed grid, so
# these are today's RGB defaults): an object's weaker candidates scored down, score x score /
# best (detections only: within an object's candidates the order, and so AR, is unchanged),
# and where the pose's AR is lost (scripts/pose_oracle.py: each estimate given the GT depth,
# rotation or both).
CACHE=(--from-source --source-units m --cache "$OUT/cache_ycb_heldout_2562x6")
s32() {  # name dataset
  python3 scripts/rescore.py "$OUT/$1.csv" "$OUT/$1_rel" "score*score/best"
  $OSOP eval --dataset "$2" --results "$OUT/$1_rel.csv" --detections "$OUT/$1_rel.csv.detections.json" "${T[@]}" > "$OUT/$1_rel.eval.txt"
  echo "== $1, score x score / best"; tail -1 "$OUT/$1_rel.eval.txt"
  python3 scripts/pose_oracle.py "$2" "$OUT/$1.csv" "$OUT/$1_oracle"
  for k in depth rotation both; do
    $OSOP eval --dataset "$2" --results "$OUT/$1_oracle_$k.csv" "${T[@]}" > "$OUT/$1_oracle_$k.eval.txt"
    echo "== $1, GT $k: $(grep '^AR ' "$OUT/$1_oracle_$k.eval.txt")"
  done
}
for ho in 80 80fx 160; do run ycb_heldout${ho}_s32 "$OUT/synth_ycb_heldout$ho"; T=(); s32 ycb_heldout${ho}_s32 "$OUT/synth_ycb_heldout$ho"; done
TARGETS="$OUT/synth_ycb_crowd80/targets_heldout.json" run ycb_crowd80_s32 "$OUT/synth_ycb_crowd80"
T=(--targets "$OUT/synth_ycb_crowd80/targets_heldout.json"); s32 ycb_crowd80_s32 "$OUT/synth_ycb_crowd80"; T=()
CACHE=(--cache "$OUT/cache_2562x6")
run lmo_rgb_s32 "$LMO"; s32 lmo_rgb_s32 "$LMO"

# Session 33: stage 1's seed threshold at 0.4, and a third stage-1 pass at 0.75 of the image
# (held-out renders only; the crowded set first, as the rules in docs/results.md say).
CACHE=(--from-source --source-units m --cache "$OUT/cache_ycb_heldout_2562x6")
TARGETS="$OUT/synth_ycb_crowd80/targets_heldout.json" run ycb_crowd80_seed040 "$OUT/synth_ycb_crowd80" --mask-threshold 0.4
TARGETS="$OUT/synth_ycb_crowd80/targets_heldout.json" run ycb_crowd80_third075 "$OUT/synth_ycb_crowd80" --stage1-third-scale 0.75
for ho in 80 80fx; do run ycb_heldout${ho}_third075 "$OUT/synth_ycb_heldout$ho" --stage1-third-scale 0.75; done
# D was an experiment outside the code in session 33 (env OSOP_EXP_D_MIN_PX=80); session 34 landed
# it as --stage1-third-grows-from, and the block below runs it.

# Session 34: D (the 0.75 pass growing only the components of >= 80 px) on the four held-out sets
# beside the default, then LM-O once (it lost there a little on both AR and recall at best F1, so
# D is an option, not the default).
D34=(--stage1-third-scale 0.75 --stage1-third-grows-from 80)
for ho in 80 80fx 160; do run ycb_heldout${ho}_s34_D "$OUT/synth_ycb_heldout$ho" "${D34[@]}"; done
TARGETS="$OUT/synth_ycb_crowd80/targets_heldout.json" run ycb_crowd80_s34_D "$OUT/synth_ycb_crowd80" "${D34[@]}"
CACHE=(--cache "$OUT/cache_2562x6")
run lmo_rgb_s34_D "$LMO" "${D34[@]}"

# Rows of a stage-1 run retrained in sessions 35-37 (assets/weights/REPORT.md), tried and not
# shipped. Their weights come only from training (osop-train ...), so the rows are skipped without
# them.
tuned_rows() {  # session tag weights held-out-sets...   (crowd80: the crowded set's held-out targets)
  local session=$1 tag=$2 wt=$3; shift 3
  if [ ! -f "$wt" ]; then
    echo "session $session's $tag rows skipped: no $wt (train it: assets/weights/REPORT.md)"; return
  fi
  CACHE=(--from-source --source-units m --cache "$OUT/cache_ycb_heldout_2562x6")
  for ho in "$@"; do
    if [ "$ho" = crowd80 ]; then
      TARGETS="$OUT/synth_ycb_crowd80/targets_heldout.json" run ycb_crowd80_s${session}_$tag "$OUT/synth_ycb_crowd80" --weights "$wt"
    else
      run ycb_heldout${ho}_s${session}_$tag "$OUT/synth_ycb_heldout$ho" --weights "$wt"
    fi
  done
}
# Session 35: T, blocks 6-12 tuned (it lost on every held-out set but the crowded set's detections).
tuned_rows 35 T "${OSOP_S35_WEIGHTS:-train-run-s1t/osop_T.safetensors}" 80 80fx crowd80
# Session 36: T2 (T on 256² scenes) and T3 (T2 on targets 20-240 px).
tuned_rows 36 T2 train-run-s1t2/osop_T2.safetensors 80 80fx
tuned_rows 36 T3 train-run-s1t3/osop_T3.safetensors 80 80fx
# Session 37: F3, the frozen extractor's head on T3's 20-240 px scenes (it met the held-out rule and
# lost on LM-O on both AR and recall at best F1: not shipped); its LM-O row beside it.
tuned_rows 37 F3 train-run-s1f3/osop_F3.safetensors 80 80fx crowd80 160
if [ -f train-run-s1f3/osop_F3.safetensors ]; then
  CACHE=(--cache "$OUT/cache_2562x6")
  run lmo_rgb_s37_F3 "$LMO" --weights train-run-s1f3/osop_F3.safetensors
fi

# Session 37: each final RGB pose refined on the image's colours along its outline (--contour-refine
# 3, the RGB default from here on): the four held-out sets and LM-O real RGB with today's defaults.
default_rows() {  # session: the four held-out sets and LM-O real RGB with the defaults of the day
  CACHE=(--from-source --source-units m --cache "$OUT/cache_ycb_heldout_2562x6")
  local ho
  for ho in 80 80fx 160; do run ycb_heldout${ho}_s$1 "$OUT/synth_ycb_heldout$ho"; done
  TARGETS="$OUT/synth_ycb_crowd80/targets_heldout.json" run ycb_crowd80_s$1 "$OUT/synth_ycb_crowd80"
  CACHE=(--cache "$OUT/cache_2562x6")
  run lmo_rgb_s$1 "$LMO"
}
CR=()
default_rows 37

# Session 38: each RGB instance's five hypotheses finished (placed, refined on the image) and the
# one whose silhouette best splits the image's colours chosen (--rgb-verify region, the RGB default
# from here on): the four held-out sets and LM-O real RGB with today's defaults.
VF=()
default_rows 38

# Session 38: held-out sets whose object sizes follow LM-O's (52-240 px, median 93): the seven
# objects the trainer holds out (osop-train held-out-objects: three YCB meshes, four procedural),
# each moved to a projected diameter log-uniform in 50-180 px (osop synth --object-px); hs with a
# camera's look (seed 19), hs2 without (seed 23). Needs the trainer's build (libtorch) to write
# the procedural objects.
if [ -x build/tools/osop-train ]; then
  [ -d "$OUT/held_out_objects" ] || build/tools/osop-train held-out-objects --out "$OUT/held_out_objects"
  [ -d "$OUT/synth_hs" ] || $OSOP synth --models "$OUT/held_out_objects" --out "$OUT/synth_hs" --scenes 4 --images 20 --objects 5 \
    --units mm --seed 19 --backgrounds /usr/share/backgrounds --camera-effects --object-px 50,180
  [ -d "$OUT/synth_hs2" ] || $OSOP synth --models "$OUT/held_out_objects" --out "$OUT/synth_hs2" --scenes 4 --images 20 --objects 5 \
    --units mm --seed 23 --backgrounds /usr/share/backgrounds --object-px 50,180
  CACHE=(--from-source --source-units mm --cache "$OUT/cache_hs_2562x6")
  for hs in hs hs2; do
    run ${hs}_s38_alignment "$OUT/synth_$hs" --rgb-verify alignment
    run ${hs}_s38 "$OUT/synth_$hs"
    # V1: the same estimates, detection boxes from the visible part of the pose's silhouette.
    run ${hs}_s38_visible "$OUT/synth_$hs" --detection-box visible
  done
  # Does hs tell what LM-O told? F3 (session 37) and RGB colour completion (session 31) won on the
  # older held-out sets and lost on LM-O; here beside hs_s38_alignment.
  if [ -f train-run-s1f3/osop_F3.safetensors ]; then
    run hs_s38_F3 "$OUT/synth_hs" --rgb-verify alignment --weights train-run-s1f3/osop_F3.safetensors
  fi
  run hs_s38_complete "$OUT/synth_hs" --rgb-verify alignment --complete-by-colour 1
else
  echo "results.sh: no build/tools/osop-train (the trainer's build, libtorch): the size-matched held-out rows are skipped" >&2
fi
CACHE=(--cache "$OUT/cache_2562x6")
run lmo_rgb_s38_visible "$LMO" --detection-box visible  # V1 on LM-O: recall at best F1 fell, so not the default
