"""Checks launch_scripts/patrol.launch.py without a ROS 2 install (tests/peers/launch_file_check.sh).

ROS 2's `launch` package is not installable here, so the file is loaded with small stand-ins for
the parts of the Jazzy `launch` API it uses (same names, same keyword arguments; an unknown
keyword fails), which record what the file builds. Then:
  1. the declared arguments and their defaults;
  2. the processes it would start are exactly `gsg launch --plan`'s, with the shipped policies of
     the scenario by default, `none` turning them off, options passed through;
  3. the world's exit is wired to a Shutdown event;
  4. the planned processes are really started, as `ros2 launch` would (inside the caller's private
     network namespace): the world plays its episodes, then every other node gets SIGINT (what
     the Shutdown does) and must exit 0 within 15 s.
This proves the file's logic and the commands it runs; that the real `ros2 launch` accepts it is
checked only against these stand-ins (docs/ros2.md says so).

Usage: python3 test_launch_file.py GSG_BIN
"""

import importlib.util
import json
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LAUNCH_FILE = ROOT / "launch_scripts" / "patrol.launch.py"


class Recorded:
    """A constructed launch entity: its class name and keyword arguments."""

    KEYWORDS: tuple = ()

    def __init__(self, *args, **kwargs):
        unknown = set(kwargs) - set(self.KEYWORDS)
        if unknown or len(args) > self.POSITIONAL:
            raise TypeError(f"{type(self).__name__}: unexpected arguments {sorted(unknown)} {args}")
        self.args = args
        self.kwargs = kwargs


def entity(name, positional, keywords):
    return type(name, (Recorded,), {"POSITIONAL": positional, "KEYWORDS": tuple(keywords)})


class LaunchConfiguration:
    def __init__(self, variable_name, *, default=None):
        self.name = variable_name
        self.default = default

    def perform(self, context):
        return context.launch_configurations.get(self.name, self.default)


class Context:
    def __init__(self, configurations):
        self.launch_configurations = dict(configurations)


def stand_ins():
    """sys.modules entries for launch, launch.actions, launch.event_handlers, launch.events,
    launch.substitutions (the names patrol.launch.py imports, with their Jazzy signatures)."""
    launch = types.ModuleType("launch")
    launch.LaunchDescription = entity("LaunchDescription", 1, [])
    actions = types.ModuleType("launch.actions")
    actions.DeclareLaunchArgument = entity(
        "DeclareLaunchArgument", 1, ["default_value", "description", "choices", "condition"]
    )
    actions.EmitEvent = entity("EmitEvent", 0, ["event", "condition"])
    actions.ExecuteProcess = entity(
        "ExecuteProcess",
        0,
        [
            "cmd", "name", "cwd", "env", "additional_env", "shell", "sigterm_timeout", "sigkill_timeout",
            "emulate_tty", "output", "output_format", "cached_output", "log_cmd", "on_exit", "respawn",
            "respawn_delay", "prefix", "condition",
        ],
    )
    actions.OpaqueFunction = entity("OpaqueFunction", 0, ["function", "args", "kwargs", "condition"])
    actions.RegisterEventHandler = entity("RegisterEventHandler", 1, ["event_handler", "condition"])
    handlers = types.ModuleType("launch.event_handlers")
    handlers.OnProcessExit = entity("OnProcessExit", 0, ["target_action", "on_exit"])
    events = types.ModuleType("launch.events")
    events.Shutdown = entity("Shutdown", 0, ["reason", "due_to_sigint"])
    subs = types.ModuleType("launch.substitutions")
    subs.LaunchConfiguration = LaunchConfiguration
    launch.actions, launch.event_handlers, launch.events, launch.substitutions = actions, handlers, events, subs
    return {
        "launch": launch,
        "launch.actions": actions,
        "launch.event_handlers": handlers,
        "launch.events": events,
        "launch.substitutions": subs,
    }


