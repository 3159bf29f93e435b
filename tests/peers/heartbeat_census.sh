#!/usr/bin/env bash
# Regression test of third_party/patches/rustdds-0.15.1-heartbeat-reliable-readers.diff: a
# reliable writer whose matched readers are all best effort sends no periodic heartbeats. The
# ms-10 graph (no recorder: gsg's team-state readers are all best effort) plays for SECONDS in a
# private network namespace while scripts/probes/rtps_census.py counts the RTPS submessages on
# its loopback; /gsg/team/state may carry only the heartbeats piggy-backed on its DATA (final
# flag set) and the one each writer sends a reader when it matches it. Unpatched RustDDS 0.15.1
# sent about 180 periodic ones a second there (10 Hz to every reader).
#
# Usage: tests/peers/heartbeat_census.sh [SECONDS]   (default 8); GSG_BIN=path to skip the build.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
seconds="${1:-8}"
source "$here/netns.sh"
if [ "${GSG_CENSUS_IN_NETNS:-}" != 1 ]; then
  GSG_BIN="$(built_bin heartbeat_census "${GSG_BIN:-}" target/debug/gsg -p gsg)"
  netns_reexec GSG_CENSUS_IN_NETNS=1 GSG_BIN="$GSG_BIN" -- "$seconds"
  exit $?
fi
netns_up heartbeat_census
out="$(mktemp)"
trap 'rm -f "$out"' EXIT
python3 "$repo/scripts/probes/rtps_census.py" "$seconds" -- \
  "$GSG_BIN" launch --host-network --scenario ms-10 --episodes 100000 --no-clock >"$out" 2>/dev/null || true
sed -n '/^{/,$p' "$out" | python3 -c '
import json, sys
d = json.load(sys.stdin)
team = d["submessages_by_writer_topic"].get("rt/gsg/team/state", {})
data, hb, final = team.get("DATA", 0), team.get("HEARTBEAT", 0), team.get("HEARTBEAT final", 0)
periodic, acknacks, total = hb - final, team.get("ACKNACK", 0), d["datagrams"]
print(f"heartbeat_census: /gsg/team/state: {data} DATA, {final} piggy-backed heartbeats, "
      f"{periodic} periodic heartbeats, {acknacks} ACKNACKs; {total} datagrams in all")
if data < 500:
    sys.exit(f"heartbeat_census: the graph played too little to judge ({data} team-state DATA)")
# 5 writers x (4 teammates + the own reader): one heartbeat on each match, a few spare.
if periodic > 60:
    sys.exit(f"heartbeat_census: {periodic} periodic heartbeats to best-effort readers (at most 60 expected)")
print("heartbeat_census: ok")
'
