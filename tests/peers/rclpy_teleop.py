#!/usr/bin/env python3
"""A defender tele-operated from rclpy with actions only, as a user's own rclpy agent may be
written: it answers each of AGENT's sensor messages with an Action and never publishes a team
state (tests/peers/rclpy_graph.sh, part 3). The other defenders must stop waiting for its team
state after a few steps (nodes/src/agent.rs, TeamWait) instead of paying the team timeout on
every step.

Prints `TELEOP summary ...` per episode and `TELEOP ok|FAILED: ...`; exits 0 if EPISODES episode
summaries came with no missing and no rejected action before TIMEOUT_S.
Usage: rclpy_teleop.py AGENT EPISODES TIMEOUT_S
"""

import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from gsg_msgs.msg import Action, AgentSensor, EpisodeSummary


def main():
    agent, episodes, seconds = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    rclpy.init()
    node = Node("rclpy_teleop", namespace="/gsg")
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(Action, f"{agent}/action", reliable)
    acted, summaries = set(), []

    def on_sensor(m):
        if not m.done and (m.episode, m.t) not in acted:
            acted.add((m.episode, m.t))
            pub.publish(Action(header=m.header, episode=m.episode, t=m.t, agent_id=agent, action=m.t % 5))

    def on_summary(m):
        summaries.append(m)
        print(f"TELEOP summary episode {m.episode}: {m.steps} steps, missing {m.missing_actions}, "
              f"rejected {m.rejected_messages}", flush=True)

    node.create_subscription(AgentSensor, f"{agent}/sensor", on_sensor, reliable)
    node.create_subscription(EpisodeSummary, "episode/summary", on_summary, reliable)
    end = time.monotonic() + seconds
    while time.monotonic() < end and len(summaries) < episodes:
        rclpy.spin_once(node, timeout_sec=0.05)
    good = len(summaries) == episodes and all(s.missing_actions == 0 and s.rejected_messages == 0 for s in summaries)
    print(f"TELEOP {'ok' if good else 'FAILED'}: {len(summaries)}/{episodes} episodes with {len(acted)} actions "
          f"from rclpy and no team state, none missing or rejected", flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    sys.exit(0 if good else 1)


if __name__ == "__main__":
    main()
