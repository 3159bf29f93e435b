#!/usr/bin/env bash
# The longer-run-plus-pick patrol recipe (docs/patrol.md, "Picking a checkpoint") measured over
# training seeds, as issue 13 asks of every training change: for each run (`gsg train patrol ...
# --keep-checkpoints`, one per training seed), the checkpoint picked on the validation seeds
# (scripts/pick_checkpoint.sh: 101-103 x 50) and the run's last checkpoint (no pick), both then
# judged on the held-out protocol (150 greedy episodes x seeds 1-5, the sweep heuristic in the
# same `gsg eval patrol` run). Writes results/patrol/<setting>-recipe-seeds.{md,json}: per seed
# and the mean and standard deviation over seeds of the margin over the sweep.
# Usage: scripts/recipe_seeds.sh SETTING RUN... [--shipped POLICY...] [--baseline RUN...]
#   e.g. scripts/recipe_seeds.sh ss-10 runs/ss10-long/seed-* --baseline runs/ss10-default/seed-*
# SETTING is the runs' preset, or a shipped uncertainty level named as the policies are
# (ss-15-b0.25-k0.25: preset ss-15 with --beta 0.25 --kappa 0.25, for the training, the pick and
# every evaluation alike; a run or policy trained at another level is refused, naming its
# manifest). A baseline run (the recipe it is compared with,
# e.g. the shorter default run) is judged as it is, on the same held-out protocol. A shipped
# policy (--shipped policies/ss-15) is the recipe's pick from a run whose checkpoints were not
# kept: it adds a picked row (its training seed from its manifest) and no last-checkpoint one.
# Evaluations are kept beside each run (RUN/recipe-*.json; a shipped policy's in
# runs/recipe-shipped/), so a second call only adds the new runs.
set -euo pipefail
cd "$(dirname "$0")/.."
setting="$1"; shift
preset="$setting" level=() pick_level=()
if [[ "$setting" =~ ^(.+)-b([0-9.]+)-k([0-9.]+)$ ]]; then
  preset="${BASH_REMATCH[1]}"
  level=(--beta "${BASH_REMATCH[2]}" --kappa "${BASH_REMATCH[3]}")
  pick_level=("${BASH_REMATCH[2]}" "${BASH_REMATCH[3]}")
fi
# want_level DIR: DIR's policy was trained at the setting's beta and kappa (0 without a level).
want_level() {
  python3 - "$1/manifest.json" "${pick_level[0]:-0}" "${pick_level[1]:-0}" <<'PY' || exit 1
import json, sys
path, beta, kappa = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
try:
    p = json.load(open(path))["scenario"]["patrol"]
except (OSError, ValueError, KeyError, TypeError) as e:
    sys.exit(f"recipe_seeds: {path}: no scenario.patrol beta/kappa ({e})")
if (p.get("beta"), p.get("kappa")) != (beta, kappa):
    sys.exit(f"recipe_seeds: {path}: trained at beta {p.get('beta')}, kappa {p.get('kappa')}; the setting asks for {beta}, {kappa}")
PY
}
source scripts/gsg-bin.sh
mkdir -p results/patrol
rows=()
mode=run
for run in "$@"; do
  case "$run" in --baseline) mode=baseline; continue ;; --shipped) mode=shipped; continue ;; esac
  if [ "$mode" = shipped ]; then
    [ -f "$run/manifest.json" ] || { echo "recipe_seeds: $run is no policy folder" >&2; exit 1; }
    want_level "$run"
    mkdir -p runs/recipe-shipped
    f="runs/recipe-shipped/$(basename "$run").json"
    [ -f "$f" ] || "$GSG" eval patrol --scenario "$preset" "${level[@]}" --policy "$run" --episodes 150 --seeds 1,2,3,4,5 --json >"$f"
    rows+=("$run|shipped|$f")
    continue
  fi
  if [ "$mode" = baseline ]; then
    [ -f "$run/manifest.json" ] || { echo "recipe_seeds: $run is no policy folder" >&2; exit 1; }
    want_level "$run"
    f="$run/recipe-last.json"
    [ -f "$f" ] || "$GSG" eval patrol --scenario "$preset" "${level[@]}" --policy "$run" --episodes 150 --seeds 1,2,3,4,5 --json >"$f"
    rows+=("$run|-|$run")
    continue
  fi
  [ -d "$run/checkpoints" ] || { echo "recipe_seeds: $run has no checkpoints/ (train with --keep-checkpoints)" >&2; exit 1; }
  want_level "$run/checkpoints/$(ls "$run/checkpoints" | sort -n | head -n 1)"
  if [ ! -f "$run/recipe-pick.txt" ]; then
    scripts/pick_checkpoint.sh "$run" "$preset" "${pick_level[@]}" >"$run/recipe-pick.txt.tmp"
    mv "$run/recipe-pick.txt.tmp" "$run/recipe-pick.txt"
  fi
  picked="$(sed -n 's/^best on the validation seeds: \(.*\) (.*)$/\1/p' "$run/recipe-pick.txt")"
  last="$run/checkpoints/$(ls "$run/checkpoints" | sort -n | tail -n 1)"
  for which in picked last; do
    dir="$picked"; [ "$which" = last ] && dir="$last"
    f="$run/recipe-$which.json"
    [ -f "$f" ] || "$GSG" eval patrol --scenario "$preset" "${level[@]}" --policy "$dir" --episodes 150 --seeds 1,2,3,4,5 --json >"$f"
  done
  rows+=("$run|$picked|$last")
