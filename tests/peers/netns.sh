# Sourced by the test scripts that run in a private network namespace (tests/peers/*.sh,
# tests/foxglove/run.sh, scripts/soak.sh): outside it to find their binary and re-run themselves
# inside one, then inside it to bring the loopback up.
#
# need_nft TAG: installs nftables (Debian) when `nft` is missing; exits 1 naming TAG if it cannot.
need_nft() {
  command -v nft >/dev/null && return 0
  if command -v apt-get >/dev/null; then
    { apt-get install -y -q nftables >/dev/null 2>&1 || { apt-get update -q >/dev/null 2>&1 && apt-get install -y -q nftables >/dev/null 2>&1; }; } \
      || { echo "$1: nftables could not be installed"; exit 1; }
  else
    echo "$1: no nft and no apt-get to install nftables"; exit 1
  fi
}

# built_bin NAME GIVEN PATH CARGO_ARGS...: prints GIVEN (a binary named by the caller's
# environment) if it is set, else builds `cargo build --quiet CARGO_ARGS...` in the repository
# and prints PATH (relative to it); fails, naming NAME, when that is not an executable.
built_bin() {
  local name="$1" bin="$2" path="$3"
  shift 3
  local repo
  repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
  if [ -z "$bin" ]; then
    (cd "$repo" && source scripts/torch-env.sh && cargo build --quiet "$@") >&2
    bin="$repo/$path"
  fi
  [ -x "$bin" ] || { echo "$name: no binary at $bin" >&2; return 2; }
  echo "$bin"
}

# netns_reexec NAME=VALUE... -- ARG...: runs this script ($0) again with ARGs and those variables
# in a new private network namespace (`unshare -n` as root, else inside a user namespace too:
# `unshare -rn`) and returns its exit status.
netns_reexec() {
  local vars=() ns
  while [ "$1" != -- ]; do vars+=("$1"); shift; done
  shift
  if [ "$(id -u)" = 0 ]; then ns=(unshare -n); else ns=(unshare -rn); fi
  env "${vars[@]}" "${ns[@]}" "$0" "$@"
}

#
# netns_up NAME: brings the namespace's loopback up with multicast (and 224.0.0.0/4 routed to it)
# for DDS discovery, refuses to run if the namespace has any other interface (no DDS traffic may
# leave the machine), and defaults ROS_DOMAIN_ID to 0. NAME prefixes the error message.
netns_up() {
  ip link set lo up
  ip link set lo multicast on
  ip route add 224.0.0.0/4 dev lo 2>/dev/null || true
  if ip -o link | grep -v ' lo:' | grep -q .; then
    echo "$1: the namespace has interfaces besides lo; refusing to run" >&2
    exit 2
  fi
  export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-0}"
}
