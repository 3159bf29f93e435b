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
# Loss: GSG_LOSS_PERCENT=L drops L% of the UDP datagrams arriving at each host (nftables, `numgen
# random`, inside the hosts' namespaces only); GSG_LOSS_HOSTS="b" (default "a b c") picks the
# hosts, GSG_LOSS_DIRECTION=out drops L% of what they send to the bridge instead (a link lossy
# one way; their own loopback spared); GSG_STEP_TIMEOUT_MS sets the world's step timeout
# (default 20000); GSG_LOCKSTEP=exact|realtime and GSG_RESEND_MS as `gsg launch --lockstep`,
# `--resend-ms`; GSG_DDS_COPIES=N|auto as `gsg launch --copies` (unset: auto); GSG_TEAM=relay as `gsg launch --team
# relay` (the team relay runs on host a); GSG_RATE=HZ paces the world (`--rate`). Partition: GSG_PARTITION=H:AT:FOR cuts
# host H (a, b or c) off for FOR seconds, AT seconds after host a started (or 1 s after the world's first step if that comes later; every datagram in and
# out of H dropped), then heals it; H:AT:FOR:out drops only what H sends (H hears the others,
# they do not hear H), and AT 0 cuts it before any host starts. GSG_SECURE=1 runs the graph
# under DDS Security (`gsg security keystore`, `gsg launch --secure`; every host reads the one
# keystore); GSG_EXPECT=degraded (for realtime) passes on a complete run
# whose missed steps are all marked instead of on trace = in-process. GSG_MULTIHOST_KEEP=DIR keeps the logs and traces there. The report names what was injected, what was lost and the step rate.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
episodes="${1:-5}"
if [ "${GSG_MULTIHOST_INSIDE:-}" != 1 ]; then
  if [ "$(id -u)" != 0 ]; then echo "multihost: needs root (ip netns, veth); skipped"; exit 0; fi
  source "$here/netns.sh"
  if [ "${GSG_LOSS_PERCENT:-0}" != 0 ] || [ -n "${GSG_PARTITION:-}" ]; then need_nft multihost; fi
  GSG_BIN="$(built_bin multihost "${GSG_BIN:-}" target/debug/gsg -p gsg)"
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
  if [ "${GSG_LOSS_PERCENT:-0}" != 0 ] && [[ " ${GSG_LOSS_HOSTS:-a b c} " == *" $h "* ]]; then
    if [ "${GSG_LOSS_DIRECTION:-in}" = out ]; then
      hook=(output 'oifname "eth0" ')
    else
      hook=(input '')
    fi
    ip netns exec "$h" nft -f - <<NFT
table inet loss {
  chain loss {
    type filter hook ${hook[0]} priority 0; policy accept;
    ${hook[1]}meta l4proto udp numgen random mod 100 < ${GSG_LOSS_PERCENT} counter drop
  }
}
NFT
  fi
done
logs="$(mktemp -d)"
cleanup() {
  kill "${pids[@]}" 2>/dev/null || true
  wait 2>/dev/null || true
  if [ -n "${GSG_MULTIHOST_KEEP:-}" ]; then cp -r "$logs/." "$GSG_MULTIHOST_KEEP/"; fi
  rm -rf "$logs"
}
pids=()
trap cleanup EXIT
common=(--host-network --scenario ss-10 --episodes "$episodes" --seed 7 --policy "$root/policies/ss-10" --step-timeout-ms "${GSG_STEP_TIMEOUT_MS:-20000}"
  --lockstep "${GSG_LOCKSTEP:-realtime}" --resend-ms "${GSG_RESEND_MS:-5}" ${GSG_RATE:+--rate "$GSG_RATE"} --team "${GSG_TEAM:-direct}")
a_nodes=world,allocator,clock
if [ "${GSG_TEAM:-direct}" = relay ]; then a_nodes+=,team_relay; fi
if [ "${GSG_SECURE:-0}" = 1 ]; then
  "$GSG_BIN" security keystore "$logs/keystore" --scenario ss-10 --days 1 >"$logs/keystore.log" 2>&1 \
    || { echo "multihost: FAILED (gsg security keystore)"; cat "$logs/keystore.log"; exit 1; }
  common+=(--secure "$logs/keystore")
fi
cut_off() { # host, direction (both|out): nftables rules inside that host's namespace only
  local in_rule="chain input { type filter hook input priority -10; policy drop; iifname \"lo\" accept; }"
  [ "$2" = out ] && in_rule=""
  ip netns exec "$1" nft -f - <<NFT
table inet partition {
  $in_rule
  chain output { type filter hook output priority -10; policy drop; oifname "lo" accept; }
}
NFT
}
if [ -n "${GSG_PARTITION:-}" ]; then
  IFS=: read -r cut_host cut_at cut_for cut_dir <<<"$GSG_PARTITION"
  cut_dir="${cut_dir:-both}"
  if [ "$cut_at" = 0 ]; then
    cut_off "$cut_host" "$cut_dir"
    echo "partition: host $cut_host cut off ($cut_dir) before the hosts started" >>"$logs/partition.log"
  fi
