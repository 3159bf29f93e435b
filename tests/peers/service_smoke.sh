#!/usr/bin/env bash
# Smoke test of the gsg_msgs/srv/GetDeployment service: msgs/examples/deployment.rs as server
# (/gsg/allocator) and as client (/gsg/world), two ros2-client processes inside one private
# network namespace (loopback only). Exits 0 only if the client got the expected answers for the
# defender side, the attacker side and a bad side.
#
# Usage: tests/peers/service_smoke.sh [SECONDS]
#   DEPLOYMENT_BIN=path  use this binary instead of building it
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
seconds="${1:-10}"

source "$here/netns.sh"
if [ "${GSG_SERVICE_SMOKE_IN_NETNS:-}" != 1 ]; then
  DEPLOYMENT_BIN="$(built_bin service_smoke "${DEPLOYMENT_BIN:-}" target/debug/examples/deployment \
    -p gsg-msgs --example deployment)"
  netns_reexec GSG_SERVICE_SMOKE_IN_NETNS=1 DEPLOYMENT_BIN="$DEPLOYMENT_BIN" -- "$seconds"
  exit $?
fi

netns_up service_smoke
"$DEPLOYMENT_BIN" server "$seconds" &
server_pid=$!
set +e
"$DEPLOYMENT_BIN" client "$seconds"; client_rc=$?
wait "$server_pid"; server_rc=$?
set -e
echo "service_smoke: client exit $client_rc, server exit $server_rc"
[ "$client_rc" = 0 ] && [ "$server_rc" = 0 ]
