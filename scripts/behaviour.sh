#!/usr/bin/env bash
# The behaviour report (gsg analyze, docs/behaviour.md) of every shipped patrol policy beside random
# patrol and the sweep heuristic, into results/behaviour/<name>/, and a summary of the paper's
# claims across settings in results/behaviour/README.md. Idempotent; a few seconds per setting.
# Environment: GSG_EPISODES (200 per seed), GSG_SEEDS (1,2,3), GSG_BIN (built if absent).
set -euo pipefail
cd "$(dirname "$0")/.."
gsg="${GSG_BIN:-target/release/gsg}"
if [ ! -x "$gsg" ]; then
  source scripts/torch-env.sh
  cargo build --release --locked -q -p gsg
fi
episodes="${GSG_EPISODES:-200}"
seeds="${GSG_SEEDS:-1,2,3}"
names=()
for d in policies/*/; do
  name="$(basename "$d")"
  [ -f "$d/manifest.json" ] || continue
  names+=("$name")
  scenario="${name%%-b*}"
  level=()
  if [[ "$name" =~ -b([0-9.]+)-k([0-9.]+)$ ]]; then level=(--beta "${BASH_REMATCH[1]}" --kappa "${BASH_REMATCH[2]}"); fi
  echo "== $name"
  "$gsg" analyze --scenario "$scenario" "${level[@]}" --policy "policies/$name" --episodes "$episodes" --seeds "$seeds" \
    --out "results/behaviour/$name" >/dev/null
done
python3 - "$episodes" "$seeds" "${names[@]}" <<'PY'
import json, sys
episodes, seeds, names = sys.argv[1], sys.argv[2], sys.argv[3:]
rows = []
for n in names:
    c = json.load(open(f"results/behaviour/{n}/claims.json"))
    learned = next(v for k, v in c.items() if k.startswith("learned"))
    s, t = learned["signal_more_when_ranger_far"], learned["notify_more_when_ranger_near"]
    def cell(x):
        if x["verdict"] == "no test":
            return "no test"
        return f"**{x['verdict']}** ({100*x['a']['p']:.1f}% vs {100*x['b']['p']:.1f}%, p {x['p_value']:.2g})"
    d = learned["mean_distance"]
    import os
    shots = " ".join(f"[{k}]({n}/snapshots/learned-{k}.png)" for k in ("strategic-signal", "near-notify")
                     if os.path.exists(f"results/behaviour/{n}/snapshots/learned-{k}.png")) or "none"
    rows.append(f"| [{n}]({n}/behaviour.md) | {cell(s)} | {cell(t)} | {learned['signals_per_episode']:.2f} | "
                f"{learned['flees_per_episode']:.3f} | {d['within_drones']:.2f} / {d['within_rangers']:.2f} / {d['drone_to_ranger']:.2f} | {shots} |")
def levels_table(names):
    """The learned policies of a family (ss-15, ms-15) side by side over beta = kappa."""
    import csv, os
    def shares(n):
        out = {}
        with open(f"results/behaviour/{n}/behaviour.csv") as f:
            for r in csv.DictReader(f):
                if r["column"].startswith("learned"):
                    k, m = int(r["k"]), int(r["n"])
                    a = out.setdefault((r["measure"], r["bin"] if r["measure"].endswith("after_detection") and r["bin"] in ("near", "far") else ""), [0, 0])
                    if r["bin"] in ("near", "far", ""):
                        a[0] += k
                        a[1] += m
        return out
    def pct(a):
        return f"{100 * a[0] / a[1]:.1f}% ({a[0]}/{a[1]})" if a and a[1] else "no data"
    lines = ["", "## How the learned patrols change with beta = kappa", "",
             "Detection and signal-observation uncertainty at 0 (the base setting), 0.25 and 0.75, for the",
             "families with shipped policies at every level (SR has none at 0.25 and 0.75, so the paper's",
             "\"less signalling in SR as uncertainty grows\" cannot be checked here). Shares pool the near",
             "and far detections; \"without\" is every drone-step not following its own detection.", "",
             "| policy | beta = kappa | signal after a detection | notify after a detection | signal without | notify without | signals per episode | flees per episode |",
             "|---|---|---|---|---|---|---|---|"]
    for fam in ("ss-15", "ms-15"):
        for name, level in ((fam, "0"), (f"{fam}-b0.25-k0.25", "0.25"), (f"{fam}-b0.75-k0.75", "0.75")):
            if name not in names or not os.path.exists(f"results/behaviour/{name}/behaviour.csv"):
                continue
            sh = shares(name)
            sa = [sum(x) for x in zip(sh.get(("signal_after_detection", "near"), [0, 0]), sh.get(("signal_after_detection", "far"), [0, 0]))]
            na = [sum(x) for x in zip(sh.get(("notify_after_detection", "near"), [0, 0]), sh.get(("notify_after_detection", "far"), [0, 0]))]
            c = json.load(open(f"results/behaviour/{name}/claims.json"))
            learned = next(v for k, v in c.items() if k.startswith("learned"))
            lines.append(f"| [{name}]({name}/behaviour.md) | {level} | {pct(sa)} | {pct(na)} | "
                         f"{pct(sh.get(('signal_without_detection', '')))} | {pct(sh.get(('notify_without_detection', '')))} | "
                         f"{learned['signals_per_episode']:.2f} | {learned['flees_per_episode']:.3f} |")
    return "\n".join(lines) + "\n"

with open("results/behaviour/README.md", "w") as f:
    f.write(f"""# Behaviour of the shipped patrol policies (learned column)

`scripts/behaviour.sh`: `gsg analyze` of every shipped policy, {episodes} episodes per seed, seeds {seeds},
uniform random allocations (docs/behaviour.md). The paper's strategic-signalling claim as two
one-sided tests at the 5% level, after a drone's own detection, ranger near = at most 3 cells:
P(signal | far) > P(signal | near), and P(notify | near) > P(notify | far). Each folder compares the
learned policy with random patrol and the sweep heuristic on the same episodes; the last column
links the learned policy's first strategic signal (signal after its own detection, rangers far)
and first notify with a ranger near, drawn in the paper's style (each folder's `snapshots/`).

| policy | signal more when ranger far | notify more when ranger near | signals per episode | flees per episode | mean distance within drones / within rangers / drone to ranger | first moments |
|---|---|---|---|---|---|---|
""" + "\n".join(rows) + "\n" + levels_table(names))
print("results/behaviour/README.md written")
PY
