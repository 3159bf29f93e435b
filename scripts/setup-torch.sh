#!/usr/bin/env bash
# Installs PyTorch 2.13.0 (the libtorch that tch 0.26 links) into a per-machine cache outside
# the clone, once. Idempotent: a second run only checks the install and prints its path.
# Prints, as its last line, the venv's python to use as LIBTORCH_USE_PYTORCH's interpreter.
set -euo pipefail
TORCH_VERSION=2.13.0
CACHE="${GSG_CACHE:-$HOME/.cache/gsg}"
VENV="$CACHE/torch-$TORCH_VERSION"
PY="$VENV/bin/python"
STAMP="$VENV/.gsg-torch-ok"

if [ -f "$STAMP" ] && "$PY" -c "import torch,sys; sys.exit(0 if torch.__version__.split('+')[0]=='$TORCH_VERSION' else 1)" 2>/dev/null; then
  echo "$PY"
  exit 0
fi

mkdir -p "$CACHE"
# One installer at a time per machine (CI and a session may race).
exec 9>"$CACHE/.torch-install.lock"
flock 9
if [ -f "$STAMP" ]; then echo "$PY"; exit 0; fi

echo "gsg: installing torch==$TORCH_VERSION into $VENV (about 4.7 GB, once per machine)" >&2
python3 -m venv "$VENV"
"$PY" -m pip install --quiet --upgrade pip >&2
"$PY" -m pip install --progress-bar off "torch==$TORCH_VERSION" >&2
"$PY" -c "import torch; print('gsg: torch', torch.__version__, 'ok')" >&2
touch "$STAMP"
echo "$PY"
