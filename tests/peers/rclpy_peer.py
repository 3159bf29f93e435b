#!/usr/bin/env python3
"""A real ROS 2 Jazzy peer (rclpy 7.1.6 on rmw_fastrtps_cpp, gsg_msgs built by colcon) of the gsg
graph. Run beside `gsg launch --host-network --scenario ss-10 --without ranger_1 ...` in one
private network namespace (tests/peers/rclpy_graph.sh). It

  1. lists the graph's nodes and topics as rclpy's discovery reports them, with each /gsg
     publisher's type name, QoS and type hash (the RIHS01 hash every endpoint announces in USER_DATA
     must equal the one rosidl generated for the type: `share/<pkg>/msg/<Type>.json`), and the type
     hash of every gsg subscription;
  2. subscribes every /gsg topic with rosidl's own Python types (Fast DDS's type support
     decoding our CDR), and after the first episode subscribes /gsg/map and /gsg/deployment a
     second time as a late joiner (transient local);
  3. tele-operates ranger_1 and drone_0 (the launch has neither node): answers each of their
     sensor messages with a TeamState and an Action, which the world must accept; drone_0 cycles
     its comm through signal, notify and none and publishes each Signal and Notify, which the
     world must apply (its world state shows drone_0's comm);
  4. lists and gets /gsg/world's parameters, tries to set one (refused with the node's message),
     and calls /gsg/allocator/get_deployment for both sides and with a bad side (ok=false).

Prints `RCLPY ok|FAILED: ...` lines; exits 0 only if every check passed.
Usage: rclpy_peer.py EPISODES TIMEOUT_S   (beside `gsg launch --without ranger_1 --without drone_0`)
"""

import json
import os
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters

from gsg_msgs.msg import Action, AgentSensor, Deployment, EpisodeSummary, Notify, Signal, TeamState, WorldState
from gsg_msgs.srv import GetDeployment
from nav_msgs.msg import OccupancyGrid
from rosgraph_msgs.msg import Clock
from visualization_msgs.msg import MarkerArray

TELEOPS = ["ranger_1", "drone_0"]
AGENTS = ["drone_0", "drone_1", "drone_2", "ranger_0", "ranger_1", "attacker_0"]
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
TOPICS = {
    "/gsg/world/state": (WorldState, RELIABLE),
    "/gsg/team/state": (TeamState, RELIABLE),
    "/gsg/episode/summary": (EpisodeSummary, RELIABLE),
    "/gsg/drones/signal": (Signal, RELIABLE),
    "/gsg/drones/notify": (Notify, RELIABLE),
    "/gsg/markers": (MarkerArray, RELIABLE),
    "/clock": (Clock, RELIABLE),
    "/gsg/map": (OccupancyGrid, LATCHED),
    "/gsg/deployment": (Deployment, LATCHED),
}
# The run-long subscriptions keep every episode's deployment (the late joiner's keep one).
KEEP = {"/gsg/deployment": QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                                      durability=DurabilityPolicy.TRANSIENT_LOCAL)}
for a in AGENTS:
    TOPICS[f"/gsg/{a}/sensor"] = (AgentSensor, RELIABLE)
    TOPICS[f"/gsg/{a}/action"] = (Action, RELIABLE)
TYPE_NAMES = {
    WorldState: "gsg_msgs/msg/WorldState", TeamState: "gsg_msgs/msg/TeamState",
    EpisodeSummary: "gsg_msgs/msg/EpisodeSummary", Signal: "gsg_msgs/msg/Signal", Notify: "gsg_msgs/msg/Notify",
    MarkerArray: "visualization_msgs/msg/MarkerArray", Clock: "rosgraph_msgs/msg/Clock",
    OccupancyGrid: "nav_msgs/msg/OccupancyGrid", Deployment: "gsg_msgs/msg/Deployment",
    AgentSensor: "gsg_msgs/msg/AgentSensor", Action: "gsg_msgs/msg/Action",
}


def rosidl_hash(ros_type):
    """The RIHS01 hash rosidl generated for `pkg/msg/Type`, from the installed type description."""
    pkg, _, name = ros_type.split("/")
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        path = os.path.join(prefix, "share", pkg, "msg", f"{name}.json")
        if os.path.exists(path):
            with open(path) as f:
                for h in json.load(f)["type_hashes"]:
                    if h["type_name"] == ros_type:
                        return h["hash_string"]
    return None