done
python3 - "$setting" "${rows[@]}" <<'PY'
import json, statistics, sys
from pathlib import Path

preset, rows = sys.argv[1], [r.split("|") for r in sys.argv[2:]]

def scores(path):
    r = {x["policy"].split(":")[0]: x["utility"]["mean"] for x in json.loads(Path(path).read_text())["results"]}
    return r["learned"], r["sweep"]

def margin(learned, sweep):
    return 100 * (learned - sweep) / abs(sweep)

out, md = [], []
md.append(f"# {preset}: the longer-run-plus-pick recipe over training seeds\n")
md.append("Held-out protocol: 150 greedy episodes x seeds 1-5, the sweep heuristic in the same run; "
          "the pick uses validation seeds 101-103 x 50 (`scripts/recipe_seeds.sh`).\n")
md.append("| run (training seed) | picked checkpoint | picked: learned | sweep | margin | last checkpoint | last: learned | margin |")
md.append("|---|---|---|---|---|---|---|---|")
base = []
for run, picked, last in rows:
    if picked == "shipped":
        pl, ps = scores(last)
        training = json.loads((Path(run) / "manifest.json").read_text())["training"]
        seed, steps = training["seed"], training["env_steps"]
        out.append({"run": run, "training_seed": seed, "picked": f"{steps}", "picked_learned": pl, "sweep": ps,
                    "picked_margin_pct": margin(pl, ps), "last": None, "last_learned": None, "last_margin_pct": None})
        md.append(f"| {run} (shipped; seed {seed}, checkpoints not kept) | {steps} | {pl:.2f} | {ps:.2f} | {margin(pl, ps):+.1f}% | - | - | - |")
        continue
    ll, ls = scores(Path(run) / "recipe-last.json")
    if picked == "-":
        base.append({"run": run, "learned": ll, "sweep": ls, "margin_pct": margin(ll, ls)})
        md.append(f"| {run} (baseline) | - | - | {ls:.2f} | - | (the run) | {ll:.2f} | {margin(ll, ls):+.1f}% |")
        continue
    pl, ps = scores(Path(run) / "recipe-picked.json")
    rec = {"run": run, "picked": picked, "picked_learned": pl, "sweep": ps, "picked_margin_pct": margin(pl, ps),
           "last": last, "last_learned": ll, "last_margin_pct": margin(ll, ls)}
    out.append(rec)
    md.append(f"| {run} | {Path(picked).name} | {pl:.2f} | {ps:.2f} | {margin(pl, ps):+.1f}% | {Path(last).name} | {ll:.2f} | {margin(ll, ls):+.1f}% |")

def stat(recs, key):
    v = [r[key] for r in recs if r[key] is not None]
    if not v:
        return None
    return statistics.mean(v), (statistics.stdev(v) if len(v) > 1 else 0.0), min(v), max(v)

md.append("")
lines = [(out, "picked_margin_pct", "recipe, picked checkpoint"), (out, "last_margin_pct", "recipe, last checkpoint (no pick)")]
if base:
    lines.append((base, "margin_pct", "baseline"))
for recs, key, what in lines:
    if stat(recs, key) is None:
        continue
    m, sd, lo, hi = stat(recs, key)
    k = sum(r[key] is not None for r in recs)
    md.append(f"- {what}: margin over the sweep {m:+.1f}% (sd {sd:.1f} over {k} training seeds; {lo:+.1f}% to {hi:+.1f}%)")
summary = {what: dict(zip(["mean", "sd", "min", "max"], stat(recs, key))) for recs, key, what in lines if stat(recs, key)}
Path(f"results/patrol/{preset}-recipe-seeds.json").write_text(json.dumps({"preset": preset, "runs": out, "baseline": base, "summary": summary}, indent=1) + "\n")
Path(f"results/patrol/{preset}-recipe-seeds.md").write_text("\n".join(md) + "\n")
print("\n".join(md))
PY
