#!/usr/bin/env python3
"""Summarises scripts/alloc_alpha_sweep.sh runs: per setting, attacker representation, algorithm
and variant (the run folder's name after the algorithm: `a<alpha>[-aa<attacker lr>]`, or any
other), over training seeds, the co-trained utility (the run's own evaluation), the worst case
(`gsg eval exploit`: utility against the best-response attacker), coPO's correction ratios and how
much the policies still move in the second half of training. Writes OUT/alpha_sweep.{md,csv} and
learning curves (seed 0 of every variant side by side) with `gsg eval curves`. Standard library
only.

Usage: scripts/alloc_alpha_summary.py OUT SWEEP_DIR [SWEEP_DIR ...]
"""
import csv
import json
import math
import os
import re
import statistics as st
import subprocess
import sys

out = sys.argv[1] if len(sys.argv) > 1 else "results/alpha_sweep"
sweeps = sys.argv[2:] or ["runs/alpha-sweep"]
gsg = os.environ.get("GSG_BIN", "target/release/gsg")
os.makedirs(out, exist_ok=True)


def ms(xs):
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    if not xs:
        return None, None
    return st.mean(xs), (st.stdev(xs) if len(xs) > 1 else 0.0)


def fmt(m, s):
    return "-" if m is None else f"{m:.2f} ± {s:.2f}"


