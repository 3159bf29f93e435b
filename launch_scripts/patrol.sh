#!/usr/bin/env bash
# The main job (README): installs what it needs, builds gsg, and runs a patrol.
# For now the patrol is the in-process simulation of the game core (random defender) with a
# trace written under runs/; the ROS 2 graph (world, agents, allocator, recorder) replaces it
# when it lands. Extra arguments go to `gsg simulate` (e.g. --scenario ms-15 --episodes 20).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/torch-env.sh
cargo build --release --locked -q -p gsg
run="runs/$(date -u +%Y%m%dT%H%M%SZ)"
mkdir -p "$run"
[ $# -gt 0 ] || set -- --scenario ss-15 --episodes 10 --seed 0
./target/release/gsg simulate --trace "$run/trace.jsonl" "$@"
echo "run folder: $run"