def load():
    sys.modules.update(stand_ins())
    spec = importlib.util.spec_from_file_location("patrol_launch", LAUNCH_FILE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


FAILED = []


def check(cond, what):
    print(f"LAUNCH {'ok' if cond else 'FAILED'}: {what}", flush=True)
    if not cond:
        FAILED.append(what)


def nodes_for(mod, desc, values):
    """Runs the file's OpaqueFunction with these argument values: (processes, event handlers)."""
    declared = {a.args[0]: a.kwargs.get("default_value") for a in desc.args[0] if type(a).__name__ == "DeclareLaunchArgument"}
    config = dict(declared)
    config.update(values)
    opaque = [a for a in desc.args[0] if type(a).__name__ == "OpaqueFunction"]
    out = opaque[0].kwargs["function"](Context(config))
    procs = [a for a in out if type(a).__name__ == "ExecuteProcess"]
    handlers = [a for a in out if type(a).__name__ == "RegisterEventHandler"]
    return procs, handlers


def gsg_plan(gsg, *args):
    out = subprocess.run([gsg, "launch", "--plan", *args], check=True, capture_output=True, text=True).stdout
    return json.loads(out)["nodes"]


def main():
    gsg = sys.argv[1]
    mod = load()
    desc = mod.generate_launch_description()
    declared = {a.args[0]: a.kwargs.get("default_value") for a in desc.args[0] if type(a).__name__ == "DeclareLaunchArgument"}
    want_args = {"gsg", "respawn", "scenario", "episodes", "seed", "policy", "alloc_policy", "deployment", "trace", "record",
                 "step_timeout_ms", "startup_timeout_s", "beta", "kappa", "without", "service_mapping", "no_clock"}
    check(want_args <= set(declared), f"declared arguments {sorted(declared)}")

    # Defaults: the scenario's shipped policies.
    values = {"gsg": gsg, "scenario": "ss-10", "episodes": "2", "seed": "3"}
    procs, handlers = nodes_for(mod, desc, values)
    copo = ROOT / "policies" / "alloc" / "ss-10" / "copo"
    pol, alloc = str(ROOT / "policies" / "ss-10"), str(copo / "seed-0" if (copo / "seed-0").is_dir() else copo)
    want = gsg_plan(gsg, "--scenario", "ss-10", "--episodes", "2", "--seed", "3", "--policy", pol, "--alloc-policy", alloc)
    got = [{"name": p.kwargs["name"], "cmd": p.kwargs["cmd"]} for p in procs]
    check(got == [{"name": n["name"], "cmd": n["cmd"]} for n in want], "processes = gsg launch --plan with the shipped policies")
    names = [n["name"] for n in want]
    check(
        names == ["allocator", "clock", "drone_0", "drone_1", "drone_2", "ranger_0", "ranger_1", "attacker_0", "world"],
        f"ss-10 nodes {names}",
    )
    world = [p for p in procs if p.kwargs["name"] == "world"]
    wired = [
        h for h in handlers
        if h.args and h.args[0].kwargs.get("target_action") is world[0]
        and any(type(e).__name__ == "EmitEvent" and type(e.kwargs["event"]).__name__ == "Shutdown" for e in h.args[0].kwargs["on_exit"])
    ]
    check(len(wired) == 1, "the world's exit emits Shutdown")
    check(all(p.kwargs["respawn"] is False for p in procs), "respawn off by default")

    # none, pass-through options, respawn.
    procs2, _ = nodes_for(
        mod, desc,
        {"gsg": gsg, "scenario": "ms-10", "policy": "none", "alloc_policy": "none", "service_mapping": "cyclone",
         "without": "ranger_1", "no_clock": "true", "respawn": "true", "step_timeout_ms": "900"},
    )
    want2 = gsg_plan(gsg, "--scenario", "ms-10", "--step-timeout-ms", "900", "--without", "ranger_1",
                     "--service-mapping", "cyclone", "--no-clock")
    check([p.kwargs["cmd"] for p in procs2] == [n["cmd"] for n in want2], "none/without/no_clock/service_mapping pass through")
    check(all("--random-patrol" in p.kwargs["cmd"] for p in procs2 if p.kwargs["name"].startswith(("drone", "ranger"))),
          "policy:=none: random patrol")
    check({p.kwargs["name"]: p.kwargs["respawn"] for p in procs2}.get("drone_0") is True
          and {p.kwargs["name"]: p.kwargs["respawn"] for p in procs2}.get("world") is False,
          "respawn:=true restarts agents, never the world")
    # secure:=DIR: every process gets ROS 2's security variables for its own enclave.
    with tempfile.TemporaryDirectory() as ks:
        subprocess.run([gsg, "security", "keystore", ks, "--scenario", "ss-10"], check=True, capture_output=True)
        procs3, _ = nodes_for(mod, desc, {"gsg": gsg, "scenario": "ss-10", "policy": "none", "alloc_policy": "none",
                                          "secure": ks})
        want3 = gsg_plan(gsg, "--scenario", "ss-10", "--secure", ks)
        check([p.kwargs["additional_env"] for p in procs3] == [n["env"] for n in want3], "secure:=DIR passes each node's env")
        check(all(p.kwargs["additional_env"]["ROS_SECURITY_ENCLAVE_OVERRIDE"] == "/gsg/" + p.kwargs["name"]
                  and p.kwargs["additional_env"]["ROS_SECURITY_STRATEGY"] == "Enforce" for p in procs3),
              "secure:=DIR: each node on its enclave /gsg/<name>, enforced")
    check(all(p.kwargs.get("additional_env") is None for p in procs2), "no security variables without secure")
    try:
        nodes_for(mod, desc, {"gsg": gsg, "scenario": "no-such-scenario"})
        check(False, "a bad scenario is an error")
    except RuntimeError as e:
        check("no-such-scenario" in str(e), f"a bad scenario is an error naming it: {str(e)[:160]}")

    # Run what the launch file starts, as ros2 launch would, then shut it down with SIGINT.
    logs = Path(tempfile.mkdtemp(prefix="gsg-launch-file-"))
    started = []
    for p in procs:
        log = open(logs / f"{p.kwargs['name']}.log", "w")
        stdout = subprocess.PIPE if p.kwargs["name"] == "world" else log
        started.append(subprocess.Popen(p.kwargs["cmd"], stdout=stdout, stderr=log, text=True))
    by_name = dict(zip([p.kwargs["name"] for p in procs], started))
    try:
        out, _ = by_name["world"].communicate(timeout=300)
        err = (logs / "world.log").read_text()
        check(by_name["world"].returncode == 0, f"the world exited 0 ({by_name['world'].returncode}): {err[-600:]}")
        summaries = [json.loads(line[len("summary "):]) for line in out.splitlines() if line.startswith("summary ")]
        check(len(summaries) == 2 and all(s["missing_actions"] == 0 for s in summaries),
              f"2 episodes, no missing action: {summaries}")
        for name, proc in by_name.items():
            if name != "world":
                proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + 15
        for name, proc in by_name.items():
            if name == "world":
                continue
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
                check(proc.returncode == 0, f"{name} exited {proc.returncode} on SIGINT")
            except subprocess.TimeoutExpired:
                check(False, f"{name} still running 15 s after SIGINT")
    finally:
        for proc in started:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    if FAILED:
        for f in sorted(logs.glob("*.log")):
            print(f"---- {f.name}\n" + "\n".join(f.read_text().splitlines()[-8:]), flush=True)
    shutil.rmtree(logs, ignore_errors=True)
    print("LAUNCH " + ("passed" if not FAILED else f"FAILED: {FAILED}"), flush=True)
    sys.exit(1 if FAILED else 0)


if __name__ == "__main__":
    main()
