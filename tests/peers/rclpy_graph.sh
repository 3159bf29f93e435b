#!/usr/bin/env bash
# The gsg graph with real ROS 2 Jazzy peers (rclpy 7.1.6 on rmw_fastrtps_cpp, gsg_msgs built by
# colcon; scripts/setup-ros-jazzy.sh) in one private network namespace (loopback only):
#   1. `gsg launch --without ranger_1,drone_0` with tests/peers/rclpy_peer.py (discovery with
#      type hashes, every topic decoded by rosidl's types, a late joiner, parameters incl. a
#      refused set, the allocator service, ranger_1 and drone_0 (signal and notify) tele-operated
#      from rclpy);
#   2. a second run, paced (`--rate`), with the shipped dashboard (dashboards/dashboard.py) attached
#      from the start (it must draw every episode) and tests/peers/rclpy_visitor.py joining after
#      the first episode and leaving mid-run; its DDS trace must equal `gsg simulate`'s;
#   3. ranger_1 tele-operated with actions only (tests/peers/rclpy_teleop.py, no team state): the
#      other defenders stop waiting for it after 3 steps, once in the run (nodes/src/agent.rs).
# Exits 0 only if both launches and every peer passed.
# Usage: tests/peers/rclpy_graph.sh [EPISODES]   (default 2)
#   GSG_BIN=path  use this gsg binary instead of building it (cargo build -p gsg)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
episodes="${1:-2}"

# One retry of the whole run, said out loud: in about 1 run in 6 rclpy's graph misses the world's
# ros_discovery_info and one parameter call of the world goes unanswered (docs/ros2.md, "Not
# yet"); two failures in a row fail the test.
if [ "${GSG_RCLPY_IN_NETNS:-}" != 1 ] && [ "${GSG_RCLPY_ATTEMPT:-}" = "" ]; then
  if GSG_RCLPY_ATTEMPT=1 "$0" "$episodes"; then exit 0; fi
  echo "rclpy_graph: attempt 1 FAILED (above); attempt 2"
  exec env GSG_RCLPY_ATTEMPT=2 "$0" "$episodes"
fi

source "$here/netns.sh"
if [ "${GSG_RCLPY_IN_NETNS:-}" != 1 ]; then
  envfile="$("$root/scripts/setup-ros-jazzy.sh")"
  GSG_BIN="$(built_bin rclpy_graph "${GSG_BIN:-}" target/debug/gsg -p gsg)"
  netns_reexec GSG_RCLPY_IN_NETNS=1 GSG_ROS_ENV="$envfile" GSG_BIN="$GSG_BIN" -- "$episodes"
  exit $?
fi

netns_up rclpy_graph
# shellcheck disable=SC1090
source "$GSG_ROS_ENV"
# Fast DDS's shared-memory transport needs /dev/shm segments shared by all peers; UDP on the
# namespace's loopback is what the gsg nodes speak anyway.
export FASTDDS_BUILTIN_TRANSPORTS=UDPv4
logs="$(mktemp -d)"
trap 'rm -rf "$logs"' EXIT

"$GSG_ROS_PYTHON" -u "$here/rclpy_peer.py" "$episodes" 180 >"$logs/peer.log" 2>&1 &
peer_pid=$!
"$GSG_BIN" launch --host-network --scenario ss-10 --episodes "$episodes" --seed 1 --without ranger_1,drone_0 \
  --step-timeout-ms 60000 >"$logs/launch.log" 2>&1 &
launch_pid=$!
# finish_after PEER LAUNCH: waits for the peer, then gives the launch 30 s to end by itself and
# stops it after that: a peer that tele-operates agents and gave up would otherwise leave the
# world waiting out its step timeout for every one of their steps. Sets peer_rc and launch_rc.
finish_after() {
  set +e
  wait "$1"; peer_rc=$?
  for _ in $(seq 300); do kill -0 "$2" 2>/dev/null || break; sleep 0.1; done
  kill -TERM "$2" 2>/dev/null && echo "rclpy_graph: the launch outlived its peer by 30 s; stopped"
  wait "$2"; launch_rc=$?
  set -e
}
finish_after "$peer_pid" "$launch_pid"
echo "---- gsg launch (no ranger_1, no drone_0), exit $launch_rc"; grep -v ' ready (' "$logs/launch.log" | tail -n 8
echo "---- rclpy_peer (rclpy on Fast DDS), exit $peer_rc"; grep -E '^RCLPY' "$logs/peer.log" || tail -n 30 "$logs/peer.log"

# The dashboard: started first, it must see every episode of a run (`--wait-for-dashboards 1`:
# the world starts once it sees the dashboard's episode/summary subscription).
eps2=12
"$GSG_ROS_PYTHON" -u "$root/dashboards/dashboard.py" --exit-after "$eps2" >"$logs/dash.log" 2>&1 &
dash_pid=$!
"$GSG_BIN" launch --host-network --scenario ss-10 --episodes "$eps2" --seed 2 --policy "$root/policies/ss-10" \
  --rate 40 --trace "$logs/dds.jsonl" --step-timeout-ms 60000 --wait-for-dashboards 1 >"$logs/launch2.log" 2>&1 &
