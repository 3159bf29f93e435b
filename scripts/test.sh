#!/usr/bin/env bash
# The test command (README): installs what it needs (the cached PyTorch for tch), then checks
# formatting, lints with warnings as errors, and runs every test of the workspace (unit,
# integration, property, determinism, the independent trace checker on every preset, recorded
# bags read by the independent Python readers, real rclpy peers of the ROS 2 graph, the main job's
# bag opened in Foxglove Studio's web build in headless chromium).
# Idempotent; safe to run on a fresh machine or a clean clone.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/torch-env.sh

# Each stage's wall time, printed at the end (and after a failure, up to the failing stage).
stage_name="" stage_start=$SECONDS total_start=$SECONDS
stage_times=()
stage() {
  [ -z "$stage_name" ] || stage_times+=("$(printf '%5d s  %s' $((SECONDS - stage_start)) "$stage_name")")
  stage_name="$1" stage_start=$SECONDS
  echo "== $1"
}
report_times() {
  local rc=$?
  [ -z "$stage_name" ] || stage_times+=("$(printf '%5d s  %s%s' $((SECONDS - stage_start)) "$stage_name" "$([ $rc = 0 ] || echo '  (failed)')")")
  echo "== stage times (total $((SECONDS - total_start)) s)"
  printf '%s\n' "${stage_times[@]}"
}
trap report_times EXIT

stage "cargo fmt --check"
cargo fmt --all -- --check
stage "cargo clippy -D warnings"
cargo clippy --workspace --all-targets --locked -- -D warnings
stage "trace checker self-test (python, standard library)"
python3 -m unittest -q tests/test_trace_check_selftest.py
stage "python test peers (Cyclone DDS, mcap, mcap-ros2-support, rosbags; cached venv)"
peer_py="$(tests/peers/setup.sh)"
stage "bag checker self-test (mcap + mcap-ros2-support + rosbags on a rosbags-written bag)"
"$peer_py" tests/peers/test_bag_check.py
stage "cargo test"
cargo test --workspace --locked
stage "DDS peers: message classes generated from msgs/*.msg (Cyclone DDS, python)"
"$peer_py" -m unittest discover -s tests/peers -p 'test_msggen.py'
stage "DDS wire smoke: ros2-client <-> Cyclone DDS in a private network namespace"
tests/peers/wire_smoke.sh 8
tests/peers/service_smoke.sh 8
stage "DDS discovery burst: processes creating endpoints while hundreds of remote writers are discovered do not deadlock (the vendored RustDDS patch), in a private network namespace"
tests/peers/discovery_burst.sh 10
stage "RTPS census: no periodic heartbeats to best-effort readers, and --copies 2 sends each per-step sample twice to best-effort readers only (the vendored RustDDS patches), counted on the graph's loopback"
tests/peers/heartbeat_census.sh 8
stage "ROS 2 graph <-> Cyclone DDS: node list, every topic, a tele-operated ranger, the allocator service (both mappings)"
tests/peers/graph_interop.sh 2
stage "ROS 2 Jazzy (rclpy on Fast DDS, gsg_msgs built by colcon; cached venv): discovery with type hashes, every topic, parameters, the allocator service, a tele-operated drone and ranger, a visitor, the dashboard, trace = in-process"
tests/peers/rclpy_graph.sh 2
stage "golden CDR bytes of the standard types (tests/golden/cdr.jsonl) decode in rosidl to the messages msgs/src/tests.rs compares ours with"
(source "$(scripts/setup-ros-jazzy.sh)" && "$GSG_ROS_PYTHON" tests/peers/cdr_golden.py --check tests/golden/cdr.jsonl)
stage "DDS Security across implementations: Debian's Cyclone DDS 0.10.2 with its security plugins, on two enclaves of a gsg keystore, reads the secured graph's world states and gets (bad) actions to the world; trace = in-process (cached packages and venv)"
tests/peers/cyclone_security.sh
stage "three hosts: the graph over three network namespaces on a bridge (gsg launch --only), trace = in-process"
tests/peers/multihost.sh 5
stage "lossy links and partitions: the three hosts at 10% and 30% UDP loss (30% with --copies 2) and each host cut off for 2 s (nftables in the test's namespaces): exact lockstep keeps trace = in-process, realtime marks the degraded steps; the secured graph with the drones' host unheard for its first 15 s still authenticates (trace = in-process)"
tests/peers/lossy.sh 5
stage "Foxglove Studio (web build 1.48.0 in headless chromium, puppeteer-core; cached npm packages) with docs/foxglove/gsg-patrol-layout.json: the main job's bag, every panel shows its data; a live graph through gsg launch --foxglove, the panels update and equal the trace"
tests/foxglove/run.sh 4
stage "ROS 2 launch file: launch_scripts/patrol.launch.py against stand-ins of the launch API, its processes run"
tests/peers/launch_file_check.sh
