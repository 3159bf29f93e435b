"""Cyclone DDS 0.10.2 (Debian, security plugins) with a gsg enclave: counts world/state samples."""
import os, sys, time
sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[2] / "tests" / "peers"))
from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration
import cyclonedds.idl.types as T
if not hasattr(T, "byte"):
    T.byte = T.uint8
import msggen
m = msggen.load()
QOS = Qos(Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)), Policy.Durability.Volatile, Policy.History.KeepLast(10))
dp = DomainParticipant(0)
r = DataReader(dp, Topic(dp, "rt/gsg/world/state", m.WorldState, qos=QOS), qos=QOS)
n, end = 0, time.time() + float(sys.argv[1])
while time.time() < end:
    n += len(r.take(N=100))
    time.sleep(0.02)
print("cyclone heard world/state samples:", n, "publications matched:", len(r.get_matched_publications()) if hasattr(r, "get_matched_publications") else "?")
