#!/usr/bin/env python3
"""An rclpy participant that joins a running gsg graph, watches it and leaves mid-run
(tests/peers/rclpy_graph.sh): it subscribes /gsg/world/state, /gsg/episode/summary and the
latched /gsg/map (it publishes nothing) and exits after
LEAVE_AFTER episode summaries. The graph's trace must not notice it.

Prints `VISITOR joined at episode E`, `VISITOR left after episode E (N states)`; exits 0 if it saw
world states, the map and LEAVE_AFTER summaries before TIMEOUT_S.
Usage: rclpy_visitor.py LEAVE_AFTER TIMEOUT_S
"""

import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from gsg_msgs.msg import EpisodeSummary, WorldState
from nav_msgs.msg import OccupancyGrid


def main():
    leave_after, seconds = int(sys.argv[1]), float(sys.argv[2])
    rclpy.init()
    node = Node("rclpy_visitor", namespace="/gsg")
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    seen = {"states": 0, "map": 0, "summaries": []}
    node.create_subscription(WorldState, "world/state", lambda m: seen.__setitem__("states", seen["states"] + 1),
                             reliable)
    node.create_subscription(EpisodeSummary, "episode/summary", lambda m: seen["summaries"].append(m.episode),
                             reliable)
    node.create_subscription(OccupancyGrid, "map", lambda m: seen.__setitem__("map", seen["map"] + 1), latched)
    end = time.monotonic() + seconds
    joined = None
    while time.monotonic() < end and len(seen["summaries"]) < leave_after:
        rclpy.spin_once(node, timeout_sec=0.05)
        if joined is None and seen["summaries"]:
            joined = seen["summaries"][0]
            print(f"VISITOR joined at episode {joined}", flush=True)
    last = seen["summaries"][-1] if seen["summaries"] else None
    print(f"VISITOR left after episode {last} ({seen['states']} states, map {seen['map']})", flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    sys.exit(0 if seen["states"] > 0 and seen["map"] > 0 and len(seen["summaries"]) >= leave_after else 1)


if __name__ == "__main__":
    main()
