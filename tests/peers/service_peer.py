"""service_peer: calls /gsg/allocator/get_deployment the way `rmw_cyclonedds_cpp` does (tests/peers/graph_interop.sh).

Run beside `gsg launch --host-network --service-mapping cyclone --scenario ss-10 ...` in one private
network namespace. Cyclone DDS's ROS 2 service mapping puts a request-id header
`{uint64 guid; int64 seq}` in front of the request fields on `rq/gsg/allocator/get_deploymentRequest`
and expects it back in front of the reply on `rr/gsg/allocator/get_deploymentReply`; a client keeps
only replies carrying its own guid. With the classes msggen.py builds from msgs/srv/GetDeployment.srv
(plus that header) it asks for the defender side, the attacker side and a bad side, and checks that
each reply echoes its header and answers it (ss-10: 5 defender cells, 1 attacker cell, side 7
refused). Replies to the world's own requests (another guid) share the topic and must be ignored.
Exits 0 when all three are answered; 1 otherwise. Every line it prints starts `SERVICE`.

Usage: python service_peer.py [SECONDS] (default 60). Domain: ROS_DOMAIN_ID (default 0).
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
Request = msggen.with_cyclone_header(m.GetDeployment_Request)
Reply = msggen.with_cyclone_header(m.GetDeployment_Response)

QOS = Qos(
    Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
    Policy.Durability.Volatile,
    Policy.History.KeepLast(10),
    Policy.DataRepresentation(use_cdrv0_representation=True),
)
GUID = 0x1122334455667788  # this client's id in the header (Cyclone uses 8 bytes of its GUID)


def main():
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 60.0
    dp = DomainParticipant(int(os.environ.get("ROS_DOMAIN_ID", "0")))
    rq = DataWriter(dp, Topic(dp, "rq/gsg/allocator/get_deploymentRequest", Request, qos=QOS), qos=QOS)
    rr = DataReader(dp, Topic(dp, "rr/gsg/allocator/get_deploymentReply", Reply, qos=QOS), qos=QOS)
    asks = {
        1: (Request.SIDE_DEFENDER, lambda r: r.ok and len(r.cells) == 5 and r.agent_ids[0] == "drone_0"),
        2: (Request.SIDE_ATTACKER, lambda r: r.ok and list(r.agent_ids) == ["attacker_0"] and len(r.cells) == 1),
        3: (7, lambda r: not r.ok and "unknown side 7" in r.message and not r.cells),
    }
    answers = {}
    others = 0
    last = 0.0
    end = time.monotonic() + seconds
    while time.monotonic() < end and len(answers) < len(asks):
        if time.monotonic() - last > 0.25:
            # Re-asked until answered: the server may not have matched this writer yet.
            last = time.monotonic()
            for seq, (side, _) in asks.items():
                if seq not in answers:
                    rq.write(Request(request_guid=GUID, request_seq=seq, side=side, episode=3, seed=1))
        for r in rr.take(N=20):
            if r.request_guid != GUID:
                others += 1
                continue
            if r.request_seq in asks and r.request_seq not in answers:
                answers[r.request_seq] = r
                print(f"SERVICE reply seq {r.request_seq}: ok={r.ok} ids={list(r.agent_ids)} message={r.message!r}", flush=True)
        time.sleep(0.01)
    ok = True
    for seq, (side, good) in asks.items():
        r = answers.get(seq)
        passed = r is not None and good(r)
        ok &= passed
        print(f"SERVICE {'ok' if passed else 'FAILED'}: side {side} (seq {seq}) answered with the header echoed", flush=True)
    print(f"SERVICE replies for other clients (the world's) ignored: {others}", flush=True)
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
