#!/usr/bin/env bash
# Evaluates every kept checkpoint of a patrol training (`gsg train patrol ... --keep-checkpoints`:
# RUN/checkpoints/<env steps>) on validation seeds (101-103, 50 greedy episodes each: the
# manifests' protocol), beside the sweep heuristic, and prints a Markdown table with the best
# one. The chosen checkpoint is then to be judged on held-out seeds (issue 13's 150 episodes x
# seeds 1-5: scripts/patrol_vs_sweep.sh after shipping, or gsg eval patrol).
# Usage: scripts/pick_checkpoint.sh RUN PRESET [BETA KAPPA]
set -euo pipefail
cd "$(dirname "$0")/.."
run="$1"; preset="$2"; extra=()
[ $# -ge 4 ] && extra=(--beta "$3" --kappa "$4")
source scripts/gsg-bin.sh
[ -d "$run/checkpoints" ] || { echo "pick_checkpoint: no $run/checkpoints (train with --keep-checkpoints)" >&2; exit 1; }
echo "| checkpoint (env steps) | learned | sweep | margin over the sweep |"
echo "|---|---|---|---|"
best="" best_u=""
for steps in $(ls "$run/checkpoints" | sort -n); do
  d="$run/checkpoints/$steps"
  out="$("$GSG" eval patrol --scenario "$preset" "${extra[@]}" --policy "$d" --episodes 50 --seeds 101,102,103 --json)"
  read -r l s <<<"$(python3 -c 'import json,sys; r={x["policy"].split(":")[0]: x["utility"]["mean"] for x in json.load(sys.stdin)["results"]}; print(r["learned"], r["sweep"])' <<<"$out")"
  python3 -c "l, s = $l, $s; print(f'| $steps | {l:.2f} | {s:.2f} | {100 * (l - s) / abs(s):+.1f}% |')"
  if [ -z "$best" ] || python3 -c "import sys; sys.exit(0 if $l > $best_u else 1)"; then best="$d"; best_u="$l"; fi
done
echo
echo "best on the validation seeds: $best ($best_u)"
