#!/usr/bin/env bash
# A bounded long run of the graph (issue 15's soak): `gsg launch` of SCENARIO with its shipped
# patrol for SECONDS in a private network namespace (loopback only), every node's RSS and open
# file descriptors sampled from /proc every INTERVAL seconds, the steps played counted from the
# world's summaries. Prints per node the first and last RSS, the least-squares slope of RSS
# against steps (MB per 100k steps; also over the second half alone) and against time (MB/min),
# and the fd range; the step rate per window; writes the samples as CSV and the report as JSON
# under OUT.
# Usage: scripts/soak.sh [SECONDS (300)] [SCENARIO (ms-10)] [OUT (runs/soak)]
#   GSG_SOAK_INTERVAL (10), GSG_BIN (target/release/gsg).
# Not part of the test command (it runs for minutes); a short run is `scripts/soak.sh 60`.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
seconds="${1:-300}"; scenario="${2:-ms-10}"; out="${3:-$root/runs/soak}"
source "$root/tests/peers/netns.sh"
if [ "${GSG_SOAK_IN_NETNS:-}" != 1 ]; then
  gsg="$(built_bin soak "${GSG_BIN:-}" target/release/gsg --release --locked)"
  mkdir -p "$out"
  netns_reexec GSG_SOAK_IN_NETNS=1 GSG_BIN="$gsg" -- "$seconds" "$scenario" "$out"
  exit $?
fi
netns_up soak
cd "$root"
exec python3 - "$GSG_BIN" "$seconds" "$scenario" "$out" "${GSG_SOAK_INTERVAL:-10}" <<'PY'
import json, os, signal, subprocess, sys, threading, time

gsg, seconds, scenario, out, interval = sys.argv[1], float(sys.argv[2]), sys.argv[3], sys.argv[4], float(sys.argv[5])
launch = subprocess.Popen(
    [gsg, "launch", "--host-network", "--scenario", scenario, "--policy", "shipped", "--episodes", "100000000"],
    stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, start_new_session=True)
steps = [0]
def read():
    for line in launch.stdout:
        if line.startswith("summary "):
            steps[0] += json.loads(line[8:])["steps"]
threading.Thread(target=read, daemon=True).start()

def children(pid):
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            return [int(p) for p in f.read().split()]
    except OSError:
        return []

def node_name(pid):
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            args = f.read().split(b"\0")
    except OSError:
        return None
    args = [a.decode() for a in args if a]
    if "agent" in args and "--role" in args:
        return f"{args[args.index('--role') + 1]}_{args[args.index('--id') + 1]}"
    for kind in ("world", "allocator", "clock", "recorder"):
        if kind in args:
            return kind
    return None

def sample(pid):
    try:
        with open(f"/proc/{pid}/status") as f:
            rss = next(int(l.split()[1]) for l in f if l.startswith("VmRSS:")) / 1024
        fds = len(os.listdir(f"/proc/{pid}/fd"))
        return rss, fds
    except (OSError, StopIteration):
        return None

rows, start = [], time.monotonic()
try:
    while time.monotonic() - start < seconds and launch.poll() is None:
        time.sleep(interval)
        t = time.monotonic() - start
        for pid in children(launch.pid):
            name, s = node_name(pid), sample(pid)
            if name and s:
                rows.append((t, steps[0], name, pid, s[0], s[1]))
        print(f"soak: {t:6.0f} s, {steps[0]:8d} steps", file=sys.stderr, flush=True)
finally:
    os.killpg(launch.pid, signal.SIGTERM)
    launch.wait(timeout=30)

def slope(xs, ys):
    n = len(xs)
    if n < 2:
        return 0.0
    mx, my = sum(xs) / n, sum(ys) / n
    d = sum((x - mx) ** 2 for x in xs)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / d if d else 0.0

os.makedirs(out, exist_ok=True)
with open(os.path.join(out, "samples.csv"), "w") as f:
    f.write("seconds,steps,node,pid,rss_mb,fds\n")
    for r in rows:
        f.write(f"{r[0]:.1f},{r[1]},{r[2]},{r[3]},{r[4]:.2f},{r[5]}\n")
report = {"scenario": scenario, "seconds": seconds, "steps": steps[0], "nodes": {}}
print(f"\n{scenario}: {steps[0]} steps in {seconds:.0f} s\n")
print("| node | RSS first (MB) | RSS last (MB) | MB per 100k steps | second half: MB per 100k steps | MB/min | fds min-max |")
print("|---|---|---|---|---|---|---|")
# Skip the first sample of each node (start-up).
for name in sorted({r[2] for r in rows}):
    rs = [r for r in rows if r[2] == name][1:]
    if len(rs) < 2:
        continue
    per_step = slope([r[1] for r in rs], [r[4] for r in rs]) * 1e5
    # The second half alone: a warm-up that levels off (buffers, caches) against a steady leak.
    late = rs[len(rs) // 2:]
    late_step = slope([r[1] for r in late], [r[4] for r in late]) * 1e5
    per_min = slope([r[0] for r in rs], [r[4] for r in rs]) * 60
    fds = [r[5] for r in rs]
    report["nodes"][name] = {"rss_first_mb": rs[0][4], "rss_last_mb": rs[-1][4], "mb_per_100k_steps": per_step,
                             "second_half_mb_per_100k_steps": late_step, "mb_per_min": per_min,
                             "fds_min": min(fds), "fds_max": max(fds)}
    print(f"| {name} | {rs[0][4]:.1f} | {rs[-1][4]:.1f} | {per_step:+.3f} | {late_step:+.3f} | {per_min:+.3f} | {min(fds)}-{max(fds)} |")
windows = sorted({(r[0], r[1]) for r in rows})
rates = [(b[1] - a[1]) / (b[0] - a[0]) for a, b in zip(windows, windows[1:]) if b[0] > a[0]]
if rates:
    report["steps_per_s_windows"] = rates
    print(f"\nsteps/s per {interval:.0f}-s window: min {min(rates):.0f}, max {max(rates):.0f}")
with open(os.path.join(out, "report.json"), "w") as f:
    json.dump(report, f, indent=1)
PY
