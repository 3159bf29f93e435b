#!/usr/bin/env bash
# Ships a kept checkpoint of a patrol training (`gsg train patrol ... --keep-checkpoints`, picked
# with scripts/pick_checkpoint.sh) as policies/NAME: its networks and manifest, the run's
# run.json, the run's train_log.csv cut at the checkpoint, its learning curve, and the manifest's
# evaluation (50 greedy episodes x seeds 101-103, as every shipped manifest). Judge it afterwards
# on held-out seeds with scripts/patrol_vs_sweep.sh.
# Usage: scripts/ship_checkpoint.sh RUN STEPS NAME PRESET [BETA KAPPA]
# Environment: GSG_POLICIES (the folder to ship into; default policies), GSG (the gsg binary).
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -ge 4 ] || { echo "usage: scripts/ship_checkpoint.sh RUN STEPS NAME PRESET [BETA KAPPA]" >&2; exit 2; }
run="$1" steps="$2" name="$3" preset="$4" extra=()
[ $# -ge 6 ] && extra=(--beta "$5" --kappa "$6")
source scripts/gsg-bin.sh
ck="$run/checkpoints/$steps" out="${GSG_POLICIES:-policies}/$name"
for f in "$ck/manifest.json" "$ck/drone.safetensors" "$ck/ranger.safetensors" "$run/run.json" "$run/train_log.csv"; do
  [ -f "$f" ] || { echo "ship_checkpoint: no $f" >&2; exit 1; }
done
mkdir -p "$out"
rm -f "$out"/*.safetensors
cp "$ck"/*.safetensors "$ck/manifest.json" "$run/run.json" "$out/"
awk -F, -v s="$steps" 'NR == 1 || $2 + 0 <= s + 0' "$run/train_log.csv" >"$out/train_log.csv"
"$GSG" train curve "$out/train_log.csv" --out "$out/learning_curve.png" --name "$name"
"$GSG" eval patrol --scenario "$preset" "${extra[@]}" --policy "$out" --episodes 50 --seeds 101,102,103 --write-manifest
