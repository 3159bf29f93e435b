#!/usr/bin/env python3
"""An example rclpy dashboard for the gsg ROS 2 graph (see docs/ros2.md).

Needs ROS 2 Jazzy with the gsg_msgs interface package built from msgs/ (colcon build
--packages-select gsg_msgs; source install/setup.bash), or the wheels of
scripts/setup-ros-jazzy.sh (`source "$(scripts/setup-ros-jazzy.sh)"`, then run it with
"$GSG_ROS_PYTHON"); tests/peers/rclpy_graph.sh runs it in the test command. Start the graph where
this machine can see it:

    gsg launch --host-network --scenario ss-15 --episodes 20 --policy policies/ss-15
    python3 dashboards/dashboard.py [--exit-after N]

With --exit-after N it exits (status 0) after the N-th episode summary.

Subscribes /gsg/world/state (gsg_msgs/msg/WorldState), /gsg/map (nav_msgs/msg/OccupancyGrid,
transient local: the density map x 100), /gsg/deployment (gsg_msgs/msg/Deployment, transient
local: the episode's start cells and where they came from) and /gsg/episode/summary
(gsg_msgs/msg/EpisodeSummary), and redraws a text view of the park after every step.
"""

import sys

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from gsg_msgs.msg import Deployment, EpisodeSummary, WorldState
from nav_msgs.msg import OccupancyGrid

STATUS = {0: "active", 1: "fleeing", 2: "captured", 3: "fled"}


class Dashboard(Node):
    def __init__(self, exit_after=None):
        super().__init__("dashboard", namespace="/gsg")
        self.exit_after = exit_after
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.grid = None  # density x 100, row-major
        self.n = 0
        self.summaries = []
        self.deployment = None
        self.create_subscription(WorldState, "world/state", self.on_state, reliable)
        self.create_subscription(OccupancyGrid, "map", self.on_map, latched)
        self.create_subscription(EpisodeSummary, "episode/summary", self.on_summary, reliable)
        self.create_subscription(Deployment, "deployment", self.on_deployment, latched)

    def on_deployment(self, msg):
        self.deployment = msg
        cells = ", ".join(f"{a}@({c.row},{c.col})" for a, c in zip(msg.agent_ids, msg.cells))
        self.get_logger().info(f"episode {msg.episode} deployment ({msg.source}): {cells}")

    def on_map(self, msg):
        self.n = msg.info.width
        self.grid = list(msg.data)

    def on_summary(self, msg):
        self.summaries.append(msg)
        mean = sum(s.defender_utility for s in self.summaries) / len(self.summaries)
        self.get_logger().info(
            f"episode {msg.episode}: {msg.steps} steps, utility {msg.defender_utility:.2f} "
            f"(mean {mean:.2f} over {len(self.summaries)}), captures {msg.captures}, fled {msg.fled}, "
            f"missing {msg.missing_actions}, rejected {msg.rejected_messages}")
        if self.exit_after is not None and len(self.summaries) >= self.exit_after:
            raise SystemExit(0)

    def on_state(self, msg):
        n = self.n or 1 + max([c.row for c in list(msg.drones) + list(msg.rangers) + list(msg.attackers)] + [0])
        n = max(n, 1 + max([c.col for c in list(msg.drones) + list(msg.rangers) + list(msg.attackers)] + [0]))
        rows = []
        for r in range(n):
            line = []
            for c in range(n):
                ch = "."
                if self.grid and len(self.grid) == n * n and self.grid[r * n + c] >= 70:
                    ch = ":"  # dense animals
                for i, a in enumerate(msg.attackers):
                    if (a.row, a.col) == (r, c):
                        ch = "A" if msg.attacker_status[i] < 2 else "x"
                for d in msg.drones:
                    if (d.row, d.col) == (r, c):
                        ch = "D"
                for g in msg.rangers:
                    if (g.row, g.col) == (r, c):
                        ch = "R"
                line.append(ch)
            rows.append(" ".join(line))
        status = ", ".join(STATUS.get(s, "?") for s in msg.attacker_status)
        print("\x1b[2J\x1b[H", end="")
        print(f"episode {msg.episode}  t {msg.t}  utility {msg.defender_utility:.2f}  "
              f"captures {msg.captures}  fled {msg.fled}  attackers: {status}")
        print(f"missing actions {msg.missing_actions}  rejected messages {msg.rejected_messages}")
        if self.deployment is not None and self.deployment.episode == msg.episode:
            print(f"deployment: {self.deployment.source}")
        print("\n".join(rows), flush=True)


def main():
    import argparse

    ap = argparse.ArgumentParser(description="A text dashboard of the gsg ROS 2 graph.")
    ap.add_argument("--exit-after", type=int, default=None, metavar="N",
                    help="exit after the N-th episode summary")
    args, ros_args = ap.parse_known_args()
    rclpy.init(args=[sys.argv[0]] + ros_args)
    node = Dashboard(args.exit_after)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, SystemExit):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
