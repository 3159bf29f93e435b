#!/usr/bin/env bash
# Interop of the whole gsg graph with Cyclone DDS: `gsg launch` (world, allocator, agents; no
# ranger_1 node) and the Python peer tests/peers/graph_peer.py (lists the nodes from
# ros_discovery_info, decodes every /gsg topic, tele-operates ranger_1, calls the allocator
# service; then, on another domain, the same service with Cyclone DDS's mapping, called by
# tests/peers/service_peer.py) in one private network namespace (loopback only). Exits 0 only if the peers' checks
# and the launch both passed.
#
# Usage: tests/peers/graph_interop.sh [EPISODES]   (default 2)
#   GSG_BIN=path  use this gsg binary instead of building it (cargo build -p gsg)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
episodes="${1:-2}"

source "$here/netns.sh"
if [ "${GSG_GRAPH_INTEROP_IN_NETNS:-}" != 1 ]; then
  py="$("$here/setup.sh")"
  GSG_BIN="$(built_bin graph_interop "${GSG_BIN:-}" target/debug/gsg -p gsg)"
  netns_reexec GSG_GRAPH_INTEROP_IN_NETNS=1 PY="$py" GSG_BIN="$GSG_BIN" -- "$episodes"
  exit $?
fi

netns_up graph_interop
logs="$(mktemp -d)"
trap 'rm -rf "$logs"' EXIT

"$PY" -u "$here/graph_peer.py" "$episodes" 180 >"$logs/peer.log" 2>&1 &
peer_pid=$!
"$GSG_BIN" launch --host-network --scenario ss-10 --episodes "$episodes" --seed 1 --without ranger_1 \
  --step-timeout-ms 5000 >"$logs/launch.log" 2>&1 &
launch_pid=$!
set +e
wait "$launch_pid"; launch_rc=$?
wait "$peer_pid"; peer_rc=$?
set -e
echo "---- gsg launch (no ranger_1), exit $launch_rc"; grep -v ' ready (' "$logs/launch.log" | tail -n 12
echo "---- graph_peer (Python, Cyclone DDS), exit $peer_rc"; grep -E '^PEER (node|ok|FAILED|service|param)' "$logs/peer.log" || true
# A failure shows the end of the peer's log too (an exception or a timeout prints no PEER line).
[ "$peer_rc" = 0 ] || { echo "---- graph_peer, last lines"; tail -n 25 "$logs/peer.log"; }

# The allocator service with Cyclone DDS's own mapping (rmw_cyclonedds_cpp: a request-id header
# in front of request and reply), on another domain: world and allocator both run it, and the
# Python peer calls it as an rmw_cyclonedds_cpp client would.
cyclone_domain=$(( (ROS_DOMAIN_ID + 1) % 233 ))
ROS_DOMAIN_ID=$cyclone_domain "$PY" -u "$here/service_peer.py" 120 >"$logs/service.log" 2>&1 &
service_pid=$!
# Paced (2 episodes of 10 steps at 2 steps/s: about 10 s) so the allocator outlives the peer's
# re-asks: a request or reply sent before both directions matched is lost (volatile), and an
# unpaced episode ends in about a second.
ROS_DOMAIN_ID=$cyclone_domain "$GSG_BIN" launch --host-network --scenario ss-10 --episodes 2 --seed 2 \
  --rate 2 --service-mapping cyclone --step-timeout-ms 5000 >"$logs/launch-cyclone.log" 2>&1 &
cyclone_pid=$!
set +e
wait "$service_pid"; service_rc=$?
wait "$cyclone_pid"; cyclone_rc=$?
set -e
echo "---- gsg launch --service-mapping cyclone (domain $cyclone_domain), exit $cyclone_rc"
grep -E 'allocation source|summary|error' "$logs/launch-cyclone.log" | tail -n 6 || true
echo "---- service_peer (Python, Cyclone DDS's service mapping), exit $service_rc"; grep '^SERVICE' "$logs/service.log" || tail -n 20 "$logs/service.log"
if [ "$launch_rc" = 0 ] && [ "$peer_rc" = 0 ] && [ "$cyclone_rc" = 0 ] && [ "$service_rc" = 0 ]; then
  echo "graph_interop: ok"
else
  echo "graph_interop: FAILED (launch exit $launch_rc, peer exit $peer_rc, cyclone-mapping launch exit $cyclone_rc, service peer exit $service_rc)"
  exit 1
fi
