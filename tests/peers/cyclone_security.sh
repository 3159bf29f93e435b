#!/usr/bin/env bash
# A second DDS Security implementation on a gsg keystore (docs/ros2.md, "Security"): Debian's
# Cyclone DDS 0.10.2 with its security plugins joins the secured ss-10 graph twice over, in a
# private network namespace (loopback only):
#   - on the recorder's enclave it reads /gsg/world/state: it must take world states (the
#     authentication handshake, the key exchange and RustDDS's encrypted discovery and data all
#     work across the two implementations);
#   - on drone_0's enclave it publishes actions no role has on /gsg/drone_0/action: the world
#     must count them as rejected (RustDDS decodes Cyclone's encrypted data), and the episodes
#     must still equal in-process (exact lockstep).
# Installs (idempotently) cyclonedds-dev, cyclonedds-tools and libddsc0debian, and the Python
# binding 0.10.2 built against them in $VENV (default ~/.cache/gsg/cyc010).
# Usage: tests/peers/cyclone_security.sh   GSG_BIN=path to skip the build; GSG_CYCLONE_KEEP=DIR
# keeps the logs and Cyclone's trace there. Needs root (unshare -n, apt-get).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
VENV="${VENV:-$HOME/.cache/gsg/cyc010}"
if [ "${GSG_CYCLONE_IN_NETNS:-}" != 1 ]; then
  if [ "$(id -u)" != 0 ]; then echo "cyclone_security: needs root (unshare -n, apt-get); skipped"; exit 0; fi
  dpkg -s cyclonedds-dev libddsc0debian >/dev/null 2>&1 \
    || DEBIAN_FRONTEND=noninteractive apt-get install -y -q cyclonedds-dev cyclonedds-tools libddsc0debian >&2
  if ! "$VENV/bin/python" -c "import cyclonedds.domain" 2>/dev/null; then
    home="$VENV-home"; mkdir -p "$home/lib" "$home/bin"
    ln -sfn /usr/include "$home/include"; ln -sf /usr/lib/x86_64-linux-gnu/libddsc.so* "$home/lib/"
    ln -sfn /usr/lib/x86_64-linux-gnu/cmake "$home/lib/cmake"; ln -sf /usr/bin/idlc "$home/bin/idlc"
    python3 -m venv "$VENV" && CYCLONEDDS_HOME="$home" "$VENV/bin/pip" install -q cyclonedds==0.10.2 >&2
  fi
  source "$here/netns.sh"
  GSG_BIN="$(built_bin cyclone_security "${GSG_BIN:-}" target/debug/gsg -p gsg)"
  netns_reexec GSG_CYCLONE_IN_NETNS=1 GSG_BIN="$GSG_BIN" --
  exit $?
