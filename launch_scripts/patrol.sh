#!/usr/bin/env bash
# The main job (README): installs what it needs, builds gsg, and runs a patrol as the ROS 2 graph:
# `gsg launch` starts the world, the allocator and every drone, ranger and attacker as separate
# nodes (processes) on DDS, in a private network namespace, records every topic as a rosbag2 bag
# (MCAP storage; `gsg bag info`, `gsg render`, `ros2 bag info` open it) and writes the episode
# trace, both into a fresh run folder under runs/. GSG_NO_RECORD=1 skips the recording.
#
# Default: the embedded scenario ss-15 with the shipped policy policies/ss-15; when that is not
# there, the first policies/* folder trained on the scenario's grid; none: a clear error.
# Extra arguments go to `gsg launch` (e.g. --episodes 20 --seed 3 --host-network); set
# GSG_SCENARIO to play another scenario, GSG_POLICY to use another policy folder, GSG_BIN to use a
# prebuilt gsg binary.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/torch-env.sh
# GSG_BIN=path: use this gsg binary instead of building the release one.
gsg="${GSG_BIN:-}"
if [ -z "$gsg" ]; then
  cargo build --release --locked -q -p gsg
  gsg=./target/release/gsg
fi
scenario="${GSG_SCENARIO:-ss-15}"
policy="${GSG_POLICY:-}"
if [ -z "$policy" ]; then
  grid="$("$gsg" scenario show "$scenario" | sed -n 's/^grid *= *\([0-9]*\).*/\1/p' | head -n 1)"
  [ -n "$grid" ] || { echo "patrol.sh: cannot read the grid of scenario $scenario" >&2; exit 2; }
  candidates=()
  [ -f "policies/$scenario/manifest.json" ] && candidates+=("policies/$scenario")
  for d in policies/*/; do
    d="${d%/}"
    [ -f "$d/manifest.json" ] && candidates+=("$d")
  done
  for d in "${candidates[@]}"; do
    g="$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["scenario"]["park"]["grid"])' "$d/manifest.json" 2>/dev/null || true)"
    if [ "$g" = "$grid" ]; then policy="$d"; break; fi
  done
  if [ -z "$policy" ]; then
    echo "patrol.sh: no trained patrol policy for the ${grid}x${grid} grid of $scenario under policies/ (need a folder with manifest.json;" >&2
    echo "  train one: $gsg train patrol --scenario $scenario --out policies/$(basename "${scenario%.toml}"), or set GSG_POLICY=DIR)" >&2
    exit 1
  fi
fi
run="runs/$(date -u +%Y%m%dT%H%M%SZ)"
mkdir -p "$run"
echo "patrol: scenario $scenario, policy $policy, run folder $run"
[ $# -gt 0 ] || set -- --episodes 10 --seed 0
# Learned deployments when an allocation policy is shipped for the scenario (GSG_ALLOC_POLICY=DIR
# to choose one), else the allocator serves uniform ones (it says which).
alloc="${GSG_ALLOC_POLICY:-}"
name="$(basename "${scenario%.toml}")"
# The served coPO policy: training seed 0 of policies/alloc/<name>/copo/seed-<k>, or the folder itself.
if [ -z "$alloc" ]; then
  for d in "policies/alloc/$name/copo/seed-0" "policies/alloc/$name/copo"; do
    if [ -f "$d/alloc_manifest.json" ]; then alloc="$d"; break; fi
  done
fi
alloc_args=()
[ -n "$alloc" ] && alloc_args=(--alloc-policy "$alloc")
echo "patrol: deployments from ${alloc:-the uniform allocation (no allocation policy shipped for $name)}"
record=(--record "$run/bag")
[ "${GSG_NO_RECORD:-0}" = 1 ] && record=()
"$gsg" launch --scenario "$scenario" --policy "$policy" --trace "$run/trace.jsonl" "${alloc_args[@]}" "${record[@]}" "$@"
echo "run folder: $run (trace.jsonl${record:+, bag/: gsg bag info $run/bag; gsg render $run/bag --episode 0 --out $run/episode0.gif})"