fi
ip netns exec b "$GSG_BIN" launch "${common[@]}" --only drone_0,drone_1,drone_2 >"$logs/b.log" 2>&1 &
pids+=($!)
ip netns exec c "$GSG_BIN" launch "${common[@]}" --only ranger_0,ranger_1,attacker_0 >"$logs/c.log" 2>&1 &
pids+=($!)
set +e
start_ns=$(date +%s%N)
if [ -n "${GSG_PARTITION:-}" ]; then
  (
    if [ "$cut_at" != 0 ]; then
      sleep "$cut_at"
      # A start-up slower than that (a loaded machine) would put the cut before the first step:
      # then cut 1 s after the world's first step instead.
      late=0
      for _ in $(seq 1200); do
        grep -q '^timing world step' "$logs/a.log" 2>/dev/null && break
        late=1; sleep 0.1
      done
      [ "$late" = 0 ] || sleep 1
      cut_off "$cut_host" "$cut_dir"
      echo "partition: host $cut_host cut off ($cut_dir) at $(( ($(date +%s%N) - start_ns) / 1000000 )) ms" >>"$logs/partition.log"
    fi
    sleep "$cut_for"
    ip netns exec "$cut_host" nft delete table inet partition
    echo "partition: host $cut_host healed at $(( ($(date +%s%N) - start_ns) / 1000000 )) ms" >>"$logs/partition.log"
  ) &
  pids+=($!)
fi
timeout 300 ip netns exec a env GSG_STEP_TIMING=1 "$GSG_BIN" launch "${common[@]}" --only "$a_nodes" --trace "$logs/dds.jsonl" \
  >"$logs/a.log" 2>&1
a_rc=$?
wall_ms=$(( ($(date +%s%N) - start_ns) / 1000000 ))
kill -TERM "${pids[@]}" 2>/dev/null
wait "${pids[@]}"
set -e
summaries=$(grep -c '^summary ' "$logs/a.log" || true)
missing=$(sed -n 's/^summary .*"missing_actions":\([0-9]*\).*/\1/p' "$logs/a.log" | awk '{ s += $1 } END { print s + 0 }')
steps=$(sed -n 's/^summary .*"steps":\([0-9]*\).*/\1/p' "$logs/a.log" | awk '{ s += $1 } END { print s + 0 }')
resent=$(sed -n 's/^summary .*"resent_sensors":\([0-9]*\).*/\1/p' "$logs/a.log" | awk '{ s += $1 } END { print s + 0 }')
# Steps per second from episode 1 on (the world's step stamps; episode 0 has the discovery).
rate=$(awk '$1 == "timing" && $2 == "world" && $3 == "step" && $4 >= 1 { n++; if (!f) f = $6; l = $6 } END { if (n > 1) printf "%.1f", (n - 1) / ((l - f) / 1e9); else print "n/a" }' "$logs/a.log")
echo "---- host a (world, allocator, clock): exit $a_rc, $summaries/$episodes summaries, $steps steps, $missing missing actions, $resent sensors sent again, $rate steps/s from episode 1, ${wall_ms} ms from host a's start (start-up included); lockstep ${GSG_LOCKSTEP:-realtime}, copies ${GSG_DDS_COPIES:-auto}, team ${GSG_TEAM:-direct}"
if [ "${GSG_LOSS_PERCENT:-0}" != 0 ]; then
  for h in ${GSG_LOSS_HOSTS:-a b c}; do
    echo "---- host $h dropped (${GSG_LOSS_PERCENT}% of UDP ${GSG_LOSS_DIRECTION:-in}): $(ip netns exec "$h" nft list chain inet loss loss | grep -o 'packets [0-9]*')"
  done
fi
grep -v ' ready (' "$logs/a.log" | tail -n 4
for h in b c; do echo "---- host $h"; grep -E 'started|stopping|error' "$logs/$h.log" | tail -n 4; done
if [ -n "${GSG_PARTITION:-}" ]; then
  cat "$logs/partition.log" 2>/dev/null || echo "partition: not applied (the run ended first)"
  degraded=$(sed -n 's/^summary .*"degraded_steps":\([0-9]*\).*/\1/p' "$logs/a.log" | awk '{ s += $1 } END { print s + 0 }')
  longest=$(awk '$1 == "timing" && $2 == "world" { if ($3 == "step") s = $6; else if ($3 == "actions" && $6 - s > m) m = $6 - s } END { printf "%.0f", m / 1e6 }' "$logs/a.log")
  echo "---- partition: $degraded degraded steps, longest step ${longest} ms"
fi
"$GSG_BIN" simulate --scenario ss-10 --episodes "$episodes" --seed 7 --defender learned --policy "$root/policies/ss-10" \
  --trace "$logs/sim.jsonl" >/dev/null 2>&1
if [ "${GSG_EXPECT:-exact}" = degraded ]; then
  # Realtime lockstep through a partition: the run goes on, the cut-off agents' steps are marked
  # degraded (trace `missing`), and the independent checker accepts the trace (a missing agent
  # stayed where it was).
  if [ "$a_rc" = 0 ] && [ "$summaries" = "$episodes" ] && [ "$missing" -gt 0 ] && [ "${degraded:-0}" -gt 0 ] \
    && python3 "$root/tests/trace_check.py" "$logs/dds.jsonl" >"$logs/check.log" 2>&1; then
    echo "multihost: ok (partitioned, realtime: $missing missing actions over $degraded degraded steps, all marked in the trace; the trace checker accepts it)"
    exit 0
  fi
  echo "multihost: FAILED (expected a degraded but complete run: host a exit $a_rc, $summaries/$episodes summaries, $missing missing, ${degraded:-0} degraded)"
  cat "$logs/check.log" 2>/dev/null | tail -n 5
  exit 1
fi
if [ "$a_rc" = 0 ] && [ "$summaries" = "$episodes" ] && [ "$missing" = 0 ] && cmp -s "$logs/dds.jsonl" "$logs/sim.jsonl"; then
  echo "multihost: ok (three hosts on a bridge; trace = in-process, $(wc -l <"$logs/sim.jsonl") lines)"
else
  echo "multihost: FAILED (host a exit $a_rc, $summaries/$episodes summaries, $missing missing, trace $(cmp -s "$logs/dds.jsonl" "$logs/sim.jsonl" && echo equal || echo DIFFERENT))"
  exit 1
fi
