#!/usr/bin/env bash
# A manual probe, not a test (docs/ros2.md, "Security"): Debian's Cyclone DDS 0.10.2, with its
# security plugins, joins a secured ss-10 graph on the recorder's enclave of a gsg keystore and
# counts the world states it hears. Installs (idempotently) cyclonedds-dev, cyclonedds-tools and
# libddsc0debian, and the Python binding 0.10.2 built against them in $VENV (default
# ~/.cache/gsg/cyc010). Runs in a private network namespace (loopback only).
# Usage: scripts/probes/cyclone_security_probe.sh [KEYSTORE]   (default: a fresh one in a temp dir)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
VENV="${VENV:-$HOME/.cache/gsg/cyc010}"
if [ "${GSG_PROBE_IN_NETNS:-}" != 1 ]; then
  dpkg -s cyclonedds-dev libddsc0debian >/dev/null 2>&1 || DEBIAN_FRONTEND=noninteractive apt-get install -y -q cyclonedds-dev cyclonedds-tools libddsc0debian >&2
  if ! "$VENV/bin/python" -c "import cyclonedds.domain" 2>/dev/null; then
    home="$VENV-home"; mkdir -p "$home/lib" "$home/bin"
    ln -sfn /usr/include "$home/include"; ln -sf /usr/lib/x86_64-linux-gnu/libddsc.so* "$home/lib/"
    ln -sfn /usr/lib/x86_64-linux-gnu/cmake "$home/lib/cmake"; ln -sf /usr/bin/idlc "$home/bin/idlc"
    python3 -m venv "$VENV" && CYCLONEDDS_HOME="$home" "$VENV/bin/pip" install -q cyclonedds==0.10.2 >&2
  fi
  ks="${1:-$(mktemp -d)/keystore}"
  [ -d "$ks/enclaves/gsg/recorder" ] || "$root/target/release/gsg" security keystore "$ks" --scenario ss-10 >&2
  exec unshare -n env GSG_PROBE_IN_NETNS=1 "$0" "$ks"
fi
ks="$1"
ip link set lo up; ip link set lo multicast on; ip route add 224.0.0.0/4 dev lo 2>/dev/null || true
E="$ks/enclaves/gsg/recorder"
P=/usr/lib/x86_64-linux-gnu/libddsc0debian
log="$(dirname "$ks")/cyclone-trace.log"
lib() { echo "<Library path=\"$P/libdds_security_$1.so\" initFunction=\"init_$2\" finalizeFunction=\"finalize_$2\"/>"; }
export CYCLONEDDS_URI="<CycloneDDS><Domain id=\"any\"><General><Interfaces><NetworkInterface name=\"lo\" multicast=\"true\"/></Interfaces></General><Tracing><Verbosity>finest</Verbosity><OutputFile>$log</OutputFile></Tracing><Security><Authentication>$(lib auth authentication)<IdentityCertificate>file:$E/cert.pem</IdentityCertificate><IdentityCA>file:$E/identity_ca.cert.pem</IdentityCA><PrivateKey>file:$E/key.pem</PrivateKey></Authentication><AccessControl>$(lib ac access_control)<PermissionsCA>file:$E/permissions_ca.cert.pem</PermissionsCA><Governance>file:$E/governance.p7s</Governance><Permissions>file:$E/permissions.p7s</Permissions></AccessControl><Cryptographic>$(lib crypto crypto)</Cryptographic></Security></Domain></CycloneDDS>"
cd "$root"
target/release/gsg launch --host-network --scenario ss-10 --episodes 8 --seed 11 --secure "$ks" --policy policies/ss-10 \
  --step-timeout-ms 20000 --rate 15 > "$(dirname "$ks")/launch.out" 2>&1 &
L=$!
sleep 1
"$VENV/bin/python" scripts/probes/cyclone_security_probe.py 10
wait $L
echo "graph: $(grep -c '^summary' "$(dirname "$ks")/launch.out") episode summaries"
echo "Cyclone's handshakes (trace $log):"
grep -o "state=state_[a-z_]*" "$log" | sort | uniq -c | sort -rn | head -8
