"""Self-test of bag_check.py against a reference bag that rosbags' own rosbag2 writer makes:
it must pass, and copies with a wrong type hash, a wrong count or a truncated .mcap must fail.

Run from the repo root: `$(tests/peers/setup.sh) tests/peers/test_bag_check.py`
(or with the other peer tests: `-m unittest discover -s tests/peers -p 'test_*.py'`).
"""

import json
import shutil
import subprocess
import sys
import tempfile
import unittest
from io import BytesIO
from pathlib import Path

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import McapWriter, write_channel, write_string
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from ruamel.yaml import YAML

HERE = Path(__file__).resolve().parent
BAG_CHECK = HERE / "bag_check.py"
MSGS = HERE.parent.parent / "msgs"

STRING_TOPIC = "/gsg/test/chatter"
WORLD_TOPIC = "/gsg/world/state"
N_STRING, N_WORLD = 3, 4


class JazzyMcapWriter(McapWriter):
    """rosbags 0.11.9 puts only `offered_qos_profiles` into an mcap channel's metadata; rosbag2
    (Jazzy) also writes `topic_type_hash`, which bag_check demands. So rewrite the channel record
    just written with both keys; everything else stays as rosbags writes it."""

    def add_connection(self, connection, offered_qos_profiles):
        start = self.chunk.bio.tell()
        super().add_connection(connection, offered_qos_profiles)
        meta = BytesIO()
        for key, value in (("offered_qos_profiles", offered_qos_profiles),
                           ("topic_type_hash", connection.digest)):
            write_string(meta, key)
            write_string(meta, value)
        self.channels[-1] = self.channels[-1]._replace(metadata=meta.getvalue())
        self.chunk.bio.seek(start)
        self.chunk.bio.truncate()
        write_channel(self.chunk.bio, self.channels[-1], self.schemas)


class JazzyWriter(Writer):
    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: JazzyMcapWriter}


def typestore():
    """Types of the repo's .msg files, registered here independently of bag_check's loader."""
    typs = {}
    for p in (MSGS / "ros_deps").glob("*/msg/*.msg"):
        typs.update(get_types_from_msg(p.read_text(), f"{p.parent.parent.name}/msg/{p.stem}"))
    for p in (MSGS / "msg").glob("*.msg"):
        typs.update(get_types_from_msg(p.read_text(), f"gsg_msgs/msg/{p.stem}"))
    store = get_typestore(Stores.EMPTY)
    store.register(typs)
    return store


def write_reference_bag(path: Path) -> None:
    ts = typestore()
    T = ts.types
    qos = Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE,
              QosTime(0, 0), QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False)
    writer = JazzyWriter(path, version=9, storage_plugin=StoragePlugin.MCAP)
    # STORAGE mode = zstd-compressed mcap chunks, metadata.yaml compression fields left empty,
    # as rosbag2's mcap storage does with a compression preset.
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with writer:
        s = writer.add_connection(STRING_TOPIC, "std_msgs/msg/String", typestore=ts,
                                  offered_qos_profiles=[qos])
        w = writer.add_connection(WORLD_TOPIC, "gsg_msgs/msg/WorldState", typestore=ts,
                                  offered_qos_profiles=[qos])
        t0 = 1_700_000_000_000_000_000
        for i in range(max(N_STRING, N_WORLD)):
            stamp = T["builtin_interfaces/msg/Time"](sec=i, nanosec=500)
            if i < N_STRING:
                msg = T["std_msgs/msg/String"](data=f"hello {i}")
                writer.write(s, t0 + 2 * i, ts.serialize_cdr(msg, "std_msgs/msg/String"))
            if i < N_WORLD:
                cell = T["gsg_msgs/msg/Cell"]
                msg = T["gsg_msgs/msg/WorldState"](
                    header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="park"),
                    episode=7, t=i, drones=[cell(row=1, col=i)], rangers=[], attackers=[cell(row=2, col=3)],
                    attacker_status=np.array([i], dtype=np.uint8), drone_detected=np.array([True]),
                    drone_comm=np.array([2], dtype=np.uint8), signal_seen=np.array([False]),
                    team_reward=0.25 * i, defender_utility=-1.5, captures=0, fled=0, done=i == N_WORLD - 1,
                    missing_actions=0, rejected_messages=0)
                writer.write(w, t0 + 2 * i + 1, ts.serialize_cdr(msg, "gsg_msgs/msg/WorldState"))


def run_check(bag: Path, *extra: str):
    proc = subprocess.run([sys.executable, str(BAG_CHECK), str(bag), "--msgs", str(MSGS), *extra],
                          capture_output=True, text=True, timeout=60)
    return proc


class BagCheckTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = Path(tempfile.mkdtemp(prefix="bag_check_test_"))
        cls.bag = cls.tmp / "ref"
        write_reference_bag(cls.bag)

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def corrupt_copy(self, name: str) -> Path:
        dst = self.tmp / name
        shutil.copytree(self.bag, dst)
        return dst

    def edit_metadata(self, bag: Path, edit) -> None:
        yaml = YAML(typ="safe")
        path = bag / "metadata.yaml"
        doc = yaml.load(path.read_text())
        edit(doc["rosbag2_bagfile_information"])
        with path.open("w") as f:
            yaml.dump(doc, f)

    def assert_fails_naming(self, bag: Path, topic: str):
        proc = run_check(bag, "--json")
        self.assertEqual(proc.returncode, 1, proc.stdout + proc.stderr)
        rep = json.loads(proc.stdout)
        self.assertFalse(rep["ok"])
        self.assertTrue(any(topic in e for e in rep["errors"]), rep["errors"])
        return rep

    def test_reference_bag_passes(self):
        dump = self.tmp / "dump.jsonl"
        proc = run_check(self.bag, "--json", "--dump", str(dump))
        self.assertEqual(proc.returncode, 0, proc.stdout + proc.stderr)
        rep = json.loads(proc.stdout)
        self.assertTrue(rep["ok"], rep["errors"])
        self.assertEqual(rep["messages"], N_STRING + N_WORLD)
        self.assertEqual(rep["topics"][STRING_TOPIC]["count"], N_STRING)
        self.assertEqual(rep["topics"][WORLD_TOPIC]["type"], "gsg_msgs/msg/WorldState")
        # The hash ROS 2 Jazzy gives std_msgs/msg/String (also in msgs/src/rihs01.rs).
        self.assertEqual(rep["topics"][STRING_TOPIC]["hash"],
                         "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18")

        lines = [json.loads(x) for x in dump.read_text().splitlines()]
        self.assertEqual(len(lines), N_STRING + N_WORLD)
        self.assertEqual([x["log_time"] for x in lines], sorted(x["log_time"] for x in lines))
        self.assertEqual(lines[0], {"topic": STRING_TOPIC, "type": "std_msgs/msg/String",
                                    "log_time": lines[0]["log_time"], "msg": {"data": "hello 0"}})
        ws = lines[3]["msg"]  # the second WorldState
        self.assertEqual(lines[3]["topic"], WORLD_TOPIC)
        self.assertEqual(ws["header"], {"stamp": {"sec": 1, "nanosec": 500}, "frame_id": "park"})
        self.assertEqual(ws["drones"], [{"row": 1, "col": 1}])
        self.assertEqual(ws["attacker_status"], [1])  # uint8[] as a list of ints
        self.assertEqual(ws["drone_detected"], [True])
        self.assertEqual(ws["team_reward"], 0.25)

        human = run_check(self.bag)
        self.assertEqual(human.returncode, 0, human.stdout + human.stderr)
        self.assertRegex(human.stdout, rf"{WORLD_TOPIC} +gsg_msgs/msg/WorldState +{N_WORLD} msgs +hash OK")

    def test_wrong_hash_fails(self):
        bag = self.corrupt_copy("wrong_hash")

        def edit(info):
            tm = info["topics_with_message_count"][1]["topic_metadata"]
            assert tm["name"] == WORLD_TOPIC
            tm["type_description_hash"] = "RIHS01_" + "0" * 64

        self.edit_metadata(bag, edit)
        rep = self.assert_fails_naming(bag, WORLD_TOPIC)
        self.assertFalse(rep["topics"][WORLD_TOPIC]["hash_ok"])
        self.assertTrue(rep["topics"][STRING_TOPIC]["hash_ok"])

    def test_count_off_by_one_fails(self):
        bag = self.corrupt_copy("wrong_count")

        def edit(info):
            entry = info["topics_with_message_count"][0]
            assert entry["topic_metadata"]["name"] == STRING_TOPIC
            entry["message_count"] += 1

        self.edit_metadata(bag, edit)
        self.assert_fails_naming(bag, STRING_TOPIC)

    def test_truncated_mcap_fails(self):
        bag = self.corrupt_copy("truncated")
        (mcap,) = bag.glob("*.mcap")
        data = mcap.read_bytes()
        mcap.write_bytes(data[: len(data) * 2 // 3])
        self.assert_fails_naming(bag, WORLD_TOPIC)

    def test_usage_errors(self):
        proc = run_check(self.tmp / "no_such_bag")
        self.assertEqual(proc.returncode, 2)
        self.assertIn("is not a folder", proc.stderr)
        proc = subprocess.run([sys.executable, str(BAG_CHECK), str(self.bag)], capture_output=True, text=True)
        self.assertEqual(proc.returncode, 2)  # --msgs missing


if __name__ == "__main__":
    unittest.main(verbosity=2)
