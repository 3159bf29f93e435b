#!/usr/bin/env bash
# A start-up burst of DDS discovery must not deadlock a participant (issue 15: the world of a
# 34-process graph once never started, its main thread, RustDDS's event loop and its discovery
# thread all blocked; the fix is third_party/patches/rustdds-0.15.1-discovery-notifications-unbounded.diff).
# Inside one private network namespace (loopback only): WRITERS processes each hold 100 writers on
# one topic and re-make their participant every second, while CHURN processes
# (msgs/examples/discovery_burst.rs) create readers on that topic and writers on others for
# SECONDS. Exits 0 only if every churn process made its endpoints to the end; an endpoint creation
# that does not return in 10 s is the deadlock (exit 3 of the example). Unpatched (release build),
# each of 3 churn processes hung within a few seconds in every try (4 of 4 runs, 2026-12-25).
#
# Usage: tests/peers/discovery_burst.sh [SECONDS] [WRITERS] [CHURN]
#   BURST_BIN=path  use this binary instead of building it (cargo build -p gsg-msgs --example discovery_burst)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
seconds="${1:-10}" writers="${2:-4}" churn="${3:-3}"

source "$here/netns.sh"
if [ "${GSG_BURST_IN_NETNS:-}" != 1 ]; then
  BURST_BIN="$(built_bin discovery_burst "${BURST_BIN:-}" target/debug/examples/discovery_burst -p gsg-msgs --example discovery_burst)"
  netns_reexec GSG_BURST_IN_NETNS=1 BURST_BIN="$BURST_BIN" -- "$seconds" "$writers" "$churn"
  exit $?
fi

netns_up discovery_burst
logs="$(mktemp -d)"
wpids=()
trap 'kill "${wpids[@]}" 2>/dev/null || true; rm -rf "$logs"' EXIT
for i in $(seq "$writers"); do
  "$BURST_BIN" writers 100 $((seconds + 15)) >"$logs/writers-$i.log" 2>&1 &
  wpids+=($!)
done
sleep 1
cpids=()
for i in $(seq "$churn"); do
  "$BURST_BIN" churn "$seconds" >"$logs/churn-$i.log" 2>&1 &
  cpids+=($!)
done
failed=0
for i in "${!cpids[@]}"; do
  rc=0; wait "${cpids[$i]}" || rc=$?
  echo "churn $((i + 1)) (exit $rc): $(tail -n 1 "$logs/churn-$((i + 1)).log")"
  [ "$rc" = 0 ] || failed=1
done
if [ "$failed" = 0 ]; then
  echo "discovery_burst: ok, no participant deadlocked"
else
  echo "discovery_burst: FAILED, a participant deadlocked (or failed) in the discovery burst"
fi
exit "$failed"
