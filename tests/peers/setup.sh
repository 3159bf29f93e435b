#!/usr/bin/env bash
# Idempotent: makes the Python venv for the test peers under ~/.cache/gsg/pyenv and prints its
# python's path. It holds Eclipse Cyclone DDS's Python binding (whose wheel carries the C library)
# for the DDS peers, and mcap, mcap-ros2-support and rosbags for bag_check.py. Nothing is installed
# system-wide. Override the location with GSG_PYENV.
set -euo pipefail
CYCLONEDDS_VERSION="11.0.1"
MCAP_VERSION="1.6.0"
MCAP_ROS2_VERSION="0.6.0"
ROSBAGS_VERSION="0.11.9"
venv="${GSG_PYENV:-$HOME/.cache/gsg/pyenv}"
py="$venv/bin/python"
pins=("cyclonedds==$CYCLONEDDS_VERSION" "mcap==$MCAP_VERSION"
  "mcap-ros2-support==$MCAP_ROS2_VERSION" "rosbags==$ROSBAGS_VERSION")
# Fast path: every pin present at its version and its modules importable (so a broken dependency
# such as a missing zstandard or lz4 also triggers a reinstall).
check="import importlib.metadata as m, sys
import cyclonedds, mcap.reader, mcap_ros2.decoder, rosbags.highlevel
pins = dict(p.split('==') for p in sys.argv[1:])
sys.exit(any(m.version(k) != v for k, v in pins.items()))"
if [ -x "$py" ] && "$py" -c "$check" "${pins[@]}" 2>/dev/null; then
  echo "$py"
  exit 0
fi
mkdir -p "$(dirname "$venv")"
[ -x "$py" ] || python3 -m venv "$venv" >&2
"$py" -m pip install --quiet --disable-pip-version-check "${pins[@]}" >&2
"$py" -c "$check" "${pins[@]}" >&2
echo "$py"
