"""graph_peer: a Cyclone DDS (Python) peer of the whole gsg graph (tests/peers/graph_interop.sh).

Run beside `gsg launch --host-network --scenario ss-10 --without ranger_1 ...` in one private
network namespace. With the types msggen.py builds from msgs/, it
  1. lists every ROS 2 node from `ros_discovery_info` (rmw_dds_common/msg/ParticipantEntitiesInfo,
     defined below: ROS 2 Jazzy's 16-byte Gid),
  2. subscribes and decodes every /gsg topic (world/state, team/state, episode/summary,
     drones/signal, drones/notify, each agent's sensor and action) and /clock
     (rosgraph_msgs/msg/Clock), /gsg/map (nav_msgs/msg/OccupancyGrid, transient local),
     /gsg/deployment (transient local; each episode's cells, checked against the sensors) and
     /gsg/markers (visualization_msgs/msg/MarkerArray, Jazzy's Marker),
  3. tele-operates ranger_1 (the launch has no ranger_1 node): answers each of its sensor
     messages with a TeamState and an Action, which the world must accept,
  4. calls the allocator service /gsg/allocator/get_deployment (ROS 2 "Enhanced" mapping: the
     plain request on rq/...Request, the reply on rr/...Reply).
Exits 0 when all four worked and the world reported no missing and no rejected message in any
episode; 1 otherwise. Every line it prints starts `PEER`.

Usage: python graph_peer.py EPISODES [SECONDS] (default 120). Domain: ROS_DOMAIN_ID (default 0).
"""

import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import cyclonedds.idl.types as T  # noqa: E402
from cyclonedds.core import Policy, Qos  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

import msggen  # noqa: E402

m = msggen.load()


@dataclass
class Gid(IdlStruct, typename="rmw_dds_common::msg::dds_::Gid_"):
    data: T.array[T.uint8, 16] = field(default_factory=lambda: [0] * 16)


@dataclass
class NodeEntitiesInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::NodeEntitiesInfo_"):
    node_namespace: str = ""
    node_name: str = ""
    reader_gid_seq: T.sequence[Gid] = field(default_factory=list)
    writer_gid_seq: T.sequence[Gid] = field(default_factory=list)


@dataclass
class ParticipantEntitiesInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"):
    gid: Gid = field(default_factory=Gid)
    node_entities_info_seq: T.sequence[NodeEntitiesInfo] = field(default_factory=list)


# rcl_interfaces (ROS 2 Jazzy): what `ros2 param list/get` sends to a node's parameter services.
@dataclass
class ListParameters_Request(IdlStruct, typename="rcl_interfaces::srv::dds_::ListParameters_Request_"):
    prefixes: T.sequence[str] = field(default_factory=list)
    depth: T.uint64 = 0


@dataclass
class ListParametersResult(IdlStruct, typename="rcl_interfaces::msg::dds_::ListParametersResult_"):
    names: T.sequence[str] = field(default_factory=list)
    prefixes: T.sequence[str] = field(default_factory=list)


@dataclass
class ListParameters_Response(IdlStruct, typename="rcl_interfaces::srv::dds_::ListParameters_Response_"):
    result: ListParametersResult = field(default_factory=ListParametersResult)


@dataclass
class ParameterValue(IdlStruct, typename="rcl_interfaces::msg::dds_::ParameterValue_"):
    type: T.uint8 = 0
    bool_value: bool = False
    integer_value: T.int64 = 0
    double_value: T.float64 = 0.0
    string_value: str = ""
    byte_array_value: T.sequence[T.uint8] = field(default_factory=list)
    bool_array_value: T.sequence[bool] = field(default_factory=list)
    integer_array_value: T.sequence[T.int64] = field(default_factory=list)
    double_array_value: T.sequence[T.float64] = field(default_factory=list)
    string_array_value: T.sequence[str] = field(default_factory=list)


@dataclass
class GetParameters_Request(IdlStruct, typename="rcl_interfaces::srv::dds_::GetParameters_Request_"):
    names: T.sequence[str] = field(default_factory=list)


