#!/usr/bin/env bash
# Retrains a setting's shipped allocation policies on its current patrol policy (after the patrol
# was retrained), keeping the shipped embedding: the runs go to runs/alloc-new/<name>/ (the
# shipped embedding copied in), and only once all of them are there (5 algorithms x the seeds,
# each with its timing.json) do they replace the algorithm folders in policies/alloc/<name>/.
# Resumable like scripts/train_alloc.sh (finished runs are skipped); running it again after the
# move changes nothing. Afterwards regenerate the tables (scripts/results.sh).
# Usage: scripts/retrain_alloc.sh NAME...   e.g. scripts/retrain_alloc.sh ss-15 mr-15
# Environment: as scripts/train_alloc.sh (GSG_ALLOC_SEEDS, GSG_ALLOC_ALGOS, GSG_BIN, ...);
# GSG_ALLOC_STAGE (default runs/alloc-new) for the staging folder, GSG_ALLOC_SHIPPED (default
# policies/alloc) for the shipped one.
# A retrain longer than a machine lives: GSG_ALLOC_STAGE=staging/alloc, and commit the finished
# runs there as they land (staging/README.md); the setting's staging folder can go once shipped.
set -euo pipefail
cd "$(dirname "$0")/.."
stage="${GSG_ALLOC_STAGE:-runs/alloc-new}"
seeds="${GSG_ALLOC_SEEDS:-0 1 2}"
algos="${GSG_ALLOC_ALGOS:-random pg optgradfp lp copo}"
for name in "$@"; do
  shipped="${GSG_ALLOC_SHIPPED:-policies/alloc}/$name"
  [ -f "$shipped/embedding/embedding.json" ] || { echo "retrain_alloc: no shipped embedding in $shipped" >&2; exit 1; }
  mkdir -p "$stage/$name"
  [ -d "$stage/$name/embedding" ] || cp -r "$shipped/embedding" "$stage/$name/embedding"
  cmp -s "$shipped/embedding/defender_embedding.safetensors" "$stage/$name/embedding/defender_embedding.safetensors" \
    || { echo "retrain_alloc: $stage/$name/embedding is not the shipped one" >&2; exit 1; }
  GSG_ALLOC_OUT="$stage" scripts/train_alloc.sh "$name"
  for algo in $algos; do
    for seed in $seeds; do
      [ -f "$stage/$name/$algo/seed-$seed/timing.json" ] || { echo "retrain_alloc: $name $algo seed $seed missing" >&2; exit 1; }
    done
  done
  for algo in $algos; do
    rm -f "$stage/$name/$algo"/seed-*.lock # left by an interrupted instance; every run is complete
    rm -rf "$shipped/$algo"
    cp -r "$stage/$name/$algo" "$shipped/$algo"
  done
  echo "retrain_alloc: $shipped now holds the runs on policies/$name (co-trained: scripts/alloc_cotrained.py $shipped)"
done
