#!/usr/bin/env bash
# Issue 13's criterion for every shipped patrol: the learned policy against the sweep heuristic
# (and random patrol) on the same 150 greedy episodes x seeds 1-5 (`gsg eval patrol`), written to
# results/patrol/vs-sweep.{md,json}. "margin" is the learned policy's loss below the sweep's,
# (sweep - learned) / |sweep|; the issue asks for >= 10% everywhere.
# Usage: scripts/patrol_vs_sweep.sh [NAME ...]   (default: every policies/<name> with a manifest)
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/gsg-bin.sh
names=("$@")
if [ ${#names[@]} -eq 0 ]; then
  for d in policies/*/manifest.json; do names+=("$(basename "$(dirname "$d")")"); done
fi
mkdir -p results/patrol
json=results/patrol/vs-sweep.json
echo "[" > "$json.tmp"
first=1
for n in "${names[@]}"; do
  preset="${n%%-b*}"
  extra=()
  if [[ "$n" =~ -b([0-9.]+)-k([0-9.]+)$ ]]; then extra=(--beta "${BASH_REMATCH[1]}" --kappa "${BASH_REMATCH[2]}"); fi
  echo "patrol_vs_sweep: $n" >&2
  out="$("$GSG" eval patrol --scenario "$preset" "${extra[@]}" --policy "policies/$n" --episodes 150 --seeds 1,2,3,4,5 --json)"
  [ $first = 1 ] || echo "," >> "$json.tmp"
  first=0
  printf '{"policy": "%s", "eval": %s}\n' "$n" "$out" >> "$json.tmp"
done
echo "]" >> "$json.tmp"
mv "$json.tmp" "$json"
python3 - "$json" > results/patrol/vs-sweep.md <<'PY'
import json, sys
rows = json.load(open(sys.argv[1]))
print("# Learned patrol against the sweep heuristic (150 greedy episodes x seeds 1-5)\n")
print("`scripts/patrol_vs_sweep.sh`: mean defender utility over the 5 evaluation seeds (sd over seeds);")
print("margin = (learned - sweep) / |sweep|, the learned policy's loss below the sweep's (issue 13 asks >= 10%).\n")
print("| policy | learned | sweep | random | margin | >= 10% |")
print("|---|---|---|---|---|---|")
for r in rows:
    res = {x["policy"].split(":")[0]: x for x in r["eval"]["results"]}
    l, s, rnd = (res[k]["utility"] for k in ("learned", "sweep", "random"))
    margin = (l["mean"] - s["mean"]) / abs(s["mean"])
    print(f"| {r['policy']} | {l['mean']:.2f} ({l['sd']:.2f}) | {s['mean']:.2f} ({s['sd']:.2f}) | {rnd['mean']:.2f} ({rnd['sd']:.2f}) | {100*margin:+.1f}% | {'yes' if margin >= 0.10 else 'no'} |")
PY
cat results/patrol/vs-sweep.md