fi
source "$here/netns.sh"
netns_up cyclone_security
work="$(mktemp -d)"
trap 'if [ -n "${GSG_CYCLONE_KEEP:-}" ]; then cp -r "$work/." "$GSG_CYCLONE_KEEP/"; fi; rm -rf "$work"' EXIT
ks="$work/keystore"
"$GSG_BIN" security keystore "$ks" --scenario ss-10 --days 1 >"$work/keystore.log" 2>&1
P=/usr/lib/x86_64-linux-gnu/libddsc0debian
lib() { echo "<Library path=\"$P/libdds_security_$1.so\" initFunction=\"init_$2\" finalizeFunction=\"finalize_$2\"/>"; }
# Cyclone's configuration for enclave $1 (its trace in $work/cyclone-$1.log). SPDPInterval 1 s
# (Cyclone's default is 30 s): RustDDS re-arms a handshake that ran out of resends when the remote
# announces itself again, so a pair whose first attempts fail is retried within this run. The
# graph runs 20 episodes (about 30 s at 15 steps/s) and both peers for 25 s.
uri() {
  local e="$ks/enclaves/gsg/$1"
  echo "<CycloneDDS><Domain id=\"any\"><General><Interfaces><NetworkInterface name=\"lo\" multicast=\"true\"/></Interfaces></General><Discovery><SPDPInterval>1 s</SPDPInterval></Discovery><Tracing><Verbosity>config</Verbosity><OutputFile>$work/cyclone-$1.log</OutputFile></Tracing><Security><Authentication>$(lib auth authentication)<IdentityCertificate>file:$e/cert.pem</IdentityCertificate><IdentityCA>file:$e/identity_ca.cert.pem</IdentityCA><PrivateKey>file:$e/key.pem</PrivateKey></Authentication><AccessControl>$(lib ac access_control)<PermissionsCA>file:$e/permissions_ca.cert.pem</PermissionsCA><Governance>file:$e/governance.p7s</Governance><Permissions>file:$e/permissions.p7s</Permissions></AccessControl><Cryptographic>$(lib crypto crypto)</Cryptographic></Security></Domain></CycloneDDS>"
}
cd "$root"
# One attempt: both Cyclone peers, then the graph, then the checks. Measured 2026-12-20: with the
# graph started first, the world took none of the injector's actions in 5 of 14 runs and the
# listener took nothing in 1. The injector's case was RustDDS sending its crypto tokens before
# Cyclone had processed the final handshake message (fixed by the vendored
# key-exchange-after-final patch: 0 of 17 runs failed, 4 of 10 before); the listener's (the
# world never sees Cyclone's final handshake message, 3 of 17 runs) is mitigated by the
# stateless-reader-depth patch (0 of 25 runs since, 2026-12-22 and 24, graph first; docs/ros2.md,
# "Security"). The peers still start first and there are up to three attempts (each failed one
# is printed); three failures fail the test.
attempt() {
  # Cyclone's peers start before the graph (2026-12-20: 5 of 6 first attempts passed that way).
  CYCLONEDDS_URI="$(uri recorder)" "$VENV/bin/python" "$here/cyclone_secure_peer.py" listen 25 >"$work/listen.out" 2>&1 &
  C1=$!
  CYCLONEDDS_URI="$(uri drone_0)" "$VENV/bin/python" "$here/cyclone_secure_peer.py" inject 25 >"$work/inject.out" 2>&1 &
  C2=$!
  sleep 1
  # At most 180 s (a pass takes about 40): a graph that hangs at start-up fails this attempt
  # (exit 124) instead of holding the test command until CI's limit.
  timeout -k 10 180 "$GSG_BIN" launch --host-network --scenario ss-10 --episodes 20 --seed 11 --secure "$ks" --policy policies/ss-10 \
    --step-timeout-ms 20000 --lockstep exact --rate 15 --trace "$work/dds.jsonl" >"$work/launch.out" 2>&1 &
  L=$!
  set +e
  wait $C1; c1=$?
  wait $C2; c2=$?
  wait $L; l=$?
  set -e
  heard=$(sed -n 's/^heard \([0-9]*\)$/\1/p' "$work/listen.out")
  sent=$(sed -n 's/^sent \([0-9]*\)$/\1/p' "$work/inject.out")
  summaries=$(grep -c '^summary ' "$work/launch.out" || true)
  rejected=$(sed -n 's/^summary .*"rejected_messages":\([0-9]*\).*/\1/p' "$work/launch.out" | awk '{ s += $1 } END { print s + 0 }')
  missing=$(sed -n 's/^summary .*"missing_actions":\([0-9]*\).*/\1/p' "$work/launch.out" | awk '{ s += $1 } END { print s + 0 }')
  "$GSG_BIN" simulate --scenario ss-10 --episodes 20 --seed 11 --defender learned --policy policies/ss-10 \
    --trace "$work/sim.jsonl" >/dev/null 2>&1
  same=$(cmp -s "$work/dds.jsonl" "$work/sim.jsonl" && echo equal || echo DIFFERENT)
  echo "cyclone_security: graph exit $l$([ "$l" = 124 ] && echo ' (timed out)'), $summaries/20 summaries, $missing missing actions, trace $same; Cyclone on the recorder's enclave took ${heard:-?} world states (exit $c1); Cyclone on drone_0's enclave sent ${sent:-?} bad actions (exit $c2), the world rejected $rejected"
  if [ "$l" = 0 ] && [ "$c1" = 0 ] && [ "$c2" = 0 ] && [ "$summaries" = 20 ] && [ "$missing" = 0 ] && [ "$same" = equal ] \
    && [ "${heard:-0}" -gt 0 ] && [ "$rejected" -gt 0 ]; then
    echo "cyclone_security: ok (Cyclone DDS 0.10.2 with its security plugins reads the secured graph and gets data into it)"
  else
    echo "cyclone_security: attempt $1 FAILED"
    tail -n 5 "$work/listen.out" "$work/inject.out"
    grep -v '^summary\|^missing\|^timing' "$work/launch.out" | tail -n 10
    return 1
  fi
}
attempt 1 || attempt 2 || attempt 3 || { echo "cyclone_security: FAILED"; exit 1; }
