"""Unit tests of msggen.py: every .msg/.srv of gsg_msgs yields a cyclonedds class with the designed
fields in order, and every class round-trips through serialize()/deserialize() (XCDR1 and XCDR2).

Run: `$(tests/peers/setup.sh) -m unittest discover -s tests/peers -p 'test_*.py'`
"""

import dataclasses
import sys
import unittest
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import msggen  # noqa: E402

HEADER = ("header", "std_msgs/Header", False)

# The design (issue "message layer"): name, type, is_array, in file order.
EXPECTED = {
    "gsg_msgs/msg/Cell": [("row", "uint16", False), ("col", "uint16", False)],
    "gsg_msgs/msg/AgentSensor": [
        HEADER,
        ("seed", "uint64", False),
        ("episode", "uint64", False),
        ("t", "uint32", False),
        ("agent_id", "string", False),
        ("position", "gsg_msgs/Cell", False),
        ("detected", "bool", False),
        ("status", "uint8", False),
        ("defender_allocation", "gsg_msgs/Cell", True),
        ("episode_start", "bool", False),
        ("done", "bool", False),
    ],
    "gsg_msgs/msg/TeamState": [
        HEADER,
        ("episode", "uint64", False),
        ("t", "uint32", False),
        ("agent_id", "string", False),
        ("position", "gsg_msgs/Cell", False),
        ("detected", "bool", False),
        ("last_comm", "uint8", False),
    ],
    "gsg_msgs/msg/Action": [
        HEADER,
        ("episode", "uint64", False),
        ("t", "uint32", False),
        ("agent_id", "string", False),
        ("action", "uint8", False),
    ],
    "gsg_msgs/msg/Signal": [
        HEADER,
        ("episode", "uint64", False),
        ("t", "uint32", False),
        ("drone_id", "string", False),
        ("cell", "gsg_msgs/Cell", False),
    ],
    "gsg_msgs/msg/Notify": [
        HEADER,
        ("episode", "uint64", False),
        ("t", "uint32", False),
        ("drone_id", "string", False),
        ("cell", "gsg_msgs/Cell", False),
    ],
    "gsg_msgs/msg/WorldState": [
        HEADER,
        ("episode", "uint64", False),
        ("t", "uint32", False),
        ("drones", "gsg_msgs/Cell", True),
        ("rangers", "gsg_msgs/Cell", True),
        ("attackers", "gsg_msgs/Cell", True),
        ("attacker_status", "uint8", True),
        ("drone_detected", "bool", True),
        ("drone_comm", "uint8", True),
        ("signal_seen", "bool", True),
        ("team_reward", "float64", False),
        ("defender_utility", "float64", False),
        ("captures", "uint32", False),
        ("fled", "uint32", False),
        ("done", "bool", False),
        ("missing_actions", "uint32", False),
        ("rejected_messages", "uint32", False),
    ],
    "gsg_msgs/msg/EpisodeSummary": [
        HEADER,
        ("episode", "uint64", False),
        ("steps", "uint32", False),
        ("defender_utility", "float64", False),
        ("captures", "uint32", False),
        ("fled", "uint32", False),
        ("damage", "float64", False),
        ("missing_actions", "uint32", False),
        ("rejected_messages", "uint32", False),
    ],
    "gsg_msgs/msg/TeamStates": [
        HEADER,
        ("episode", "uint64", False),
        ("t", "uint32", False),
        ("states", "gsg_msgs/TeamState", True),
    ],
    "gsg_msgs/msg/Deployment": [
        HEADER,
        ("episode", "uint64", False),
        ("seed", "uint64", False),
        ("source", "string", False),
        ("agent_ids", "string", True),
        ("cells", "gsg_msgs/Cell", True),
    ],
    "gsg_msgs/srv/GetDeployment_Request": [("side", "uint8", False), ("episode", "uint64", False), ("seed", "uint64", False)],
    "gsg_msgs/srv/GetDeployment_Response": [
        ("ok", "bool", False),
        ("message", "string", False),
        ("agent_ids", "string", True),
        ("cells", "gsg_msgs/Cell", True),
    ],
    "std_msgs/msg/Header": [("stamp", "builtin_interfaces/Time", False), ("frame_id", "string", False)],
    "builtin_interfaces/msg/Time": [("sec", "int32", False), ("nanosec", "uint32", False)],
}

CONSTANTS = {
    "AgentSensor": {"STATUS_ACTIVE": 0, "STATUS_FLEEING": 1, "STATUS_CAPTURED": 2, "STATUS_FLED": 3},
    "TeamState": {"COMM_SIGNAL": 0, "COMM_NOTIFY": 1, "COMM_NONE": 2},
    "GetDeployment_Request": {"SIDE_DEFENDER": 0, "SIDE_ATTACKER": 1},
}

# The XCDR1 little-endian payload of Action{header{stamp{1, 2}, "ab"}, episode 3, t 4, "d", action 5}.
# msgs/src/lib.rs's test checks that RustDDS's serializer produces exactly these bytes too.
ACTION_GOLDEN = bytes.fromhex(
    "00010000" "01000000" "02000000" "03000000" "61620000" "0300000000000000" "04000000" "02000000" "6400" "05"
)


