#!/usr/bin/env bash
# Regenerates the results folder from the shipped policies (no training): the paper's Tables 1
# and 2 with exploitability and time to converge, the attack heatmaps (Fig. 6) and the
# uncertainty sweep (Fig. 5), as Markdown, CSV and PNG under results/.
# Installs what it needs (the cached PyTorch for tch), builds the release binary, then runs
#   gsg eval table --grid 10 ...   -> results/10x10/table.{md,csv}, heatmap_*.png
#   gsg eval table --grid 15 ...   -> results/15x15/table.{md,csv}, heatmap_*.png
#   gsg eval sweep --grid 15 ...   -> results/15x15/uncertainty_sweep.{md,csv,png}
#   gsg eval geometry --grid 15 ...-> results/15x15/geometry.{md,csv}, geometry_*.png
#   scripts/behaviour.sh           -> results/behaviour/<policy>/ and its README (gsg analyze)
# One libtorch thread per job. The 10x10 table took 3-7 min on 2026-12-15 (2 cores, other load);
# the 15x15 table with honest best responses (225 cells x 100 episodes per defender, pairs for
# two attackers) takes hours: on 2026-12-17, two jobs on 2 cores beside other work, SS and SR
# (30 defenders and their cross-play) took 70 min. It resumes from its cache. Idempotent.
# Environment: GSG_RESULTS_OUT (default results), GSG_EPISODES (150), GSG_SEEDS (5), GSG_JOBS
# (settings evaluated at once by `eval table`, one thread each; default 2, the files do not
# depend on it), GSG_EVAL_CACHE (results/eval-cache: every measurement of `eval table` is kept
# there, one small JSON file each, keyed by the policies' files and the measuring code's version
# (src/cmd/measure_cache.rs, MEASUREMENT); the folder is committed with the tables, so a table that
# takes longer than one sitting resumes on another machine from the last commit, and each
# setting's entries no longer used (policies since replaced) are pruned once its table is complete).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/torch-env.sh
cargo build --release --locked
gsg=target/release/gsg
out="${GSG_RESULTS_OUT:-results}"
episodes="${GSG_EPISODES:-150}"
seeds="${GSG_SEEDS:-5}"
for grid in 10 15; do
  "$gsg" eval table --grid "$grid" --settings SS,SR,MS,MR --algos random,pg,optgradfp,lp,copo \
    --episodes "$episodes" --seeds "$seeds" --jobs "${GSG_JOBS:-2}" \
    --cache "${GSG_EVAL_CACHE:-results/eval-cache}" --prune-cache --out "$out"
done
"$gsg" eval sweep --grid 15 --settings SS,MS --levels 0,0.25,0.75 --episodes "$episodes" \
  --seeds "$(seq -s, 1 "$seeds")" --out "$out"
"$gsg" eval geometry --grid 15 --settings SS,SR,MS,MR --levels 0,0.25,0.75 --out "$out"
# The behaviour reports of every shipped patrol (minutes; always into results/behaviour).
GSG_BIN="$gsg" GSG_EPISODES=200 GSG_SEEDS=1,2,3 scripts/behaviour.sh
echo "results written to $out/10x10, $out/15x15 and results/behaviour"
