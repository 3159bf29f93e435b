"""The gsg patrol graph as a ROS 2 launch file (ROS 2 Jazzy `launch`).

    ros2 launch launch_scripts/patrol.launch.py scenario:=ms-10 episodes:=20

starts the world, the allocator, the clock and every drone, ranger and attacker of the scenario,
each a `gsg node ...` process (one ROS 2 node each: `ros2 node list` shows `/gsg/world`,
`/gsg/drone_0`, ...), on the host's network and `ROS_DOMAIN_ID`. When the world has played its
episodes the launch shuts down (every node gets SIGINT and exits cleanly).

The node list and every command line come from `gsg launch --plan` with the same arguments, so
this file and the standalone launcher (`gsg launch`, the README's main command, which needs no
ROS install) start exactly the same graph. Arguments left empty take `gsg launch`'s defaults,
except `policy` and `alloc_policy`, which default to the policies shipped for the scenario
(`gsg launch --policy shipped --alloc-policy shipped`, one rule in gsg itself: `policies/<name>`,
`policies/alloc/<name>/copo/seed-0` or `.../copo`); `none` turns them off
(random patrol, uniform allocations).

`gsg` is the gsg binary: by default `$GSG_BIN`, else this checkout's `target/release/gsg`
(`cargo build --release -p gsg`), else `gsg` on `PATH`.
"""

import json
import os
import shutil
import subprocess
from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, ExecuteProcess, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration

ROOT = Path(__file__).resolve().parent.parent

# (launch argument, `gsg launch` option, description). An empty value leaves the option out.
OPTIONS = [
    ("scenario", "--scenario", "a preset (ss-15, ms-10, ...) or a scenario TOML file"),
    ("episodes", "--episodes", "episodes the world plays before the launch shuts down"),
    ("seed", "--seed", "run seed (the same seed gives the same episodes as `gsg simulate`)"),
    ("policy", "--policy", "patrol policy folder ('' = the scenario's shipped one, as gsg launch --policy shipped; none = random patrol)"),
    ("alloc_policy", "--alloc-policy", "allocation policy folder ('' = the scenario's shipped one, as gsg launch --alloc-policy shipped; none = uniform)"),
    ("deployment", "--deployment", "a planned deployment file (TOML/JSON) the allocator serves for the sides it names"),
    ("trace", "--trace", "write the world's JSON Lines trace here"),
    ("record", "--record", "record every /gsg topic and /clock into this new rosbag2 folder (MCAP)"),
    ("step_timeout_ms", "--step-timeout-ms", "the world's per-step action timeout"),
    ("startup_timeout_s", "--startup-timeout-s", "how long the world waits for the allocator and the agents"),
    ("beta", "--beta", "override the scenario's detection uncertainty"),
    ("kappa", "--kappa", "override the scenario's signal-observation uncertainty"),
    ("without", "--without", "comma-separated nodes not to start (e.g. ranger_1, to tele-operate it)"),
    ("service_mapping", "--service-mapping", "the allocator service's DDS mapping: enhanced (Fast DDS) or cyclone"),
    ("rate", "--rate", "paced mode: at most this many steps per wall-clock second ('' = as fast as the lockstep allows)"),
    ("secure", "--secure", "a DDS Security keystore (gsg security keystore DIR): every node on its enclave"),
    ("team", "--team", "how the defenders hear each other: direct (default) or relay (a team_relay node, docs/ros2.md)"),
]
FLAGS = [("no_clock", "--no-clock", "true: no /clock node")]


def default_gsg():
    if os.environ.get("GSG_BIN"):
        return os.environ["GSG_BIN"]
    built = ROOT / "target" / "release" / "gsg"
    if built.is_file():
        return str(built)
    return shutil.which("gsg") or "gsg"


def plan_command(values):
    """`gsg launch --plan ...` for the launch arguments' values (a dict of strings)."""
    cmd = [values["gsg"], "launch", "--plan"]
    for arg, option, _ in OPTIONS:
        v = values.get(arg, "")
        if arg in ("policy", "alloc_policy"):
            # '' = the scenario's shipped policy, resolved by gsg launch itself (one rule).
            if v == "":
                v = "shipped"
            elif v == "none":
                v = ""
        if v != "":
            cmd += [option, v]
    for arg, option, _ in FLAGS:
        if values.get(arg, "false").lower() in ("true", "1", "yes"):
            cmd.append(option)
    return cmd


def plan(values):
    """The nodes `gsg launch` would start: [{"name", "cmd", "respawn"}]."""
    cmd = plan_command(values)
    try:
        out = subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=ROOT).stdout
    except FileNotFoundError as e:
        raise RuntimeError(f"patrol.launch.py: no gsg binary at {cmd[0]!r} (set gsg:=PATH or GSG_BIN)") from e
    except subprocess.CalledProcessError as e:
        raise RuntimeError(f"patrol.launch.py: {' '.join(cmd)} failed: {e.stderr.strip()}") from e
    return json.loads(out)["nodes"]


def launch_nodes(context, *_args, **_kwargs):
    names = ["gsg", "respawn"] + [a for a, _, _ in OPTIONS] + [a for a, _, _ in FLAGS]
    values = {n: LaunchConfiguration(n).perform(context) for n in names}
    respawn = values["respawn"].lower() in ("true", "1", "yes")
    actions = []
    for node in plan(values):
        proc = ExecuteProcess(
            cmd=node["cmd"],
            name=node["name"],
            additional_env=node.get("env") or None,
            output="screen",
            respawn=respawn and node["respawn"],
            respawn_delay=1.0,
        )
        actions.append(proc)
        if node["name"] == "world":
            # The world ends the run: its exit shuts the launch (and so every node) down.
            actions.append(
                RegisterEventHandler(
                    OnProcessExit(
                        target_action=proc,
                        on_exit=[EmitEvent(event=Shutdown(reason="the world has played its episodes"))],
                    )
                )
            )
    return actions


def generate_launch_description():
    args = [DeclareLaunchArgument("gsg", default_value=default_gsg(), description="the gsg binary")]
    args.append(
        DeclareLaunchArgument(
            "respawn", default_value="false", description="true: restart a failed agent, allocator or clock node"
        )
    )
    for arg, _, description in OPTIONS:
        suffix = "" if arg in ("policy", "alloc_policy") else " ('' = gsg launch's default)"
        args.append(DeclareLaunchArgument(arg, default_value="", description=description + suffix))
    for arg, _, description in FLAGS:
        args.append(DeclareLaunchArgument(arg, default_value="false", description=description))
    return LaunchDescription(args + [OpaqueFunction(function=launch_nodes)])