def sample_value(m, ty, is_array, k):
    """A non-default value of a field type (k varies it)."""

    def one(i):
        if ty == "bool":
            return i % 2 == 0
        if ty == "string":
            return f"s{i}_é"  # non-ASCII: UTF-8 on the wire
        if ty.startswith("float"):
            return 0.25 * (i + 1)
        if ty.startswith("int"):
            return -(i + 1)
        if ty.startswith("uint") or ty in ("byte", "char"):
            return (i + 1) % 256
        cls = getattr(m, ty.split("/")[1])
        return fill(m, cls, i + 1)

    return [one(k + j) for j in range(3)] if is_array else one(k)


def fill(m, cls, k=0):
    d = m.defs[cls.ROS_TYPE_NAME]
    return cls(**{f.name: sample_value(m, f.type, f.is_array, k + i) for i, f in enumerate(d.fields)})


class MsgGenTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.m = msggen.load()

    def test_every_file_has_a_class(self):
        files = {f"gsg_msgs/msg/{p.stem}" for p in (msggen.MSGS / "msg").glob("*.msg")}
        for p in (msggen.MSGS / "srv").glob("*.srv"):
            files |= {f"gsg_msgs/srv/{p.stem}_Request", f"gsg_msgs/srv/{p.stem}_Response"}
        deps = {f"{p.parent.parent.name}/msg/{p.stem}" for p in (msggen.MSGS / "ros_deps").glob("*/msg/*.msg")}
        self.assertEqual(files | deps, set(self.m.by_ros_name))
        # gsg_msgs and the two standard types it contains, field by field below.
        own = {n for n in self.m.by_ros_name if n.startswith("gsg_msgs/")}
        self.assertEqual(set(EXPECTED), own | {"std_msgs/msg/Header", "builtin_interfaces/msg/Time"})

    def test_the_standard_types_the_graph_publishes(self):
        fields = lambda n: [f.name for f in self.m.defs[n].fields]  # noqa: E731
        self.assertEqual(fields("nav_msgs/msg/OccupancyGrid"), ["header", "info", "data"])
        self.assertEqual(fields("rosgraph_msgs/msg/Clock"), ["clock"])
        self.assertEqual(fields("visualization_msgs/msg/MarkerArray"), ["markers"])
        self.assertEqual(fields("geometry_msgs/msg/Quaternion"), ["x", "y", "z", "w"])
        self.assertEqual(self.m.Marker.DDS_TYPE_NAME, "visualization_msgs::msg::dds_::Marker_")
        grid = self.m.OccupancyGrid(data=[1, -1, 100])
        grid.info.width = 10
        self.assertEqual(self.m.OccupancyGrid.deserialize(grid.serialize(use_version_2=False)), grid)

    def test_fields_in_order(self):
        for ros_name, expected in EXPECTED.items():
            with self.subTest(ros_name):
                d = self.m.defs[ros_name]
                self.assertEqual([(f.name, f.type, f.is_array) for f in d.fields], expected)
                cls = self.m.by_ros_name[ros_name]
                self.assertEqual([f.name for f in dataclasses.fields(cls)], [e[0] for e in expected])
                self.assertEqual(list(cls.__annotations__), [e[0] for e in expected])

    def test_type_names(self):
        for ros_name, cls in self.m.by_ros_name.items():
            pkg, kind, name = ros_name.split("/")
            with self.subTest(ros_name):
                self.assertEqual(cls.__idl_typename__, f"{pkg}::{kind}::dds_::{name}_")

    def test_constants(self):
        for name, consts in CONSTANTS.items():
            cls = getattr(self.m, name)
            for k, v in consts.items():
                self.assertEqual(getattr(cls, k), v, f"{name}.{k}")
        self.assertEqual(self.m.defs["gsg_msgs/msg/AgentSensor"].constants["STATUS_FLED"], ("uint8", 3))

    def test_defaults(self):
        s = self.m.AgentSensor()
        self.assertEqual((s.seed, s.agent_id, s.detected, s.defender_allocation), (0, "", False, []))
        self.assertEqual(s.header.stamp.sec, 0)
        self.assertEqual(self.m.WorldState().team_reward, 0.0)

    def test_round_trip(self):
        for ros_name, cls in self.m.by_ros_name.items():
            for v2 in (False, True):
                with self.subTest(ros_name, xcdr2=v2):
                    value = fill(self.m, cls)
                    self.assertNotEqual(value, cls())
                    data = value.serialize(use_version_2=v2)
                    self.assertEqual(data[:2], b"\x00\x07" if v2 else b"\x00\x01")
                    self.assertEqual(cls.deserialize(data), value)
                    self.assertEqual(cls.deserialize(cls().serialize(use_version_2=v2)), cls())

    def test_action_golden_bytes(self):
        m = self.m
        a = m.Action(header=m.Header(stamp=m.Time(sec=1, nanosec=2), frame_id="ab"), episode=3, t=4, agent_id="d", action=5)
        self.assertEqual(a.serialize(use_version_2=False), ACTION_GOLDEN)
        self.assertEqual(m.Action.deserialize(ACTION_GOLDEN), a)

    def test_parser_rejects_outside_subset(self):
        for text in ["int32[3] a", "string<=5 a", "int32 a 5", "uint8 Bad", "uint8"]:
            with self.subTest(text):
                with self.assertRaises(msggen.MsgError):
                    msggen.parse_msg("p", "T", text)
        with self.assertRaises(msggen.MsgError):
            msggen.parse_srv("p", "S", "uint8 a\n")


if __name__ == "__main__":
    unittest.main()
