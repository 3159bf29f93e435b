#!/usr/bin/env bash
# The graph spread over three "hosts": three network namespaces on one bridge, created by this
# script inside its own private network and mount namespaces (no traffic leaves them):
#   host a (10.77.0.1): gsg launch --only world,allocator,clock
#   host b (10.77.0.2): gsg launch --only drone_0,drone_1,drone_2
#   host c (10.77.0.3): gsg launch --only ranger_0,ranger_1,attacker_0
# DDS discovery runs over the bridge (multicast, snooping off). The world's trace must equal
# `gsg simulate`'s for the same seed and policy.
# Usage: tests/peers/multihost.sh [EPISODES]   (default 5); GSG_BIN=path to skip the build. Needs root
# (network namespaces joined by veth pairs).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
episodes="${1:-5}"
if [ "${GSG_MULTIHOST_INSIDE:-}" != 1 ]; then
  if [ "$(id -u)" != 0 ]; then echo "multihost: needs root (ip netns, veth); skipped"; exit 0; fi
  if [ -z "${GSG_BIN:-}" ]; then
    (cd "$root" && source scripts/torch-env.sh && cargo build --quiet -p gsg)
    GSG_BIN="$root/target/debug/gsg"
  fi
  exec env GSG_MULTIHOST_INSIDE=1 GSG_BIN="$GSG_BIN" unshare -mn "$0" "$episodes"
fi
# Private mounts: the namespaces' names live in a tmpfs only this script sees.
mount --make-rprivate /
mkdir -p /run/netns
mount -t tmpfs multihost-netns /run/netns
ip link set lo up
ip link add br0 type bridge mcast_snooping 0
ip link set br0 up
i=0
for h in a b c; do
  i=$((i + 1))
  ip netns add "$h"
  ip link add "veth-$h" type veth peer name eth0 netns "$h"
  ip link set "veth-$h" master br0 up
  ip -n "$h" link set lo up
  ip -n "$h" addr add "10.77.0.$i/24" dev eth0
  ip -n "$h" link set eth0 up multicast on
  ip -n "$h" route add 224.0.0.0/4 dev eth0
done
logs="$(mktemp -d)"
cleanup() { kill "${pids[@]}" 2>/dev/null || true; wait 2>/dev/null || true; rm -rf "$logs"; }
pids=()
trap cleanup EXIT
common=(--host-network --scenario ss-10 --episodes "$episodes" --seed 7 --policy "$root/policies/ss-10" --step-timeout-ms 20000)
ip netns exec b "$GSG_BIN" launch "${common[@]}" --only drone_0,drone_1,drone_2 >"$logs/b.log" 2>&1 &
pids+=($!)
ip netns exec c "$GSG_BIN" launch "${common[@]}" --only ranger_0,ranger_1,attacker_0 >"$logs/c.log" 2>&1 &
pids+=($!)
set +e
timeout 300 ip netns exec a "$GSG_BIN" launch "${common[@]}" --only world,allocator,clock --trace "$logs/dds.jsonl" \
  >"$logs/a.log" 2>&1
a_rc=$?
kill -TERM "${pids[@]}" 2>/dev/null
wait "${pids[@]}"
set -e
summaries=$(grep -c '^summary ' "$logs/a.log" || true)
missing=$(sed -n 's/^summary .*"missing_actions":\([0-9]*\).*/\1/p' "$logs/a.log" | awk '{ s += $1 } END { print s + 0 }')
echo "---- host a (world, allocator, clock): exit $a_rc, $summaries/$episodes summaries, $missing missing actions"
grep -v ' ready (' "$logs/a.log" | tail -n 4
for h in b c; do echo "---- host $h"; grep -E 'started|stopping|error' "$logs/$h.log" | tail -n 4; done
"$GSG_BIN" simulate --scenario ss-10 --episodes "$episodes" --seed 7 --defender learned --policy "$root/policies/ss-10" \
  --trace "$logs/sim.jsonl" >/dev/null 2>&1
if [ "$a_rc" = 0 ] && [ "$summaries" = "$episodes" ] && [ "$missing" = 0 ] && cmp -s "$logs/dds.jsonl" "$logs/sim.jsonl"; then
  echo "multihost: ok (three hosts on a bridge; trace = in-process, $(wc -l <"$logs/sim.jsonl") lines)"
else
  echo "multihost: FAILED (host a exit $a_rc, $summaries/$episodes summaries, $missing missing, trace $(cmp -s "$logs/dds.jsonl" "$logs/sim.jsonl" && echo equal || echo DIFFERENT))"
  exit 1
fi
