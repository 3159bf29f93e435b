# Sourced by the test scripts that run inside a private network namespace (wire_smoke.sh,
# service_smoke.sh, graph_interop.sh, launch_file_check.sh), once they are inside it.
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
