#!/usr/bin/env bash
# Lossy links and partitions on the three-host graph (tests/peers/multihost.sh), each run with a
# report of what was injected, what was lost and what the trace shows:
#   - 10% and 30% of UDP datagrams dropped at every host, exact lockstep (at 30% with each
#     per-step sample sent twice, `--copies 2`): no missing action and the trace equals
#     in-process (the world's step resend repairs every loss the copies do not cover);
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
run "10% loss, exact" GSG_LOSS_PERCENT=10 GSG_LOCKSTEP=exact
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
echo "lossy: ok (loss 10% and 30% (with two copies of each per-step sample), a 2 s partition of each host, and a secured graph with one host unheard for 15 s at start-up: trace = in-process in exact lockstep; realtime marks the degraded steps)"
