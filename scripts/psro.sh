#!/usr/bin/env bash
# Closing the loop the paper leaves open (docs/allocation.md, "Closing the loop"): for a few
# rounds, fine-tune the patrol on the allocation policy's deployments, then re-solve the
# allocation on the fine-tuned patrol; every round is judged by its worst case (gsg eval exploit).
# Iterated best response on the patrol side, not full PSRO: no population, no meta-game.
#   OUT/round-0/                    the shipped patrol and allocation (exploit.json, uniform.json)
#   OUT/round-<r>/patrol/           the fine-tuned patrol of round r
#   OUT/round-<r>/exploit_before.json  the fine-tuned patrol with round r-1's allocation
#   OUT/round-<r>/alloc/            the allocation re-solved on it (same embedding, same seed)
#   OUT/round-<r>/exploit.json      its worst case; uniform.json: a uniform defender's
#   OUT/control/                    the same fine-tuning on uniform allocations, judged the same way
#   OUT/psro.md, psro.csv           the summary (scripts/psro_summary.py)
# Usage: scripts/psro.sh SCENARIO OUT [ROUNDS]   (one-attacker or two; default 3 rounds)
# Environment: GSG_PSRO_ALGO (copo), GSG_PSRO_SEED (0: the training seed of the allocation),
# GSG_PSRO_STEPS (100000 fine-tuning env steps a round), GSG_PSRO_UNIFORM (0.5: share of
# episodes with a uniform attacker), GSG_PSRO_ITERATIONS (3000), GSG_BIN (target/release/gsg).
set -euo pipefail
cd "$(dirname "$0")/.."
scenario="$1"; out="$2"; rounds="${3:-3}"
gsg="${GSG_BIN:-target/release/gsg}"
if [ ! -x "$gsg" ]; then
  source scripts/torch-env.sh
  cargo build --release --locked
fi
algo="${GSG_PSRO_ALGO:-copo}"; seed="${GSG_PSRO_SEED:-0}"
steps="${GSG_PSRO_STEPS:-100000}"; share="${GSG_PSRO_UNIFORM:-0.5}"
emb="policies/alloc/$scenario/embedding"
alloc="policies/alloc/$scenario/$algo/seed-$seed"
[ -d "$alloc" ] || alloc="policies/alloc/$scenario/$algo"
uniform="policies/alloc/$scenario/random/seed-0"
[ -d "$uniform" ] || uniform="policies/alloc/$scenario/random"
patrol="policies/$scenario"
alloc0="$alloc"
mkdir -p "$out/round-0"
exploit() { # exploit ALLOC PATROL JSON
  [ -f "$3" ] || "$gsg" eval exploit --scenario "$scenario" --alloc-policy "$1" --patrol-policy "$2" --json "$3.tmp" >"$3.log" 2>&1
  [ -f "$3" ] || mv "$3.tmp" "$3"
}
echo "== round 0: $patrol, $alloc"
exploit "$alloc" "$patrol" "$out/round-0/exploit.json"
exploit "$uniform" "$patrol" "$out/round-0/uniform.json"
printf '{"patrol": "%s", "alloc": "%s"}\n' "$patrol" "$alloc" >"$out/round-0/round.json"
for r in $(seq 1 "$rounds"); do
  d="$out/round-$r"
  echo "== round $r: fine-tune $patrol on $alloc ($steps steps, uniform attacker $share)"
  if [ ! -f "$d/patrol/manifest.json" ]; then
    "$gsg" train patrol --scenario "$scenario" --init "$patrol" --alloc-policy "$alloc" --uniform-attacker "$share" \
      --config scripts/finetune.toml --steps "$steps" --seed "$r" --eval-episodes 0 --quiet --out "$d/patrol"
  fi
  exploit "$alloc" "$d/patrol" "$d/exploit_before.json"
  echo "== round $r: re-solve the allocation ($algo, seed $seed) on $d/patrol"
  if [ ! -f "$d/alloc/timing.json" ]; then
    "$gsg" train alloc --algo "$algo" --scenario "$scenario" --patrol-policy "$d/patrol" --embedding "$emb" \
      --iterations "${GSG_PSRO_ITERATIONS:-3000}" --seed "$seed" --quiet --out "$d/alloc"
  fi
  exploit "$d/alloc" "$d/patrol" "$d/exploit.json"
  exploit "$uniform" "$d/patrol" "$d/uniform.json"
  printf '{"patrol": "%s", "alloc": "%s"}\n' "$d/patrol" "$d/alloc" >"$d/round.json"
  patrol="$d/patrol"; alloc="$d/alloc"
done
# Control: the same fine-tuning on uniform allocations (no allocation policy), so a change in the
# worst case can be told apart from what fine-tuning alone does to the patrol.
c="$out/control"
echo "== control: fine-tune policies/$scenario on uniform allocations ($steps steps)"
if [ ! -f "$c/patrol/manifest.json" ]; then
  "$gsg" train patrol --scenario "$scenario" --init "policies/$scenario" --config scripts/finetune.toml \
    --steps "$steps" --seed 1 --eval-episodes 0 --quiet --out "$c/patrol"
fi
exploit "$alloc0" "$c/patrol" "$c/exploit_before.json"
exploit "$uniform" "$c/patrol" "$c/uniform.json"
python3 scripts/psro_summary.py "$out"
