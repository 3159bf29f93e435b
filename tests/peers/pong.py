"""pong: the Cyclone DDS (Python) half of the wire smoke test (tests/peers/wire_smoke.sh).

Speaks ROS 2 conventions by hand, with the types msggen.py builds from msgs/: subscribes
`rt/gsg/world/state` (gsg_msgs::msg::dds_::WorldState_) and `rt/gsg/drone_0/action`
(gsg_msgs::msg::dds_::Action_), prints every decoded message, and publishes a TeamState on
`rt/gsg/team/state` a few times per second. QoS as gsg_msgs::qos::reliable(): reliable, volatile,
keep last 10, XCDR1 data representation (what ROS 2 and ros2-client use).

Exits 0 when, by the end of the run, it decoded at least one WorldState and one Action with
exactly the content msgs/examples/ping.rs sends; 1 otherwise. Every line it prints starts `PONG`.

Usage: python pong.py [SECONDS] (default 10). Domain: ROS_DOMAIN_ID (default 0).
Run it only inside a private network namespace (see wire_smoke.sh).
"""

import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from cyclonedds.core import Policy, Qos  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

import msggen  # noqa: E402

m = msggen.load()

QOS = Qos(
    Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
    Policy.Durability.Volatile,
    Policy.History.KeepLast(10),
    Policy.DataRepresentation(use_cdrv0_representation=True),
)


def header(sec, nanosec):
    return m.Header(stamp=m.Time(sec=sec, nanosec=nanosec), frame_id="park")


def expected_world_state(seq):
    """What ping publishes (msgs/examples/ping.rs, `world_state`)."""
    c = lambda r, k: m.Cell(row=r, col=k)  # noqa: E731
    return m.WorldState(
        header=header(seq, 500_000_000),
        episode=42,
        t=seq,
        drones=[c(1, 2), c(3, 4), c(5, 6)],
        rangers=[c(7, 8), c(9, 10)],
        attackers=[c(11, 12)],
        attacker_status=[m.AgentSensor.STATUS_FLEEING],
        drone_detected=[True, False, True],
        drone_comm=[m.TeamState.COMM_SIGNAL, m.TeamState.COMM_NOTIFY, m.TeamState.COMM_NONE],
        signal_seen=[True],
        team_reward=-0.5,
        defender_utility=2.25,
        captures=1,
        fled=0,
        done=False,
        missing_actions=3,
        rejected_messages=4,
    )


def expected_action(seq):
    """What ping publishes (msgs/examples/ping.rs, `action`)."""
    return m.Action(header=header(seq, 500_000_000), episode=42, t=seq, agent_id="drone_0", action=13)


def team_state(t):
    """What ping checks (msgs/examples/ping.rs, `expected_team_state`)."""
    return m.TeamState(
        header=header(t, 250_000_000),
        episode=42,
        t=t,
        agent_id="drone_1",
        position=m.Cell(row=3, col=4),
        detected=True,
        last_comm=m.TeamState.COMM_NOTIFY,
    )


def main():
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    domain = int(os.environ.get("ROS_DOMAIN_ID", "0"))
    dp = DomainParticipant(domain)
    ws_topic = Topic(dp, "rt/gsg/world/state", m.WorldState, qos=QOS)
    action_topic = Topic(dp, "rt/gsg/drone_0/action", m.Action, qos=QOS)
    team_topic = Topic(dp, "rt/gsg/team/state", m.TeamState, qos=QOS)
    ws_reader = DataReader(dp, ws_topic, qos=QOS)
    action_reader = DataReader(dp, action_topic, qos=QOS)
    team_writer = DataWriter(dp, team_topic, qos=QOS)
    print(
        f"PONG subscribed rt/gsg/world/state ({m.WorldState.DDS_TYPE_NAME}), rt/gsg/drone_0/action "
        f"({m.Action.DDS_TYPE_NAME}); publishing rt/gsg/team/state ({m.TeamState.DDS_TYPE_NAME})",
        flush=True,
    )
    counts = {"WorldState": [0, 0], "Action": [0, 0]}  # [as expected, unexpected]
    expect = {"WorldState": expected_world_state, "Action": expected_action}
    start = time.monotonic()
    next_pub, k = start, 0
    while time.monotonic() - start < seconds:
        now = time.monotonic()
        if now >= next_pub:
            next_pub += 0.25
            team_writer.write(team_state(k))
            k += 1
        for name, reader in (("WorldState", ws_reader), ("Action", action_reader)):
            for sample in reader.take(N=20):
                if type(sample).__name__ != name:  # an InvalidSample (e.g. the writer went away)
                    continue
                ok = sample == expect[name](sample.t)
                counts[name][0 if ok else 1] += 1
                print(f"PONG received {name} ({'as expected' if ok else 'UNEXPECTED CONTENT'}): {sample}", flush=True)
        time.sleep(0.01)
    print(
        f"PONG summary: published {k} team states; decoded {counts['WorldState'][0]} expected world states "
        f"({counts['WorldState'][1]} bad) and {counts['Action'][0]} expected actions ({counts['Action'][1]} bad)",
        flush=True,
    )
    ok = all(good > 0 and bad == 0 for good, bad in counts.values())
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
