#!/usr/bin/env bash
# The main job (README): installs what it needs, builds gsg, and runs a patrol as the ROS 2 graph:
# `gsg launch` starts the world, the allocator and every drone, ranger and attacker as separate
# nodes (processes) on DDS, in a private network namespace, records every topic as a rosbag2 bag
# (MCAP storage; `gsg bag info`, `gsg render`, `ros2 bag info` open it) and writes the episode
# trace, both into a fresh run folder under runs/. GSG_NO_RECORD=1 skips the recording.
#
# Default: the embedded scenario ss-15 with its shipped policies (`gsg launch --policy shipped
# --alloc-policy shipped`: policies/ss-15, else the first policies/* folder trained on the
# scenario's grid, none: a clear error; policies/alloc/ss-15/copo/seed-0, else uniform).
# Extra arguments go to `gsg launch` (e.g. --episodes 20 --seed 3 --host-network); set
# GSG_SCENARIO to play another scenario, GSG_POLICY / GSG_ALLOC_POLICY to use other policy
# folders, GSG_BIN to use a prebuilt gsg binary.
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
# `shipped`: gsg launch resolves the scenario's shipped patrol and allocation policies (one rule,
# gsg_learn::shipped; it says which folders it took, and names the command to train a missing one).
policy="${GSG_POLICY:-shipped}"
alloc="${GSG_ALLOC_POLICY:-shipped}"
run="runs/$(date -u +%Y%m%dT%H%M%SZ)"
mkdir -p "$run"
echo "patrol: scenario $scenario, patrol policy $policy, allocation policy $alloc, run folder $run"
[ $# -gt 0 ] || set -- --episodes 10 --seed 0
record=(--record "$run/bag")
[ "${GSG_NO_RECORD:-0}" = 1 ] && record=()
"$gsg" launch --scenario "$scenario" --policy "$policy" --alloc-policy "$alloc" --trace "$run/trace.jsonl" "${record[@]}" "$@"
echo "run folder: $run (trace.jsonl${record:+, bag/: gsg bag info $run/bag; gsg render $run/bag --episode 0 --out $run/episode0.gif})"
