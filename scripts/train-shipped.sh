#!/usr/bin/env bash
# Reproduces the shipped patrol policies in policies/ (one training run per line below).
# Usage: scripts/train-shipped.sh [NAME ...]   (default: all). Each run is
#   gsg train patrol --scenario PRESET [--beta B --kappa K] --steps S --parallel P --seed SEED
#     [--config CONFIG] --out policies/NAME
# then its checkpoint folder is removed (the final weights are the policy). SEED and CONFIG are
# the optional last columns (default 0, none): sr-10 is n-step training seed 2, picked from three
# (policies/README.md).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/gsg-bin.sh
# name preset beta kappa steps parallel-episodes [seed [config]]
RUNS="
ss-15 ss-15 0 0 550000 4 1
ms-15 ms-15 0 0 600000 16
ss-10 ss-10 0 0 275000 4 1
ms-10 ms-10 0 0 200000 4
sr-15 sr-15 0 0 50000 4 1
mr-15 mr-15 0 0 550000 4
sr-10 sr-10 0 0 200000 4 2 configs/nstep3.toml
mr-10 mr-10 0 0 200000 4
ss-15-b0.25-k0.25 ss-15 0.25 0.25 500000 4
ms-15-b0.25-k0.25 ms-15 0.25 0.25 550000 4
ss-15-b0.75-k0.75 ss-15 0.75 0.75 300000 4
ms-15-b0.75-k0.75 ms-15 0.75 0.75 300000 4
big-25 big-25 0 0 100000 4 0 configs/crop5.toml
big-50 big-50 0 0 300000 4 0 configs/crop5.toml
"
want=" $* "
echo "$RUNS" | while read -r name preset beta kappa steps parallel seed config; do
  [ -n "$name" ] || continue
  if [ $# -gt 0 ] && [[ "$want" != *" $name "* ]]; then continue; fi
  echo "== $name"
  extra=()
  [ -n "${config:-}" ] && extra=(--config "$config")
  "$GSG" train patrol --scenario "$preset" --beta "$beta" --kappa "$kappa" --steps "$steps" --parallel "$parallel" \
    --seed "${seed:-0}" "${extra[@]}" --out "policies/$name" --quiet --checkpoint-every 50000
  rm -rf "policies/$name/checkpoint"
done
