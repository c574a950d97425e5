#!/usr/bin/env bash
# run_fuzzer.sh HARNESS GROWN_CORPUS SEEDS SECONDS
# One libFuzzer run: SECONDS of fuzzing from SEEDS (new inputs kept in GROWN_CORPUS), each
# input capped at 2 GB of allocation and 10 s; a crash, sanitizer report, leak, allocation
# over the cap or timeout fails the run and leaves the input as crash-*/oom-*/timeout-*
# beside the corpus.
set -euo pipefail
harness=$1 grown=$2 seeds=$3 seconds=$4
mkdir -p "$grown"
exec "$harness" -max_total_time="$seconds" -rss_limit_mb=2048 -malloc_limit_mb=2048 -timeout=10 \
  -max_len=65536 -print_final_stats=1 -artifact_prefix="$grown/../$(basename "$grown")-" "$grown" "$seeds"
