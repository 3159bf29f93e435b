#!/usr/bin/env python3
"""Summarises a scripts/psro.sh run: per round, the worst case (utility against the best-response
attacker, `gsg eval exploit`, final measurement mean and standard error) of the round's
allocation on the round's patrol, of the previous round's allocation on the new patrol, and of a
uniform defender on the same patrol; writes OUT/psro.{md,csv} and the train_log curves of the
fine-tuned patrols (`gsg eval curves`). Standard library only.

Usage: scripts/psro_summary.py OUT
"""
import csv
import json
import os
import re
import subprocess
import sys

out = sys.argv[1]
gsg = os.environ.get("GSG_BIN", "target/release/gsg")


def br(path):
    if not os.path.exists(path):
        return None
    with open(path) as f:
        j = json.load(f)
    return j["value"], j["value_se"], j["attackers"]


def fmt(v):
    return "" if v is None else f"{v[0]:.2f} ± {v[1]:.2f}"


def cells(v):
    return "" if v is None else " ".join(f"({c['row']},{c['col']})" for c in v[2])


rounds = sorted(int(m.group(1)) for d in os.listdir(out) if (m := re.fullmatch(r"round-(\d+)", d)))
rows = []
for r in rounds:
    d = os.path.join(out, f"round-{r}")
    info = json.load(open(os.path.join(d, "round.json"))) if os.path.exists(os.path.join(d, "round.json")) else {}
    rows.append({
        "round": r,
        "patrol": info.get("patrol", ""),
        "alloc": info.get("alloc", ""),
        "worst_case": br(os.path.join(d, "exploit.json")),
        "previous_alloc_worst_case": br(os.path.join(d, "exploit_before.json")),
        "uniform_defender_worst_case": br(os.path.join(d, "uniform.json")),
    })

with open(os.path.join(out, "psro.csv"), "w", newline="") as f:
    w = csv.writer(f)
    cols = ["worst_case", "previous_alloc_worst_case", "uniform_defender_worst_case"]
    w.writerow(["round", "patrol", "alloc"] + [f"{c}_{k}" for c in cols for k in ("mean", "se")] + ["best_response_cells"])
    for row in rows:
        vals = []
        for c in cols:
            v = row[c]
            vals += ["", ""] if v is None else [f"{v[0]:.4f}", f"{v[1]:.4f}"]
        w.writerow([row["round"], row["patrol"], row["alloc"]] + vals + [cells(row["worst_case"])])

md = [
    f"# Closing the loop: {out}",
    "",
    "Worst case = defender utility against the best-response attacker allocation (`gsg eval exploit`,",
    "final 500 new episodes, mean ± standard error); higher is better for the defender.",
    "",
    "| round | allocation on its patrol (worst case) | best-response cells | previous round's allocation on this patrol | uniform defender on this patrol |",
    "|---|---|---|---|---|",
]
for row in rows:
    md.append(f"| {row['round']} | {fmt(row['worst_case'])} | {cells(row['worst_case'])} | "
              f"{fmt(row['previous_alloc_worst_case'])} | {fmt(row['uniform_defender_worst_case'])} |")
ctl = os.path.join(out, "control")
if os.path.isdir(ctl):
    md.append(f"| control (fine-tuned on uniform allocations) | | | "
              f"{fmt(br(os.path.join(ctl, 'exploit_before.json')))} | {fmt(br(os.path.join(ctl, 'uniform.json')))} |")
    with open(os.path.join(out, "psro.csv"), "a", newline="") as f:
        vals = []
        for name in ("exploit_before.json", "uniform.json"):
            v = br(os.path.join(ctl, name))
            vals += ["", ""] if v is None else [f"{v[0]:.4f}", f"{v[1]:.4f}"]
        csv.writer(f).writerow(["control", os.path.join(ctl, "patrol"), "", "", ""] + vals + [""])
series = [f"round {r}={os.path.join(out, f'round-{r}', 'patrol', 'train_log.csv')}" for r in rounds
          if os.path.exists(os.path.join(out, f"round-{r}", "patrol", "train_log.csv"))]
if series and os.path.exists(gsg):
    png = os.path.join(out, "finetune_curves.png")
    csvs = []
    # train_log.csv has `episode`, not `iteration`: write a copy with an iteration column.
    for s in series:
        label, path = s.split("=", 1)
        tmp = path.replace("train_log.csv", "train_log_iter.csv")
        with open(path) as src, open(tmp, "w", newline="") as dst:
            rd = csv.DictReader(src)
            wr = csv.writer(dst)
            wr.writerow(["iteration", "utility"])
            for k, rec in enumerate(rd):
                wr.writerow([k, rec["utility"]])
        csvs.append(f"{label}={tmp}")
    subprocess.run([gsg, "eval", "curves", "--column", "utility", "--window", "200", "--title",
                    "fine-tuning: training episodes' defender utility", "--out", png] + csvs, check=True)
    md += ["", "![fine-tuning curves](finetune_curves.png)"]
open(os.path.join(out, "psro.md"), "w").write("\n".join(md) + "\n")
print("\n".join(md))
