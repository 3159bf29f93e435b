#!/usr/bin/env bash
# The ROS 2 launch file launch_scripts/patrol.launch.py, checked without a ROS 2 install
# (tests/peers/test_launch_file.py: stand-ins for the `launch` API, the processes it would start
# compared with `gsg launch --plan`, then those processes run and shut down with SIGINT) inside a
# private network namespace (loopback only). Standard-library Python only.
#
# Usage: tests/peers/launch_file_check.sh
#   GSG_BIN=path  use this gsg binary instead of building it (cargo build -p gsg)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"

source "$here/netns.sh"
if [ "${GSG_LAUNCH_FILE_IN_NETNS:-}" != 1 ]; then
  GSG_BIN="$(built_bin launch_file_check "${GSG_BIN:-}" target/debug/gsg -p gsg)"
  netns_reexec GSG_LAUNCH_FILE_IN_NETNS=1 GSG_BIN="$GSG_BIN" --
  exit $?
fi

netns_up launch_file_check
python3 "$here/test_launch_file.py" "$GSG_BIN"
