#!/usr/bin/env python3
"""The co-trained figures of one setting's allocation policies, as a Markdown table.

Reads DIR/<algo>/seed-<k>/alloc_manifest.json (each one's `evaluation`: the defender against its
co-trained attacker, 150 episodes x seeds 101-103) and timing.json (time to converge), as
scripts/train_alloc.sh writes them. The worst case (against a best response) and cross-play are
`gsg eval table`'s (scripts/results.sh), not these.
Usage: scripts/alloc_cotrained.py DIR   e.g. scripts/alloc_cotrained.py policies/alloc/ss-15
"""
import json
import statistics
import sys
from pathlib import Path

ALGOS = ["random", "pg", "optgradfp", "lp", "copo"]


def main(root: Path) -> int:
    print("| algorithm | " + " | ".join(f"seed {k}" for k in range(3)) + " | mean (sd) | time to converge (s) |")
    print("|---|---|---|---|---|---|")
    for algo in ALGOS:
        if not (root / algo).is_dir():
            continue
        utils, times = [], []
        for k in range(3):
            s = root / algo / f"seed-{k}"
            if not (s / "timing.json").exists():  # not (yet) trained
                utils.append(None)
                continue
            man = s / "alloc_manifest.json"
            # LP is scored by `gsg eval table` only (its folder has lp_policy.json, no evaluation).
            ev = (json.loads(man.read_text()).get("evaluation") or {}) if man.exists() else {}
            utils.append(ev.get("utility", {}).get("mean"))
            t = s / "timing.json"
            if t.exists():
                times.append(json.loads(t.read_text()).get("time_to_converge_s"))
        cells = [f"{u:.2f}" if u is not None else "-" for u in utils]
        known = [u for u in utils if u is not None]
        mean = f"{statistics.mean(known):.2f} ({statistics.stdev(known):.2f})" if len(known) > 1 else "-"
        tt = [t for t in times if t is not None]
        span = f"{min(tt):.0f}-{max(tt):.0f}" if tt else "-"
        print(f"| {algo} | " + " | ".join(cells) + f" | {mean} | {span} |")
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    sys.exit(main(Path(sys.argv[1])))