launch2_pid=$!
# The visitor joins once the first episode is over and leaves after three more summaries.
for _ in $(seq 600); do
  grep -q '^summary ' "$logs/launch2.log" 2>/dev/null && break
  kill -0 "$launch2_pid" 2>/dev/null || break
  sleep 0.1
done
"$GSG_ROS_PYTHON" -u "$here/rclpy_visitor.py" 3 60 >"$logs/visitor.log" 2>&1 &
visitor_pid=$!
set +e
wait "$launch2_pid"; launch2_rc=$?
wait "$visitor_pid"; visitor_rc=$?
( sleep 20; kill "$dash_pid" 2>/dev/null ) &
wait "$dash_pid"; dash_rc=$?
set -e
drawn=$(grep -aoE 'episode [0-9]+  t [0-9]+  utility' "$logs/dash.log" | wc -l)
# Episodes with at least one frame drawn.
drawn_eps=$(grep -aoE 'episode [0-9]+  t [0-9]+  utility' "$logs/dash.log" | awk '{print $2}' | sort -u | wc -l)
summaries=$(grep -c 'episode [0-9]*: [0-9]* steps' "$logs/dash.log" || true)
echo "---- dashboard: exit $dash_rc, $drawn frames drawn over $drawn_eps episodes, $summaries/$eps2 episode summaries"
grep 'episode [0-9]*: [0-9]* steps' "$logs/dash.log" | tail -n 3 || tail -n 20 "$logs/dash.log"
cat "$logs/visitor.log"
left=$(sed -n 's/^VISITOR left after episode \([0-9]*\).*/\1/p' "$logs/visitor.log")
visited=0
if [ "$visitor_rc" = 0 ] && [ -n "$left" ] && [ "$left" -lt $((eps2 - 1)) ]; then visited=1; fi
echo "---- visitor: exit $visitor_rc, left after episode ${left:-none} of 0..$((eps2 - 1))"
"$GSG_BIN" simulate --scenario ss-10 --episodes "$eps2" --seed 2 --defender learned --policy "$root/policies/ss-10" \
  --trace "$logs/sim.jsonl" >/dev/null
same=0
if cmp -s "$logs/dds.jsonl" "$logs/sim.jsonl"; then same=1; fi
echo "---- trace with rclpy peers attached vs in-process: $(wc -l <"$logs/dds.jsonl") vs $(wc -l <"$logs/sim.jsonl") lines, $([ $same = 1 ] && echo equal || echo DIFFERENT)"
# A defender that never sends a team state: each of the 4 other defenders logs "no team state in
# time" for t = 1 and 2 of the first episode (t = 0 is not logged) and then "not waited for" once;
# without the rule every step of every episode would wait the team timeout (1.2 s here).
eps3=3
"$GSG_ROS_PYTHON" -u "$here/rclpy_teleop.py" ranger_1 "$eps3" 120 >"$logs/teleop.log" 2>&1 &
teleop_pid=$!
t3=$(date +%s.%N)
"$GSG_BIN" launch --host-network --scenario ss-10 --episodes "$eps3" --seed 3 --without ranger_1 \
  --step-timeout-ms 2000 >"$logs/launch3.log" 2>&1 &
launch3_pid=$!
p1_rc=$peer_rc l1_rc=$launch_rc
finish_after "$teleop_pid" "$launch3_pid"
teleop_rc=$peer_rc launch3_rc=$launch_rc peer_rc=$p1_rc launch_rc=$l1_rc
t3=$(awk -v a="$t3" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')
steps3=$(sed -n 's/^summary .*"steps":\([0-9]*\).*/\1/p' "$logs/launch3.log" | awk '{ s += $1 } END { print s + 0 }')
late=$(grep -c 'no team state from' "$logs/launch3.log" || true)
silenced=$(grep -c 'not waited for until it speaks' "$logs/launch3.log" || true)
grep '^TELEOP' "$logs/teleop.log" || tail -n 20 "$logs/teleop.log"
echo "---- ranger_1 without team states: launch exit $launch3_rc, teleop exit $teleop_rc; $steps3 steps in ${t3} s;" \
  "$late late-team-state lines (at most 8), $silenced 'not waited for' lines (4 expected)"
silent_ok=0
if [ "$launch3_rc" = 0 ] && [ "$teleop_rc" = 0 ] && [ "$late" -le 8 ] && [ "$silenced" = 4 ]; then silent_ok=1; fi
if [ "$launch_rc" = 0 ] && [ "$peer_rc" = 0 ] && [ "$launch2_rc" = 0 ] && [ "$dash_rc" = 0 ] \
  && [ "$summaries" = "$eps2" ] && [ "$drawn_eps" = "$eps2" ] && [ "$visited" = 1 ] && [ "$same" = 1 ] \
  && [ "$silent_ok" = 1 ]; then
  echo "rclpy_graph: ok"
else
  echo "rclpy_graph: FAILED (launch $launch_rc, peer $peer_rc, dashboard launch $launch2_rc, dashboard $dash_rc, $summaries/$eps2 summaries, $drawn_eps episodes drawn, visitor $visited, trace equal $same, silent teammate $silent_ok)"
  exit 1
fi
