#!/usr/bin/env bash
# Regression test of third_party/patches/rustdds-0.15.1-heartbeat-reliable-readers.diff: a
# reliable writer whose matched readers are all best effort sends no periodic heartbeats. The
# ms-10 graph (no recorder: gsg's team-state readers are all best effort) plays for SECONDS in a
# private network namespace while scripts/probes/rtps_census.py counts the RTPS submessages on
# its loopback; /gsg/team/state may carry only the heartbeats piggy-backed on its DATA (final
# flag set) and the one each writer sends a reader when it matches it. Unpatched RustDDS 0.15.1
# sent about 180 periodic ones a second there (10 Hz to every reader).
# Then the same graph with `--copies 2` (third_party/patches/rustdds-0.15.1-best-effort-copies.diff)
# and the clock node: each team-state sample must reach each best-effort reader twice, each world
# state the clock's reliable reader once, and without it (the first run) each team state once.
# (Until 2026-12-24 the reliable readers checked were the agents' of drones/signal and notify,
# which are best effort since.) A third run, the first one's graph with `--user-multicast off`
# (third_party/patches/rustdds-0.15.1-user-traffic-multicast.diff): no user DATA may go to a
# multicast group.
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
trap 'rm -f "$out" "$out.1" "$out.2" "$out.3" "$out.log1" "$out.log2"' EXIT
census() { # COPIES [FLAG...]: the census JSON of SECONDS of the ms-10 graph launched with --copies COPIES
  python3 "$repo/scripts/probes/rtps_census.py" "$seconds" -- \
    "$GSG_BIN" launch --host-network --scenario ms-10 --episodes 100000 --copies "$1" "${@:2}" >"$out" 2>"$out.log$1" || true
  sed -n '/^{/,$p' "$out"
}
share() { # COPIES TOPIC... : the share of (sample, destination) pairs of TOPICs sent exactly COPIES times
  python3 -c '
import json, sys
d = json.load(open(sys.argv[1]))["data_sends_per_sample_and_destination_by_topic"]
want, topics = sys.argv[2], sys.argv[3:]
n = sum(sum(d.get(t, {}).values()) for t in topics)
k = sum(d.get(t, {}).get(want, 0) for t in topics)
print(f"{k / n:.3f} {n}" if n else "0 0")
' "$1" "${@:2}"
}
census 1 --no-clock >"$out.1"
python3 -c '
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
' <"$out.1"
# --user-multicast off: no user reader advertises a multicast locator, so no user DATA goes to a group.
census 1 --no-clock --user-multicast off >"$out.3"
python3 -c '
import json, sys
d = json.load(sys.stdin)
mc, data = d.get("multicast_user_data_by_topic", {}), d["submessages_by_writer_topic"].get("rt/gsg/team/state", {}).get("DATA", 0)
print(f"heartbeat_census: --user-multicast off: {data} team-state DATA, {sum(mc.values())} user DATA sent to a multicast group", mc)
if data < 500:
    sys.exit(f"heartbeat_census: the --user-multicast off graph played too little to judge ({data} team-state DATA)")
if mc:
    sys.exit("heartbeat_census: user DATA went to a multicast group although no participant joined it")
' <"$out.3"
capture_note() { # FILE: the capture's own losses, and the writers whose topic it never learnt
  python3 -c '
import json, sys
d = json.load(open(sys.argv[1]))
unnamed = {t: sum(c.values()) for t, c in d["submessages_by_writer_topic"].items() if t.startswith("user?")}
drops, named = d.get("capture_drops", "?"), unnamed or "none"
print(f"capture dropped {drops} datagrams; writers of unknown topic: {named}")
' "$1"
}
copies_ok() { # prints the figures; true when --copies 2 sent as asked
  read -r once1 n1 <<<"$(share "$out.1" 1 rt/gsg/team/state)"
  read -r twice n2 <<<"$(share "$out.2" 2 rt/gsg/team/state)"
  read -r once2 n3 <<<"$(share "$out.2" 1 rt/gsg/world/state)"
  echo "heartbeat_census: copies 1: $once1 of $n1 team-state deliveries sent once; copies 2: $twice of $n2 sent twice, $once2 of $n3 world-state deliveries (the clock's reliable reader) sent once; $(capture_note "$out.2")"
  python3 -c "import sys; a, b, c, n1, n2, n3 = map(float, sys.argv[1:]); sys.exit(0 if a >= 0.95 and b >= 0.9 and c >= 0.9 and min(n1, n2) >= 500 and n3 >= 20 else 1)" \
    "$once1" "$twice" "$once2" "$n1" "$n2" "$n3"
}
census 2 >"$out.2"
if ! copies_ok; then
  # A capture that fell behind can miss the one SEDP announcement naming a topic (seen once in
  # ten runs: 0 world-state deliveries counted): that is the probe's loss, not the graph's, so
  # such a run is measured once more; a graph that sends wrongly fails either way.
  drops="$(python3 -c 'import json, sys; print(json.load(open(sys.argv[1])).get("capture_drops", 0))' "$out.2")"
  if [ "$drops" != 0 ] && { census 2 >"$out.2"; copies_ok; }; then
    echo "heartbeat_census: the first --copies 2 capture dropped $drops datagrams; measured again: ok"
  else
    echo "heartbeat_census: copies not as asked; the --copies 2 graph's clock said, then its last 40 lines:"
    grep -i 'clock' "$out.log2" | head -n 20 || true
    tail -n 40 "$out.log2"
    exit 1
  fi
fi
echo "heartbeat_census: copies ok"