@dataclass
class GetParameters_Response(IdlStruct, typename="rcl_interfaces::srv::dds_::GetParameters_Response_"):
    values: T.sequence[ParameterValue] = field(default_factory=list)


# The standard types the graph publishes, from the same definitions as the Rust crate's
# (msgs/ros_deps/, built by msggen like gsg_msgs' own).
Clock, OccupancyGrid, MarkerArray = m.Clock, m.OccupancyGrid, m.MarkerArray


CDR1 = Policy.DataRepresentation(use_cdrv0_representation=True)
QOS = Qos(
    Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
    Policy.Durability.Volatile,
    Policy.History.KeepLast(10),
    CDR1,
)
DISCOVERY_QOS = Qos(
    Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
    Policy.Durability.TransientLocal,
    Policy.History.KeepLast(1),
    CDR1,
)
# The reader of `ros_discovery_info` keeps more than one sample: the topic has no key, so a
# keep-last-1 reader holds one sample for all participants together, and when several nodes'
# (transient-local) infos arrive between two takes all but the last are lost (a CI run missed
# /gsg/attacker_0 that way).
DISCOVERY_READER_QOS = Qos(
    Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
    Policy.Durability.TransientLocal,
    Policy.History.KeepLast(100),
    CDR1,
)

DRONES, RANGERS, ATTACKERS = 3, 2, 1  # ss-10
TELEOP = "ranger_1"


