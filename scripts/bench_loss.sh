#!/usr/bin/env bash
# Step rate of the three-host graph (tests/peers/multihost.sh: ss-10, shipped policy, world +
# allocator + clock / 3 drones / 2 rangers + attacker in three network namespaces on a bridge)
# at 0, 10 and 30% UDP loss per host, for each lockstep mode and resend period, side by side in
# one run. Prints a Markdown table (steps/s from episode 1, missing actions, sensors sent again,
# trace = in-process?).
# Usage: scripts/bench_loss.sh [EPISODES] (default 30); BENCH_LOSS_CONFIGS="LOSS MODE RESEND
# [COPIES [TEAM]];..." picks the runs (default: all seven below; COPIES, default 1, is GSG_DDS_COPIES:
# each fresh per-step sample sent that many times, `gsg launch --copies`; TEAM, default direct,
# is `gsg launch --team`). Needs root; GSG_BIN (default
# target/release/gsg).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
episodes="${1:-30}"
export GSG_BIN="${GSG_BIN:-$root/target/release/gsg}" GSG_STEP_TIMEOUT_MS=500
echo "| loss | lockstep | resend (ms) | copies | team | steps/s | missing actions | sensors sent again | trace = in-process |"
echo "|---|---|---|---|---|---|---|---|---|"
configs="${BENCH_LOSS_CONFIGS:-0 realtime 0;0 realtime 5;10 realtime 0;10 realtime 5;10 exact 5;30 realtime 5;30 exact 5}"
IFS=';' read -ra runs <<<"$configs"
for cfg in "${runs[@]}"; do
  read -r loss mode resend copies team <<<"$cfg"
  copies="${copies:-1}" team="${team:-direct}"
  line=$(GSG_TEAM=$team GSG_DDS_COPIES=$copies GSG_LOSS_PERCENT=$loss GSG_LOCKSTEP=$mode GSG_RESEND_MS=$resend "$root/tests/peers/multihost.sh" "$episodes" 2>&1 \
    | grep -E '^---- host a \(|^multihost:' | tr '\n' ' ' || true)
  rate=$(sed -n 's/.* \([0-9.n/a]*\) steps\/s from episode 1.*/\1/p' <<<"$line")
  missing=$(sed -n 's/.* \([0-9]*\) missing actions.*/\1/p' <<<"$line")
  resent=$(sed -n 's/.* \([0-9]*\) sensors sent again.*/\1/p' <<<"$line")
  same=$(grep -q 'trace = in-process' <<<"$line" && echo yes || echo no)
  echo "| ${loss}% | $mode | $resend | $copies | $team | $rate | $missing | $resent | $same |"
done