def second_half(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    half = rows[len(rows) // 2:]
    ratio_d = st.median(float(r["ratio_defender"]) for r in half)
    ratio_a = st.median(float(r["ratio_attacker"]) for r in half)
    # How the attacker's mean moves: path length and net displacement over the second half.
    pts = [(float(r["attacker_mean_0"]), float(r["attacker_mean_1"])) for r in half]
    path = sum(math.dist(a, b) for a, b in zip(pts, pts[1:]))
    net = math.dist(pts[0], pts[-1]) if pts else 0.0
    # Oscillation of the game value: sd of 100-iteration block means of the payoff.
    pay = [float(r["payoff"]) for r in half]
    blocks = [st.mean(pay[i:i + 100]) for i in range(0, len(pay) - 99, 100)]
    return ratio_d, ratio_a, path, net, (st.stdev(blocks) if len(blocks) > 1 else 0.0)


rows = []
for sweep, setting in sorted((sw, st_) for sw in sweeps for st_ in os.listdir(sw)):
    sdir = os.path.join(sweep, setting)
    if not os.path.isdir(sdir):
        continue
    for run in sorted(os.listdir(sdir)):
        if not os.path.isdir(os.path.join(sdir, run)) or "-" not in run or run == "embedding":
            continue
        # The representations, from the first seed's manifest: "defender / attacker".
        try:
            first = sorted(d for d in os.listdir(os.path.join(sdir, run)) if d.startswith("seed-"))[0]
            e = json.load(open(os.path.join(sdir, run, first, "alloc_manifest.json")))["embed"]
            short = {"autoencoder": "ae", "coordinates": "coordinates", "cells": "cells"}
            attacker = f"{short.get(e['defender'], e['defender'])} / {short.get(e['attacker'], e['attacker'])}"
        except (OSError, ValueError, KeyError, IndexError):
            attacker = "?"
        algo, variant = run.split("-", 1)
        m = re.fullmatch(r"a([0-9.e+-]+?)(?:-aa([0-9.e+-]+))?", variant)
        alpha = (m.group(1) + (f" / {m.group(2)}" if m.group(2) else "")) if m else variant
        seeds = sorted(d for d in os.listdir(os.path.join(sdir, run)) if d.startswith("seed-"))
        co, worst, rd, ra, path, net, osc, conv, done = [], [], [], [], [], [], [], [], []
        for sd in seeds:
            d = os.path.join(sdir, run, sd)
            try:
                man = json.load(open(os.path.join(d, "alloc_manifest.json")))
                ex = json.load(open(os.path.join(d, "exploit.json")))
            except (OSError, ValueError):
                continue
            done.append(sd)
            co.append(man["evaluation"]["utility"]["mean"])
            worst.append(ex["value"])
            conv.append(man["training"].get("converged_at"))
            a, b, p, n, o = second_half(os.path.join(d, "alloc_log.csv"))
            rd.append(a), ra.append(b), path.append(p), net.append(n), osc.append(o)
        if not done:
            continue
        rows.append(dict(setting=setting, attacker=attacker, run=os.path.join(sdir, run), algo=algo, alpha=alpha, seeds=len(done), co=ms(co), worst=ms(worst),
                         ratio_d=ms(rd), ratio_a=ms(ra), path=ms(path), net=ms(net), osc=ms(osc),
                         conv=ms([c for c in conv if c is not None])))

rows.sort(key=lambda r: (r["setting"], r["attacker"], r["alpha"], r["algo"]))
with open(os.path.join(out, "alpha_sweep.csv"), "w") as f:
    w = csv.writer(f)
    w.writerow(["setting", "attacker", "algo", "variant", "training_seeds", "worst_case_mean", "worst_case_sd", "cotrained_mean",
                "cotrained_sd", "ratio_defender", "ratio_attacker", "attacker_path_2nd_half", "attacker_net_2nd_half",
                "payoff_block_sd_2nd_half", "converged_at"])
    for r in rows:
        w.writerow([r["setting"], r["attacker"], r["algo"], r["alpha"], r["seeds"], *[f"{x:.4f}" if x is not None else "" for x in
                    (*r["worst"], *r["co"], r["ratio_d"][0], r["ratio_a"][0], r["path"][0], r["net"][0], r["osc"][0],
                     r["conv"][0])]])
md = ["# coPO's step size: the alpha sweep", "",
      f"`scripts/alloc_alpha_sweep.sh` then `scripts/alloc_alpha_summary.py` (runs in {', '.join(sweeps)}). Per setting, attacker representation, algorithm "
      "and actor learning rate alpha (`a / b`: the defender's a, the attacker's b): mean ± sd over training seeds of the **worst case** (utility against the "
      "best-response attacker, `gsg eval exploit`) and of the co-trained utility (against its own attacker, 3 x 150 "
      "episodes); coPO's correction ratios alpha|D g|/|g| (median over the second half of training); how far the "
      "attacker policy's mean travels in the second half (path) against how far it gets (net): a path much longer "
      "than the net displacement is a policy going round; the sd of 100-iteration payoff means in the second half.",
      "", "| setting | defender / attacker | algo | alpha (or variant) | seeds | **worst case** | co-trained | ratio d | ratio a | attacker path / net | payoff sd | converged at |",
      "|---|---|---|---|---|---|---|---|---|---|---|---|"]
for r in rows:
    md.append(f"| {r['setting']} | {r['attacker']} | {r['algo']} | {r['alpha']} | {r['seeds']} | {fmt(*r['worst'])} | {fmt(*r['co'])} | "
              f"{r['ratio_d'][0]:.3f} | {r['ratio_a'][0]:.3f} | {r['path'][0]:.2f} / {r['net'][0]:.2f} | {r['osc'][0]:.2f} | "
              f"{'-' if r['conv'][0] is None else int(r['conv'][0])} |")
# Learning curves: coPO and PG of seed 0 at each alpha, payoff and the attacker's mean.
for setting in sorted({r["setting"] for r in rows}):
    for column in ["payoff", "attacker_mean_0"]:
        series = []
        for r in rows:
            if r["setting"] != setting:
                continue
            log = os.path.join(r["run"], "seed-0", "alloc_log.csv")
            if os.path.exists(log):
                label = f"{r['algo']} {r['alpha']}" + ("" if r["attacker"] == "ae / coordinates" else f" ({r['attacker']})")
                series.append(f"{label}={log}")
        png = os.path.join(out, f"curves_{setting}_{column}.png")
        if series:
            subprocess.run([gsg, "eval", "curves", "--column", column, "--window", "100", "--title",
                            f"{setting}: {column}, training seed 0", "--out", png, *series], check=True)
            md += ["", f"![{setting} {column}](curves_{setting}_{column}.png)"]
open(os.path.join(out, "alpha_sweep.md"), "w").write("\n".join(md) + "\n")
print("\n".join(md))
