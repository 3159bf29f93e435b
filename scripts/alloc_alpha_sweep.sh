#!/usr/bin/env bash
# coPO's step size (issue: "coPO that is more than PG"): for each setting, one shared embedding,
# then coPO and PG at each actor learning rate alpha with several training seeds, each judged by
# its co-trained utility and its worst case (`gsg eval exploit`). Resumable: a finished run or
# evaluation is skipped. Summarise with scripts/alloc_alpha_summary.py.
# Environment: GSG_SWEEP_OUT (runs/alpha-sweep), GSG_SWEEP_SETTINGS (ss-10 ms-10),
# GSG_SWEEP_ALPHAS (3e-5 1e-4 3e-4 1e-3), GSG_SWEEP_SEEDS (0 1 2), GSG_SWEEP_ALGOS (copo pg),
# GSG_SWEEP_ITERATIONS (3000), GSG_SWEEP_ATTACKER_LR (unset: the attacker steps with alpha, the
# paper's single step; set:
# every run's attacker steps with it, and run folders are named <algo>-a<alpha>-aa<attacker lr>),
# GSG_SWEEP_EMBED_CONFIG (an embedding config TOML for `gsg train embed`, e.g. attacker = "cells").
set -euo pipefail
cd "$(dirname "$0")/.."
gsg="${GSG_BIN:-target/release/gsg}"
out="${GSG_SWEEP_OUT:-runs/alpha-sweep}"
iters="${GSG_SWEEP_ITERATIONS:-3000}"
for s in ${GSG_SWEEP_SETTINGS:-ss-10 ms-10}; do
  emb="$out/$s/embedding"
  ecfg=()
  [ -n "${GSG_SWEEP_EMBED_CONFIG:-}" ] && ecfg=(--embed-config "$GSG_SWEEP_EMBED_CONFIG")
  [ -f "$emb/embedding.json" ] || "$gsg" train embed --scenario "$s" "${ecfg[@]}" --out "$emb"
  for alpha in ${GSG_SWEEP_ALPHAS:-3e-5 1e-4 3e-4 1e-3}; do
    aa="${GSG_SWEEP_ATTACKER_LR:-}"
    tag="a$alpha${aa:+-aa$aa}"
    cfg="$out/$s/alpha-$tag.toml"
    # Unset: the paper's single alpha for both sides.
    printf 'actor_lr = %s\nattacker_lr = %s\n' "$alpha" "${aa:-$alpha}" > "$cfg"
    for algo in ${GSG_SWEEP_ALGOS:-copo pg}; do
      for seed in ${GSG_SWEEP_SEEDS:-0 1 2}; do
        dir="$out/$s/$algo-$tag/seed-$seed"
        if [ ! -f "$dir/timing.json" ]; then
          echo "== $s $algo alpha $alpha${aa:+ attacker $aa} seed $seed"
          "$gsg" train alloc --algo "$algo" --scenario "$s" --patrol-policy "policies/$s" --embedding "$emb" \
            --config "$cfg" --iterations "$iters" --seed "$seed" --quiet --out "$dir"
        fi
        if [ ! -f "$dir/exploit.json" ]; then
          "$gsg" eval exploit --scenario "$s" --alloc-policy "$dir" --patrol-policy "policies/$s" \
            --json "$dir/exploit.json.tmp" > "$dir/exploit.txt" 2> "$dir/exploit.log"
          mv "$dir/exploit.json.tmp" "$dir/exploit.json"
          head -1 "$dir/exploit.txt" >/dev/null
          grep "worst case" "$dir/exploit.txt" || true
        fi
      done
    done
  done
done
echo "sweep in $out"
