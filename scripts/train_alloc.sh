#!/usr/bin/env bash
# Trains the shipped allocation policies with the fixed pipeline: per setting one embedding
# (`gsg train embed`, seed 0) shared by every algorithm, then Random, PG, OptGradFP, LP and coPO
# for each training seed, with the setting's shipped patrol policy playing every pair:
#   policies/alloc/<name>/embedding/            the shared embedding
#   policies/alloc/<name>/<algo>/seed-<k>/      one policy per algorithm and training seed
# The main job serves policies/alloc/<scenario>/copo/seed-0. Resumable: a finished folder (its
# timing.json exists: the trainer writes it last) is skipped, so run it again after an interruption. Several instances may
# run side by side (one per core, e.g. with the seeds or algorithms in another order): a run
# another live instance is training (its `<folder>.lock` holds that process id) is skipped. Afterwards regenerate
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
# claim DIR: takes DIR's lock (DIR.lock, this process's id) unless a live process holds it.
claim() {
  mkdir -p "$(dirname "$1")"
  (set -o noclobber; echo $$ >"$1.lock") 2>/dev/null && return 0
  local holder
  holder="$(cat "$1.lock" 2>/dev/null || true)"
  if [ -n "$holder" ] && [ "$holder" != $$ ] && kill -0 "$holder" 2>/dev/null; then return 1; fi
  echo $$ >"$1.lock"
}
for name in "${names[@]}"; do
  # ss-15-b0.25-k0.25 -> scenario ss-15 with beta 0.25, kappa 0.25 (the patrol policies' naming).
  scenario="${name%%-b*}"
  level=()
  if [[ "$name" =~ -b([0-9.]+)-k([0-9.]+)$ ]]; then level=(--beta "${BASH_REMATCH[1]}" --kappa "${BASH_REMATCH[2]}"); fi
  emb="$out/$name/embedding"
  until [ -f "$emb/embedding.json" ]; do
    if claim "$emb"; then
      "$gsg" train embed --scenario "$scenario" --out "$emb"
      rm -f "$emb.lock"
    else
      sleep 5 # another instance trains the embedding
    fi
  done
  for seed in ${GSG_ALLOC_SEEDS:-0 1 2}; do
    for algo in ${GSG_ALLOC_ALGOS:-random pg optgradfp lp copo}; do
      dir="$out/$name/$algo/seed-$seed"
      [ -f "$dir/timing.json" ] && continue
      # Another instance training this run (its lock names a live process): leave it to that one.
      if ! claim "$dir"; then echo "== $name $algo seed $seed: being trained by process $(cat "$dir.lock"), skipped"; continue; fi
      echo "== $name $algo seed $seed"
      "$gsg" train alloc --algo "$algo" --scenario "$scenario" "${level[@]}" --patrol-policy "policies/$name" \
        --embedding "$emb" "${cfg[@]}" --iterations "${GSG_ALLOC_ITERATIONS:-3000}" --seed "$seed" --quiet --out "$dir"
      rm -f "$dir.lock"
    done
  done
done
