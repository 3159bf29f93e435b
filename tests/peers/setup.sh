#!/usr/bin/env bash
# Idempotent: makes the Python venv for the DDS test peers (Eclipse Cyclone DDS's Python binding,
# whose wheel carries the C library) under ~/.cache/gsg/pyenv and prints its python's path.
# Nothing is installed system-wide. Override the location with GSG_PYENV.
set -euo pipefail
CYCLONEDDS_VERSION="11.0.1"
venv="${GSG_PYENV:-$HOME/.cache/gsg/pyenv}"
py="$venv/bin/python"
check="import importlib.metadata as m, sys, cyclonedds; sys.exit(m.version('cyclonedds') != '$CYCLONEDDS_VERSION')"
if [ -x "$py" ] && "$py" -c "$check" 2>/dev/null; then
  echo "$py"
  exit 0
fi
mkdir -p "$(dirname "$venv")"
[ -x "$py" ] || python3 -m venv "$venv" >&2
"$py" -m pip install --quiet --disable-pip-version-check "cyclonedds==$CYCLONEDDS_VERSION" >&2
"$py" -c "import cyclonedds" >&2
echo "$py"
