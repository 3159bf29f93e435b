#!/usr/bin/env bash
# Trains the shipped allocation policies with the fixed pipeline: per setting one embedding
# (`gsg train embed`, seed 0) shared by every algorithm, then Random, PG, OptGradFP, LP and coPO
# for each training seed, with the setting's shipped patrol policy playing every pair:
#   policies/alloc/<name>/embedding/            the shared embedding
#   policies/alloc/<name>/<algo>/seed-<k>/      one policy per algorithm and training seed
# The main job serves policies/alloc/<scenario>/copo/seed-0. Resumable: a finished folder (its
# timing.json exists) is skipped, so run it again after an interruption. Afterwards regenerate
# the tables with scripts/results.sh.
# Usage: scripts/train_alloc.sh [NAME ...]   (default: the eight settings ss-10 ... mr-15)
# Environment: GSG_ALLOC_SEEDS (0 1 2), GSG_ALLOC_ALGOS (random pg optgradfp lp copo),
# GSG_ALLOC_ITERATIONS (3000), GSG_ALLOC_CONFIG (an AllocConfig TOML for the gradient algorithms),
# GSG_ALLOC_OUT (policies/alloc), GSG_BIN (target/release/gsg, built if absent).
set -euo pipefail
cd "$(dirname "$0")/.."
gsg="${GSG_BIN:-target/release/gsg}"
if [ ! -x "$gsg" ]; then
  source scripts/torch-env.sh
  cargo build --release --locked
fi
out="${GSG_ALLOC_OUT:-policies/alloc}"
names=("$@")
[ ${#names[@]} -gt 0 ] || names=(ss-10 sr-10 ms-10 mr-10 ss-15 sr-15 ms-15 mr-15)
cfg=()
[ -n "${GSG_ALLOC_CONFIG:-}" ] && cfg=(--config "$GSG_ALLOC_CONFIG")
for name in "${names[@]}"; do
  # ss-15-b0.25-k0.25 -> scenario ss-15 with beta 0.25, kappa 0.25 (the patrol policies' naming).
  scenario="${name%%-b*}"
  level=()
  if [[ "$name" =~ -b([0-9.]+)-k([0-9.]+)$ ]]; then level=(--beta "${BASH_REMATCH[1]}" --kappa "${BASH_REMATCH[2]}"); fi
  emb="$out/$name/embedding"
  [ -f "$emb/embedding.json" ] || "$gsg" train embed --scenario "$scenario" --out "$emb"
  for seed in ${GSG_ALLOC_SEEDS:-0 1 2}; do
    for algo in ${GSG_ALLOC_ALGOS:-random pg optgradfp lp copo}; do
      dir="$out/$name/$algo/seed-$seed"
      [ -f "$dir/timing.json" ] && continue
      echo "== $name $algo seed $seed"
      "$gsg" train alloc --algo "$algo" --scenario "$scenario" "${level[@]}" --patrol-policy "policies/$name" \
        --embedding "$emb" "${cfg[@]}" --iterations "${GSG_ALLOC_ITERATIONS:-3000}" --seed "$seed" --quiet --out "$dir"
    done
  done
done
