#!/usr/bin/env bash
# Idempotent: installs what tests/foxglove/run.sh needs and prints the node_modules folder.
#   - Debian's chromium (/usr/bin/chromium; apt, as root) unless GSG_CHROMIUM names a browser;
#   - the npm packages pinned by this folder's package-lock.json (@foxglove/studio-base 1.48.0,
#     whose package carries Foxglove Studio's prebuilt web bundle, React 17 for its externals,
#     puppeteer-core 24.43.1, which drives a browser it does not download) under
#     ~/.cache/gsg/foxglove-web/<hash of the lock file>/ (GSG_FOXGLOVE_CACHE overrides the root).
# Nothing is installed into the clone.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
chromium="${GSG_CHROMIUM:-/usr/bin/chromium}"
if [ ! -x "$chromium" ]; then
  if [ "$(id -u)" != 0 ]; then
    echo "foxglove setup: no browser at $chromium; install Debian's chromium (apt-get install chromium) or set GSG_CHROMIUM" >&2
    exit 2
  fi
  echo "foxglove setup: installing Debian's chromium" >&2
  if ! DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium >&2; then
    apt-get update -q >&2
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium >&2
  fi
fi
command -v npm >/dev/null || { echo "foxglove setup: npm (Node.js) not found" >&2; exit 2; }
key="$(cat "$here/package.json" "$here/package-lock.json" | sha256sum | cut -c1-16)"
dir="${GSG_FOXGLOVE_CACHE:-$HOME/.cache/gsg/foxglove-web}/$key"
bundle="$dir/node_modules/@foxglove/studio-base/assets/index.js"
if [ -f "$dir/.complete" ] && [ -f "$bundle" ] && [ -f "$dir/node_modules/puppeteer-core/package.json" ]; then
  echo "$dir/node_modules"
  exit 0
fi
rm -rf "$dir"
mkdir -p "$dir"
cp "$here/package.json" "$here/package-lock.json" "$dir/"
(cd "$dir" && npm ci --no-audit --no-fund --loglevel=error >&2)
[ -f "$bundle" ] || { echo "foxglove setup: $bundle missing after npm ci" >&2; exit 2; }
touch "$dir/.complete"
echo "$dir/node_modules"
