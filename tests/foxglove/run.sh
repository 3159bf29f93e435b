#!/usr/bin/env bash
# The recorded bag in a real browser: runs the main job (launch_scripts/patrol.sh, its graph in
# its own network namespace) for a few episodes, then, in a private network namespace (loopback
# only), serves Foxglove Studio's web build (tests/foxglove/index.html, app.js; serve.mjs answers
# Range requests) and opens the bag with docs/foxglove/gsg-patrol-layout.json in headless Debian
# chromium driven by puppeteer-core (check.mjs): every panel must show the bag's data.
# Usage: tests/foxglove/run.sh [EPISODES]   (default 4)
#   GSG_BIN=path           use this gsg binary instead of building it (cargo build -p gsg)
#   GSG_FOXGLOVE_SHOT=png  where the screenshot goes (default target/foxglove/patrol.png;
#                          docs/foxglove/patrol.png is one made this way)
#   GSG_FOXGLOVE_LAYOUT=json  another layout (default docs/foxglove/gsg-patrol-layout.json)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
episodes="${1:-4}"

if [ "${GSG_FOXGLOVE_IN_NETNS:-}" != 1 ]; then
  modules="$("$here/setup.sh")"
  node --test "$here/serve.test.mjs" >/dev/null || { node --test "$here/serve.test.mjs"; exit 1; }
  if [ -z "${GSG_BIN:-}" ]; then
    (cd "$root" && source scripts/torch-env.sh && cargo build --quiet -p gsg)
    GSG_BIN="$root/target/debug/gsg"
  fi
  [ -x "$GSG_BIN" ] || { echo "foxglove: no gsg binary at $GSG_BIN" >&2; exit 2; }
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
  if [ "$(id -u)" = 0 ]; then ns=(unshare -n); else ns=(unshare -rn); fi
  env GSG_FOXGLOVE_IN_NETNS=1 "${ns[@]}" "$0" "$modules" "$work" "$shot"
  exit $?
fi

modules="$1" work="$2" shot="$3"
ip link set lo up
if ip -o link | grep -v ' lo:' | grep -q .; then
  echo "foxglove: the namespace has interfaces besides lo; refusing to run" >&2
  exit 2
fi
port=8765
node "$here/serve.mjs" "$port" "$modules" "${GSG_FOXGLOVE_LAYOUT:-$root/docs/foxglove/gsg-patrol-layout.json}" "$work/bag.mcap" >"$work/serve.log" 2>&1 &
server=$!
trap 'kill "$server" 2>/dev/null || true' EXIT
for _ in $(seq 50); do grep -q serving "$work/serve.log" && break; sleep 0.1; done
base="http://127.0.0.1:$port"
GSG_FOXGLOVE_MODULES="$modules" node "$here/check.mjs" \
  "$base/?ds=remote-file&ds.url=$base/bag.mcap&layoutId=gsg-patrol" "$work/info.json" "$work/states.jsonl" "$shot"
