#!/usr/bin/env bash
# gsg in a real browser, Foxglove Studio's web build (tests/foxglove/index.html, app.js, served by
# serve.mjs, which answers Range requests) in headless Debian chromium driven by puppeteer-core
# (check.mjs), with docs/foxglove/gsg-patrol-layout.json, in a private network namespace
# (loopback only):
#   1. the recorded bag: the main job (launch_scripts/patrol.sh, its graph in its own namespace)
#      records a few episodes; opened from the server, every panel must show the bag's data;
#   2. live: `gsg launch --host-network --foxglove PORT --rate 8` (ss-10, random patrol) with the
#      browser on ws://127.0.0.1:PORT (gsg node foxglove): the panels update, and what they show
#      equals the world's trace.
# Usage: tests/foxglove/run.sh [EPISODES]   (default 4)
#   GSG_BIN=path           use this gsg binary instead of building it (cargo build -p gsg)
#   GSG_FOXGLOVE_SHOT=png  where the bag's screenshot goes (default target/foxglove/patrol.png;
#                          docs/foxglove/patrol.png is one made this way; the live one goes
#                          beside it as <name>-live.png)
#   GSG_FOXGLOVE_LAYOUT=json  another layout (default docs/foxglove/gsg-patrol-layout.json)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
episodes="${1:-4}"

source "$root/tests/peers/netns.sh"
if [ "${GSG_FOXGLOVE_IN_NETNS:-}" != 1 ]; then
  modules="$("$here/setup.sh")"
  node --test "$here/serve.test.mjs" >/dev/null || { node --test "$here/serve.test.mjs"; exit 1; }
  GSG_BIN="$(built_bin foxglove "${GSG_BIN:-}" target/debug/gsg -p gsg)"
  work="$(mktemp -d)"
  run=""
  trap 'rm -rf "$work"; [ -z "$run" ] || rm -rf "$root/$run"' EXIT
  # The main job, as the README runs it (its own run folder under runs/, removed afterwards).
  GSG_BIN="$GSG_BIN" "$root/launch_scripts/patrol.sh" --episodes "$episodes" --seed 0 >"$work/patrol.log" 2>&1 ||
    { tail -n 30 "$work/patrol.log"; echo "foxglove: the main job failed" >&2; exit 1; }
  run="$(sed -n 's/^run folder: \([^ ]*\) .*/\1/p' "$work/patrol.log" | tail -n 1)"
  [ -n "$run" ] && [ -f "$root/$run/bag/metadata.yaml" ] ||
    { tail -n 30 "$work/patrol.log"; echo "foxglove: the main job recorded no bag" >&2; exit 1; }
  mcap="$(ls "$root/$run"/bag/*.mcap | head -n 1)"
  cp "$mcap" "$work/bag.mcap"
  "$GSG_BIN" bag info --json "$root/$run/bag" >"$work/info.json"
  "$GSG_BIN" bag dump "$root/$run/bag" | grep '"topic":"/gsg/world/state"' >"$work/states.jsonl"
  echo "foxglove: main job recorded $(wc -l <"$work/states.jsonl") world states in $run/bag"
  shot="${GSG_FOXGLOVE_SHOT:-$root/target/foxglove/patrol.png}"
  mkdir -p "$(dirname "$shot")"
  netns_reexec GSG_FOXGLOVE_IN_NETNS=1 GSG_BIN="$GSG_BIN" -- "$modules" "$work" "$shot"
  exit $?
fi

modules="$1" work="$2" shot="$3"
netns_up foxglove
port=8765
node "$here/serve.mjs" "$port" "$modules" "${GSG_FOXGLOVE_LAYOUT:-$root/docs/foxglove/gsg-patrol-layout.json}" "$work/bag.mcap" >"$work/serve.log" 2>&1 &
server=$!
trap 'kill "$server" 2>/dev/null || true' EXIT
for _ in $(seq 50); do grep -q serving "$work/serve.log" && break; sleep 0.1; done
base="http://127.0.0.1:$port"
echo "== the recorded bag"
bag_rc=0
GSG_FOXGLOVE_MODULES="$modules" node "$here/check.mjs" bag \
  "$base/?ds=remote-file&ds.url=$base/bag.mcap&layoutId=gsg-patrol" "$work/info.json" "$work/states.jsonl" "$shot" || bag_rc=$?

echo "== live: gsg launch --foxglove"
ws_port=8766
"$GSG_BIN" launch --host-network --scenario ss-10 --episodes 60 --seed 3 --rate 8 --foxglove "$ws_port" \
  --trace "$work/live-trace.jsonl" >"$work/live.log" 2>&1 &
launch=$!
trap 'kill "$server" 2>/dev/null || true; kill -TERM "$launch" 2>/dev/null || true' EXIT
for _ in $(seq 600); do grep -q '^foxglove {' "$work/live.log" && break; sleep 0.1; done
grep '^foxglove {' "$work/live.log" || { tail -n 20 "$work/live.log"; echo "foxglove: the bridge did not start" >&2; exit 1; }
cat >"$work/live-topics.json" <<'JSON'
[["/gsg/map", "nav_msgs/msg/OccupancyGrid"], ["/gsg/markers", "visualization_msgs/msg/MarkerArray"],
 ["/gsg/world/state", "gsg_msgs/msg/WorldState"], ["/gsg/episode/summary", "gsg_msgs/msg/EpisodeSummary"]]
JSON
live_rc=0
GSG_FOXGLOVE_MODULES="$modules" node "$here/check.mjs" live \
  "$base/?ds=foxglove-websocket&ds.url=ws://127.0.0.1:$ws_port&layoutId=gsg-patrol" "$work/live-trace.jsonl" \
  "$work/live-topics.json" "${shot%.png}-live.png" || live_rc=$?
kill -TERM "$launch" 2>/dev/null || true
wait "$launch" 2>/dev/null || true
grep -E 'foxglove\]|^summary' "$work/live.log" | tail -n 3 || true
[ "$bag_rc" = 0 ] && [ "$live_rc" = 0 ]
