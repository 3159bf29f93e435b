#!/usr/bin/env bash
# A patrol-training option measured against the default, as issue 13 asks: the same recipe
# (scripts/train-shipped.sh's steps and parallel episodes for the preset) for several training
# seeds, once with the default DdqnConfig and once per variant TOML, each policy then evaluated
# by `gsg eval patrol` (greedy, 150 episodes x seeds 1-5, the sweep heuristic and random patrol
# in the same run). Writes results/patrol/<name>-variants.{md,json}.
# Usage: scripts/patrol_variants.sh PRESET "SEEDS" VARIANT=FILE.toml ...
#   e.g. scripts/patrol_variants.sh sr-10 "0 1 2" dueling=configs/dueling.toml
# Runs two trainings at a time (one libtorch thread each). Finished runs are kept and skipped
# (runs/variants/<preset>/<variant>/seed-<s>), so a stopped experiment resumes.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
preset="$1"; seeds="$2"; shift 2
GSG="${GSG:-target/release/gsg}"
recipe=$(awk -v p="$preset" '$1 == p && $2 == p { print $5, $6 }' scripts/train-shipped.sh)
[ -n "$recipe" ] || { echo "patrol_variants: no recipe for $preset in scripts/train-shipped.sh"; exit 1; }
read -r steps parallel <<<"$recipe"
variants=("default=")
variants+=("$@")
out="runs/variants/$preset"
mkdir -p "$out" results/patrol
jobs=()
for v in "${variants[@]}"; do
  name="${v%%=*}"; cfg="${v#*=}"
  for s in $seeds; do
    dir="$out/$name/seed-$s"
    [ -f "$dir/manifest.json" ] && continue
    mkdir -p "$(dirname "$dir")"
    jobs+=("$name|$cfg|$s|$dir")
  done
done
run_one() {
  IFS='|' read -r name cfg s dir <<<"$1"
  # Two runs at a time, one core each (--role-threads 1: the same policy, no oversubscription).
  args=(train patrol --scenario "$preset" --steps "$steps" --parallel "$parallel" --seed "$s" --out "$dir" --quiet --role-threads 1)
  [ -n "$cfg" ] && args+=(--config "$cfg")
  echo "patrol_variants: training $name seed $s ($steps steps, $parallel parallel episodes)"
  "$GSG" "${args[@]}" >"$dir.log" 2>&1 && echo "patrol_variants: $name seed $s done" || echo "patrol_variants: $name seed $s FAILED (see $dir.log)"
}
running=0
for j in "${jobs[@]}"; do
  run_one "$j" &
  running=$((running + 1))
  if [ "$running" -ge 2 ]; then wait -n; running=$((running - 1)); fi
done
wait
# Evaluate every finished policy the same way.
for v in "${variants[@]}"; do
  name="${v%%=*}"
  for s in $seeds; do
    dir="$out/$name/seed-$s"
    [ -f "$dir/manifest.json" ] || continue
    [ -f "$dir/eval.json" ] || "$GSG" eval patrol --scenario "$preset" --policy "$dir" --episodes 150 --seeds 1,2,3,4,5 --json >"$dir/eval.json"
  done
done
python3 - "$preset" "$out" "$seeds" "${variants[@]}" <<'PY'
import json, statistics, sys
preset, out, seeds = sys.argv[1], sys.argv[2], sys.argv[3].split()
variants = [v.split("=", 1) for v in sys.argv[4:]]
rows, base = [], {}
for name, cfg in variants:
    vals = []
    for s in seeds:
        try:
            r = json.load(open(f"{out}/{name}/seed-{s}/eval.json"))["results"]
        except FileNotFoundError:
            continue
        by = {x["policy"].split(":")[0]: x["utility"]["mean"] for x in r}
        vals.append(by["learned"])
        base = {"random": by.get("random"), "sweep": by.get("sweep")}
        wall = json.load(open(f"{out}/{name}/seed-{s}/manifest.json"))["training"].get("wall_time_s")
        rows.append((name, s, by["learned"], wall))
    if vals:
        rows.append((name, "mean (sd)", (statistics.mean(vals), statistics.stdev(vals) if len(vals) > 1 else 0.0), None))
lines = [f"# {preset}: patrol options against the default", "",
         f"`scripts/patrol_variants.sh {preset} \"{' '.join(seeds)}\" {' '.join(a + '=' + b for a, b in variants[1:])}`: "
         "same recipe, one row per training seed; greedy utility over 150 episodes x seeds 1-5 "
         "(`gsg eval patrol`, uniform random allocations). "
         f"Sweep heuristic {base.get('sweep'):.2f}, random patrol {base.get('random'):.2f} (same evaluation).", "",
         "| option | training seed | learned utility | vs sweep | training wall time (s) |", "|---|---|---|---|---|"]
for name, s, u, wall in rows:
    if isinstance(u, tuple):
        m, sd = u
        lines.append(f"| **{name}** | {s} | **{m:.2f} ({sd:.2f})** | {100 * (m - base['sweep']) / abs(base['sweep']):+.1f}% less loss | |")
    else:
        lines.append(f"| {name} | {s} | {u:.2f} | {100 * (u - base['sweep']) / abs(base['sweep']):+.1f}% less loss | {wall:.0f} |")
open(f"results/patrol/{preset}-variants.md", "w").write("\n".join(lines) + "\n")
json.dump({"preset": preset, "baselines": base, "rows": [list(r[:3]) for r in rows]}, open(f"results/patrol/{preset}-variants.json", "w"), indent=1)
print("\n".join(lines))
PY