class Peer(Node):
    def __init__(self):
        super().__init__("rclpy_peer", namespace="/gsg")
        self.counts = {t: 0 for t in TOPICS}
        self.summaries = []
        self.deployments = {}
        self.sensor_allocations = {}
        self.acted = set()
        self.teleop_sent = 0
        self.late = {"/gsg/map": [], "/gsg/deployment": []}
        self.map_msg = None
        self.hold = True
        self.pending = []
        self.team = self.create_publisher(TeamState, "team/state", RELIABLE)
        self.actions = {a: self.create_publisher(Action, f"{a}/action", RELIABLE) for a in TELEOPS}
        self.signal = self.create_publisher(Signal, "drones/signal", RELIABLE)
        self.notify = self.create_publisher(Notify, "drones/notify", RELIABLE)
        self.last_comm = {}       # (episode, t) -> drone_0's comm in that step
        self.comms_sent = {TeamState.COMM_SIGNAL: 0, TeamState.COMM_NOTIFY: 0, TeamState.COMM_NONE: 0}
        self.comm_seen = {}       # (episode, t) -> drone_0's comm in the world state after step t
        for topic, (cls, qos) in TOPICS.items():
            self.create_subscription(cls, topic, lambda msg, t=topic: self.on(t, msg), KEEP.get(topic, qos))

    def on(self, topic, msg):
        self.counts[topic] += 1
        if topic == "/gsg/episode/summary":
            self.summaries.append(msg)
            print(f"RCLPY summary episode {msg.episode}: {msg.steps} steps, utility {msg.defender_utility:.3f}, "
                  f"missing {msg.missing_actions}, rejected {msg.rejected_messages}", flush=True)
        elif topic == "/gsg/deployment":
            self.deployments[msg.episode] = msg
        elif topic == "/gsg/map" and self.map_msg is None:
            self.map_msg = msg
        elif topic.endswith("/sensor") and msg.episode_start and msg.defender_allocation:
            self.sensor_allocations[msg.episode] = [(c.row, c.col) for c in msg.defender_allocation]
        elif topic == "/gsg/world/state" and len(msg.drone_comm) > 0 and msg.t > 0:
            self.comm_seen[(msg.episode, msg.t - 1)] = msg.drone_comm[0]
        if (topic in (f"/gsg/{a}/sensor" for a in TELEOPS) and not msg.done
                and (msg.agent_id, msg.episode, msg.t) not in self.acted):
            if self.hold:
                self.pending.append(msg)  # the world waits for the tele-operated agents while the checks run
                return
            self.answer(msg)

    def answer(self, msg):
        key = (msg.agent_id, msg.episode, msg.t)
        if key in self.acted:
            return
        self.acted.add(key)
        move = msg.t % 5
        if msg.agent_id.startswith("drone_"):
            comm = msg.t % 3  # signal, notify, none in turn
            last = self.last_comm.get((msg.episode, msg.t - 1), TeamState.COMM_NONE)
            self.last_comm[(msg.episode, msg.t)] = comm
            self.team.publish(TeamState(header=msg.header, episode=msg.episode, t=msg.t, agent_id=msg.agent_id,
                                        position=msg.position, detected=msg.detected, last_comm=last))
            self.actions[msg.agent_id].publish(Action(header=msg.header, episode=msg.episode, t=msg.t,
                                                      agent_id=msg.agent_id, action=move * 3 + comm))
            if comm == TeamState.COMM_SIGNAL:
                self.signal.publish(Signal(header=msg.header, episode=msg.episode, t=msg.t, drone_id=msg.agent_id,
                                           cell=msg.position))
            elif comm == TeamState.COMM_NOTIFY:
                self.notify.publish(Notify(header=msg.header, episode=msg.episode, t=msg.t, drone_id=msg.agent_id,
                                           cell=msg.position))
            self.comms_sent[comm] += 1
        else:
            self.team.publish(TeamState(header=msg.header, episode=msg.episode, t=msg.t, agent_id=msg.agent_id,
                                        position=msg.position, detected=False, last_comm=TeamState.COMM_NONE))
            self.actions[msg.agent_id].publish(Action(header=msg.header, episode=msg.episode, t=msg.t,
                                                      agent_id=msg.agent_id, action=move))
        self.teleop_sent += 1

    def subscribe_late(self):
        for topic in self.late:
            cls, qos = TOPICS[topic]
            self.create_subscription(cls, topic, lambda msg, t=topic: self.late[t].append(msg), qos)


