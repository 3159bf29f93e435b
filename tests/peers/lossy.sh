#!/usr/bin/env bash
# Lossy links and partitions on the three-host graph (tests/peers/multihost.sh), each run with a
# report of what was injected, what was lost and what the trace shows:
#   - 10% and 30% of UDP datagrams dropped at every host, exact lockstep (at 10% with the
#     default `--copies auto`, which must raise the world's and some agent's copies; at 30% with
#     each per-step sample sent twice, `--copies 2`): no missing action and the trace equals
#     in-process (the world's step resend repairs every loss the copies do not cover); and 10%
#     with the team relay (`--team relay`), whose copies must rise too;
#   - each host cut off for 2 s mid-run and healed: exact lockstep holds the step (trace =
#     in-process); realtime lockstep goes on with the cut-off agents' steps marked degraded;
#   - the secured graph with the drones' host unheard for its first 15 s: trace = in-process.
# Usage: tests/peers/lossy.sh [EPISODES] (default 5); GSG_BIN as for multihost.sh. Needs root.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
episodes="${1:-5}"
if [ "$(id -u)" != 0 ]; then echo "lossy: needs root (ip netns, veth, nftables); skipped"; exit 0; fi
source "$here/netns.sh"
need_nft lossy
GSG_BIN="$(built_bin lossy "${GSG_BIN:-}" target/debug/gsg -p gsg)"
export GSG_BIN GSG_STEP_TIMEOUT_MS=500
failed=()
run() {
  local name="$1"; shift
  echo "== $name"
  if env "$@" "$here/multihost.sh" "$episodes" 2>&1 | grep -E '^---- (host a \(|host . dropped|partition)|^partition|^multihost:'; then
    [ "${PIPESTATUS[0]}" = 0 ] || failed+=("$name")
  else
    failed+=("$name")
  fi
}
keep="$(mktemp -d)"
run "10% loss, exact (copies auto, the default)" GSG_LOSS_PERCENT=10 GSG_LOCKSTEP=exact GSG_MULTIHOST_KEEP="$keep"
# `--copies auto` found the loss: the world and some agent went to a second copy.
if grep -q '^\[world\] copies auto: now 2' "$keep/a.log" && cat "$keep/b.log" "$keep/c.log" | grep -q 'copies auto: now 2'; then
  echo "copies auto: $(cat "$keep"/{a,b,c}.log | grep -c 'copies auto: now') changes (the world and the agents raised their copies)"
else
  echo "copies auto: no second copy at 10% loss"; grep -h 'copies auto' "$keep"/*.log || true
  failed+=("copies auto at 10% loss")
fi
rm -rf "$keep"
keep="$(mktemp -d)"
run "10% loss, exact, the team relay (copies auto)" GSG_LOSS_PERCENT=10 GSG_LOCKSTEP=exact GSG_TEAM=relay GSG_MULTIHOST_KEEP="$keep"
# The relay sends every defender's team input: it judges its copies as the agents do.
if grep -q '^\[team_relay\] copies auto: now 2' "$keep/a.log"; then
  echo "copies auto: the team relay raised its copies"
else
  echo "copies auto: the team relay kept one copy at 10% loss"; grep -h 'copies auto' "$keep"/*.log || true
  failed+=("the team relay's copies at 10% loss")
fi
rm -rf "$keep"
run "30% loss, exact, each per-step sample sent twice" GSG_LOSS_PERCENT=30 GSG_LOCKSTEP=exact GSG_DDS_COPIES=2
for h in a b c; do
  run "host $h cut off 2 s, exact" GSG_PARTITION="$h:3:2" GSG_RATE=40 GSG_LOCKSTEP=exact
done
run "host b cut off 2 s, realtime" GSG_PARTITION="b:3:2" GSG_RATE=40 GSG_LOCKSTEP=realtime GSG_EXPECT=degraded
# DDS Security: the drones' host is not heard for its first 15 s (it hears the others), longer
# than the handshake's 10 resends; the handshakes must still complete once it is heard.
run "secured, host b unheard for its first 15 s, exact" GSG_SECURE=1 GSG_PARTITION="b:0:15:out" GSG_LOCKSTEP=exact
if [ "${#failed[@]}" -gt 0 ]; then
  echo "lossy: FAILED: ${failed[*]}"
  exit 1
fi
echo "lossy: ok (loss 10% (copies auto raised, the team relay's too) and 30% (with two copies of each per-step sample), a 2 s partition of each host, and a secured graph with one host unheard for 15 s at start-up: trace = in-process in exact lockstep; realtime marks the degraded steps)"
