"""A Cyclone DDS 0.10.2 participant (Debian's build, its security plugins) on one enclave of a
gsg keystore; the enclave is chosen by CYCLONEDDS_URI (tests/peers/cyclone_security.sh).
  listen SECONDS   count the /gsg/world/state samples it takes; prints `heard N`
  inject SECONDS   publish an action no role has (200) on /gsg/drone_0/action under drone_0's
                   name every 50 ms; prints `sent N`
"""
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
import cyclonedds.idl.types as T  # noqa: E402

if not hasattr(T, "byte"):
    T.byte = T.uint8
from pong import QOS, m  # noqa: E402  (the wire smoke's QoS and message classes)


def main(mode, seconds):
    dp = DomainParticipant(0)
    end = time.time() + seconds
    if mode == "listen":
        r = DataReader(dp, Topic(dp, "rt/gsg/world/state", m.WorldState, qos=QOS), qos=QOS)
        n = 0
        while time.time() < end:
            n += len(r.take(N=100))
            time.sleep(0.02)
        print("heard", n, flush=True)
    elif mode == "inject":
        w = DataWriter(dp, Topic(dp, "rt/gsg/drone_0/action", m.Action, qos=QOS), qos=QOS)
        n = 0
        while time.time() < end:
            stamp = m.Time(sec=0, nanosec=0)
            w.write(m.Action(header=m.Header(stamp=stamp, frame_id="park"), episode=0, t=n, agent_id="drone_0", action=200))
            n += 1
            time.sleep(0.05)
        print("sent", n, flush=True)
    else:
        sys.exit(f"unknown mode {mode!r} (listen | inject)")


if __name__ == "__main__":
    main(sys.argv[1], float(sys.argv[2]))