def call(node, client, request, timeout=10.0, attempts=4):
    """A service call, re-sent if unanswered: a request written before the server has matched
    this client's reply reader is not answered (as with any DDS service)."""
    if not client.wait_for_service(timeout_sec=timeout):
        return None
    for _ in range(attempts):
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=timeout / attempts)
        if future.done():
            return future.result()
        client.remove_pending_request(future)
    return None


def main():
    episodes, seconds = int(sys.argv[1]), float(sys.argv[2])
    rclpy.init()
    node = Peer()
    ok = True

    def check(cond, what):
        nonlocal ok
        print(f"RCLPY {'ok' if cond else 'FAILED'}: {what}", flush=True)
        ok &= bool(cond)

    end = time.monotonic() + seconds
    graph_seen = None
    replies = {}
    seen_nodes = set()
    while time.monotonic() < end and len(node.summaries) < episodes:
        rclpy.spin_once(node, timeout_sec=0.05)
        # The graph as rclpy sees it over the whole run (ros_discovery_info may come late).
        seen_nodes |= {f"{ns.rstrip('/')}/{n}" for n, ns in node.get_node_names_and_namespaces()}
        if graph_seen is None and node.pending:
            # The graph is up and waits for ranger_1 (this peer): record discovery, make the
            # service and parameter calls and join the latched topics late, then let it run.
            topics = dict(node.get_topic_names_and_types())
            pubs = {t: node.get_publishers_info_by_topic(t) for t in TOPICS}
            subs = {t: node.get_subscriptions_info_by_topic(t) for t in TOPICS}
            graph_seen = (topics, pubs, subs)
            dep = node.create_client(GetDeployment, "/gsg/allocator/get_deployment")
            for side, label in [(GetDeployment.Request.SIDE_DEFENDER, "defender"),
                                (GetDeployment.Request.SIDE_ATTACKER, "attacker"), (7, "bad side 7")]:
                replies[label] = call(node, dep, GetDeployment.Request(side=side, episode=0, seed=1))
            lp = node.create_client(ListParameters, "/gsg/world/list_parameters")
            gp = node.create_client(GetParameters, "/gsg/world/get_parameters")
            replies["list"] = call(node, lp, ListParameters.Request())
            replies["get"] = call(node, gp, GetParameters.Request(names=["seed", "scenario", "step_timeout_ms"]))
            sp = node.create_client(SetParameters, "/gsg/world/set_parameters")
            replies["set"] = call(node, sp, SetParameters.Request(parameters=[Parameter(
                name="seed", value=ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=2))]))
            node.subscribe_late()
            late_end = time.monotonic() + 5
            while time.monotonic() < late_end and not all(node.late.values()):
                rclpy.spin_once(node, timeout_sec=0.05)
            node.hold = False
            for msg in node.pending:
                node.answer(msg)
            node.pending.clear()
    check(graph_seen is not None, "the graph came up (ranger_1's sensor reached rclpy)")
    if graph_seen is not None:
        topics, pubs, subs = graph_seen
        names = seen_nodes
        want_nodes = {"/gsg/world", "/gsg/allocator", "/gsg/clock"} | {f"/gsg/{a}" for a in AGENTS if a not in TELEOPS}
        check(want_nodes <= names, f"rclpy lists the nodes: {sorted(names)} (missing {sorted(want_nodes - names)})")
        wrong = []
        wrong_hash = []
        n_pub = n_sub = n_internal = 0
        for t, (cls, qos) in TOPICS.items():
            want = rosidl_hash(TYPE_NAMES[cls])
            if want is None:
                wrong_hash.append(f"{t}: no rosidl type description for {TYPE_NAMES[cls]}")
            for e in subs.get(t, []):
                # ros2-client's spinner subscribes /clock itself, as builtin_interfaces/msg/Time and
                # under no node (docs/ros2.md, the /clock pitfall): not a gsg endpoint.
                if e.node_name == "_NODE_NAME_UNKNOWN_" and t == "/clock":
                    n_internal += 1
                elif e.node_name != "rclpy_peer":
                    n_sub += 1
                    if str(e.topic_type_hash) != want:
                        wrong_hash.append(f"{t}: subscription of {e.node_name} {e.topic_type_hash}")
            if t in (f"/gsg/{a}/action" for a in TELEOPS):
                continue  # published by this peer only
            types = topics.get(t, [])
            if TYPE_NAMES[cls] not in types:
                wrong.append(f"{t}: types {types}")
            ours = [p for p in pubs[t] if p.node_name != "rclpy_peer"]
            if not ours:
                wrong.append(f"{t}: no gsg publisher")
            for p in ours:
                if p.qos_profile.reliability != ReliabilityPolicy.RELIABLE or p.qos_profile.durability != qos.durability:
                    wrong.append(f"{t}: {p.node_name} QoS {p.qos_profile.reliability}/{p.qos_profile.durability}")
                n_pub += 1
                if str(p.topic_type_hash) != want:
                    wrong_hash.append(f"{t}: publisher of {p.node_name} {p.topic_type_hash}, rosidl {want}")
        check(not wrong, f"every topic's type name and QoS as rclpy's discovery reports them ({wrong})")
        check(n_pub > 0 and n_sub > 0 and not wrong_hash,
              f"type hashes: {n_pub} gsg publishers and {n_sub} gsg subscriptions announce rosidl's RIHS01 hash "
              f"({wrong_hash}; {n_internal} ros2-client-internal /clock subscriptions left out)")
    check(len(node.summaries) == episodes, f"{len(node.summaries)}/{episodes} episode summaries")
    silent = sorted(t for t, n in node.counts.items() if n == 0)
    check(not silent, f"decoded every topic with rosidl's types ({sum(node.counts.values())} messages; silent {silent})")
    m = node.map_msg
    check(m is not None and m.info.width == 10 and len(m.data) == 100 and max(m.data) == 100,
          "map: the 10x10 density map, max-normalised to 100")
    check(all(s.episode in node.deployments and list(node.deployments[s.episode].agent_ids) == AGENTS
              and [(c.row, c.col) for c in node.deployments[s.episode].cells[:5]] == node.sensor_allocations.get(s.episode)
              for s in node.summaries),
          "deployment: every episode's, the defenders' cells as in the sensors")
    check(len(node.late["/gsg/map"]) >= 1 and len(node.late["/gsg/deployment"]) >= 1,
          f"late joiner got the latched map and deployment ({len(node.late['/gsg/map'])}, "
          f"{len(node.late['/gsg/deployment'])})")
    check(node.teleop_sent > 0 and all(s.missing_actions == 0 and s.rejected_messages == 0 for s in node.summaries),
          f"tele-operated {' and '.join(TELEOPS)} from rclpy: {node.teleop_sent} actions, none missing or rejected")
    applied = {k: c for k, c in node.last_comm.items() if k in node.comm_seen}
    differ = sorted((k, c, node.comm_seen[k]) for k, c in applied.items() if node.comm_seen[k] != c)
    check(node.comms_sent[TeamState.COMM_SIGNAL] > 0 and node.comms_sent[TeamState.COMM_NOTIFY] > 0
          and len(applied) >= 0.9 * len(node.last_comm) and not differ,
          f"drone_0's signal and notify from rclpy ({node.comms_sent[TeamState.COMM_SIGNAL]} signals, "
          f"{node.comms_sent[TeamState.COMM_NOTIFY]} notifies) applied by the world in {len(applied)} of "
          f"{len(node.last_comm)} steps as sent (differ: {differ[:5]})")
    d, a, bad = replies.get("defender"), replies.get("attacker"), replies.get("bad side 7")
    check(d is not None and d.ok and len(d.cells) == 5 and a is not None and a.ok and len(a.cells) == 1,
          f"GetDeployment for both sides: {d and list(d.agent_ids)}, {a and list(a.agent_ids)}")
    check(bad is not None and not bad.ok and bad.message, f"a bad request answered ok=false: {bad and bad.message!r}")
    lst, got = replies.get("list"), replies.get("get")
    want_params = {"scenario", "grid", "beta", "kappa", "seed", "episodes", "step_timeout_ms"}
    check(lst is not None and want_params <= set(lst.result.names), f"list_parameters: {lst and list(lst.result.names)}")
    check(got is not None and len(got.values) == 3 and got.values[0].integer_value == 1
          and got.values[1].string_value == "ss-10" and got.values[2].integer_value == 60000,
          f"get_parameters seed, scenario, step_timeout_ms: {got and [str(v) for v in got.values]}")
    st = replies.get("set")
    check(st is not None and len(st.results) == 1 and not st.results[0].successful
          and "read-only" in st.results[0].reason,
          f"set_parameters seed refused with the node's message: {st and [(r.successful, r.reason) for r in st.results]}")
    node.destroy_node()
    rclpy.try_shutdown()
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