def main():
    episodes = int(sys.argv[1]) if len(sys.argv) > 1 else 2
    seconds = float(sys.argv[2]) if len(sys.argv) > 2 else 120.0
    dp = DomainParticipant(int(os.environ.get("ROS_DOMAIN_ID", "0")))

    def topic(name, cls):
        return Topic(dp, name, cls, qos=QOS)

    disc = DataReader(
        dp, Topic(dp, "ros_discovery_info", ParticipantEntitiesInfo, qos=DISCOVERY_QOS), qos=DISCOVERY_READER_QOS
    )
    agents = [f"drone_{i}" for i in range(DRONES)] + [f"ranger_{i}" for i in range(RANGERS)]
    agents += [f"attacker_{i}" for i in range(ATTACKERS)]
    team_topic = topic("rt/gsg/team/state", m.TeamState)
    readers = {
        "world/state": DataReader(dp, topic("rt/gsg/world/state", m.WorldState), qos=QOS),
        "team/state": DataReader(dp, team_topic, qos=QOS),
        "episode/summary": DataReader(dp, topic("rt/gsg/episode/summary", m.EpisodeSummary), qos=QOS),
        "drones/signal": DataReader(dp, topic("rt/gsg/drones/signal", m.Signal), qos=QOS),
        "drones/notify": DataReader(dp, topic("rt/gsg/drones/notify", m.Notify), qos=QOS),
        "/clock": DataReader(dp, topic("rt/clock", Clock), qos=QOS),
        "markers": DataReader(dp, topic("rt/gsg/markers", MarkerArray), qos=QOS),
        "map": DataReader(dp, Topic(dp, "rt/gsg/map", OccupancyGrid, qos=DISCOVERY_QOS), qos=DISCOVERY_QOS),
        "deployment": DataReader(dp, Topic(dp, "rt/gsg/deployment", m.Deployment, qos=DISCOVERY_QOS), qos=DISCOVERY_QOS),
    }
    action_topics = {}
    for a in agents:
        readers[f"{a}/sensor"] = DataReader(dp, topic(f"rt/gsg/{a}/sensor", m.AgentSensor), qos=QOS)
        action_topics[a] = topic(f"rt/gsg/{a}/action", m.Action)
        readers[f"{a}/action"] = DataReader(dp, action_topics[a], qos=QOS)
    teleop_action = DataWriter(dp, action_topics[TELEOP], qos=QOS)
    teleop_team = DataWriter(dp, team_topic, qos=QOS)
    rq = DataWriter(dp, topic("rq/gsg/allocator/get_deploymentRequest", m.GetDeployment_Request), qos=QOS)
    rr = DataReader(dp, topic("rr/gsg/allocator/get_deploymentReply", m.GetDeployment_Response), qos=QOS)

    # `ros2 param list /gsg/world` and `ros2 param get /gsg/world seed|scenario|step_timeout_ms`.
    lp_rq = DataWriter(dp, topic("rq/gsg/world/list_parametersRequest", ListParameters_Request), qos=QOS)
    lp_rr = DataReader(dp, topic("rr/gsg/world/list_parametersReply", ListParameters_Response), qos=QOS)
    gp_rq = DataWriter(dp, topic("rq/gsg/world/get_parametersRequest", GetParameters_Request), qos=QOS)
    gp_rr = DataReader(dp, topic("rr/gsg/world/get_parametersReply", GetParameters_Response), qos=QOS)
    param_names = ["seed", "scenario", "step_timeout_ms"]
    listed = None
    got_params = None
    last_param_request = 0.0

    counts = {k: 0 for k in readers}
    last_clock = None
    map_ok = False
    deployments = {}
    sensor_allocations = {}
    markers_ok = False
    nodes = set()
    summaries = []
    teleop_sent = 0
    answered = None
    last_request = 0.0
    acted = set()
    held = []
    held_at = None

    end = time.monotonic() + seconds
    while time.monotonic() < end and len(summaries) < episodes:
        for info in disc.take(N=100):
            for n in info.node_entities_info_seq:
                name = f"{n.node_namespace.rstrip('/')}/{n.node_name}"
                if name not in nodes:
                    print(f"PEER node {name} (participant {bytes(info.gid.data).hex()})", flush=True)
                nodes.add(name)
        for key, r in readers.items():
            for msg in r.take(N=100):
                counts[key] += 1
                if key == "deployment":
                    deployments[msg.episode] = msg
                # Only attackers get the defenders' cells (sensors sent again carry the same).
                if key.endswith("/sensor") and msg.episode_start and msg.defender_allocation:
                    sensor_allocations[msg.episode] = [(c.row, c.col) for c in msg.defender_allocation]
                if key == "map" and counts[key] == 1:
                    print(f"PEER map {msg.info.width}x{msg.info.height}, max {max(msg.data)}", flush=True)
                    map_ok = msg.info.width == 10 and len(msg.data) == 100 and max(msg.data) == 100
                if key == "markers":
                    kinds = sorted((mk.type, round(mk.color.r, 1), round(mk.color.g, 1)) for mk in msg.markers)
                    markers_ok = markers_ok or (len(msg.markers) == DRONES + RANGERS + ATTACKERS and (3, 0.1, 0.8) in kinds)
                if key == "/clock":
                    last_clock = msg.clock
                if key == "episode/summary":
                    summaries.append(msg)
                    print(f"PEER summary {msg}", flush=True)
                if key == f"{TELEOP}/sensor" and not msg.done and (msg.episode, msg.t) not in acted:
                    acted.add((msg.episode, msg.t))
                    teleop_team.write(
                        m.TeamState(
                            header=msg.header,
                            episode=msg.episode,
                            t=msg.t,
                            agent_id=TELEOP,
                            position=msg.position,
                            detected=False,
                            last_comm=m.TeamState.COMM_NONE,
                        )
                    )
                    held.append(msg)
                    held_at = held_at or time.monotonic()
        # The tele-operated ranger tells its team at once but holds its actions (within the world's
        # 5 s step timeout) until the world's parameters are answered, so the world is still up.
        params_done = listed is not None and got_params is not None
        if held and (params_done or time.monotonic() - held_at > 4.0):
            for msg in held:
                teleop_action.write(
                    m.Action(header=msg.header, episode=msg.episode, t=msg.t, agent_id=TELEOP, action=msg.t % 5)
                )
                teleop_sent += 1
            held.clear()
            held_at = None
        if answered is None and time.monotonic() - last_request > 1.0:
            last_request = time.monotonic()
            rq.write(m.GetDeployment_Request(side=m.GetDeployment_Request.SIDE_DEFENDER, episode=0, seed=1))
        for resp in rr.take(N=10):
            if answered is None:
                answered = resp
                print(f"PEER service reply {resp}", flush=True)
        if (listed is None or got_params is None) and time.monotonic() - last_param_request > 0.25:
            last_param_request = time.monotonic()
            lp_rq.write(ListParameters_Request())
            gp_rq.write(GetParameters_Request(names=param_names))
        for resp in lp_rr.take(N=10):
            if listed is None:
                listed = list(resp.result.names)
                print(f"PEER param list /gsg/world: {listed}", flush=True)
        for resp in gp_rr.take(N=10):
            if got_params is None:
                got_params = list(resp.values)
                print(f"PEER param get /gsg/world {param_names}: {got_params}", flush=True)
        time.sleep(0.002)

    want_nodes = {"/gsg/world", "/gsg/allocator"} | {f"/gsg/{a}" for a in agents if a != TELEOP}
    ok = True

    def check(cond, what):
        nonlocal ok
        print(f"PEER {'ok' if cond else 'FAILED'}: {what}", flush=True)
        ok &= bool(cond)

    check(want_nodes <= nodes, f"nodes from ros_discovery_info: {sorted(nodes)} (missing {sorted(want_nodes - nodes)})")
    silent = sorted(k for k, v in counts.items() if v == 0)
    check(not silent, f"decoded every /gsg topic ({sum(counts.values())} messages; silent: {silent})")
    print(f"PEER last /clock: {last_clock}", flush=True)
    check(map_ok, "map: the 10x10 density map, max-normalised to 100")
    check(markers_ok, "markers: one per agent (rangers green cylinders, drones cubes, attackers spheres)")
    check(len(summaries) == episodes, f"{len(summaries)}/{episodes} episode summaries")
    want_ids = [f"drone_{i}" for i in range(DRONES)] + [f"ranger_{i}" for i in range(RANGERS)]
    want_ids += [f"attacker_{i}" for i in range(ATTACKERS)]
    check(
        all(
            s.episode in deployments
            and list(deployments[s.episode].agent_ids) == want_ids
            and [(c.row, c.col) for c in deployments[s.episode].cells[: DRONES + RANGERS]]
            == sensor_allocations.get(s.episode)
            for s in summaries
        ),
        f"deployment (transient local): every episode's, the defenders' cells as in the sensors "
        f"({sorted(deployments)}, source {deployments[0].source if 0 in deployments else None!r}; "
        f"deployed {[[(c.row, c.col) for c in d.cells[: DRONES + RANGERS]] for _, d in sorted(deployments.items())]}, "
        f"sensors {[v for _, v in sorted(sensor_allocations.items())]})",
    )
    check(teleop_sent > 0, f"tele-operated {TELEOP}: {teleop_sent} actions sent")
    check(
        all(s.missing_actions == 0 and s.rejected_messages == 0 for s in summaries),
        "the world accepted every tele-operated action (no missing, no rejected)",
    )
    check(
        answered is not None and answered.ok and len(answered.cells) == DRONES + RANGERS,
        f"allocator service answered: {answered}",
    )
    want_params = {"scenario", "grid", "beta", "kappa", "seed", "episodes", "step_timeout_ms", "startup_timeout_s"}
    check(listed is not None and want_params <= set(listed), f"ros2 param list /gsg/world: {listed}")
    # ParameterType: 2 integer, 4 string.
    check(
        got_params is not None
        and len(got_params) == 3
        and (got_params[0].type, got_params[0].integer_value) == (2, 1)
        and (got_params[1].type, got_params[1].string_value) == (4, "ss-10")
        and (got_params[2].type, got_params[2].integer_value) == (2, 5000),
        "ros2 param get /gsg/world: seed 1, scenario ss-10, step_timeout_ms 5000 (as launched)",
    )
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
