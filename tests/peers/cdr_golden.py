"""Golden CDR bytes of the standard ROS 2 types gsg publishes, written by rosidl itself.

Run with the ROS 2 Jazzy wheels' python (scripts/setup-ros-jazzy.sh: rclpy's serialize_message
over Fast DDS's type support). Each line of the output is {"type": ..., "hex": ...} for one fixed
message whose every field has a distinct, non-default value (strings, sequences, nested types,
floats, negative numbers, booleans); msgs/src/tests.rs builds the same messages in Rust and
compares gsg_msgs::to_cdr byte for byte with tests/golden/cdr.jsonl.

Usage: python cdr_golden.py OUT.jsonl          write the file
       python cdr_golden.py --check FILE.jsonl  (the test command) rosidl decodes every line of
           FILE to exactly the message above, and no message is missing. Bytes are not diffed:
           Fast CDR leaves alignment padding as it finds it in its buffer.
"""

import json
import sys

from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Pose, Quaternion, Vector3
from nav_msgs.msg import MapMetaData, OccupancyGrid
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import ColorRGBA, Header
from sensor_msgs.msg import CompressedImage
from visualization_msgs.msg import Marker, MarkerArray, MeshFile, UVCoordinate


def header(sec, frame):
    return Header(stamp=Time(sec=sec, nanosec=sec * 1000 + 7), frame_id=frame)


def pose(k):
    return Pose(
        position=Point(x=0.5 + k, y=-1.25 - k, z=2.0 * k),
        orientation=Quaternion(x=0.1 * k, y=0.2, z=-0.3, w=0.9),
    )


def marker(k):
    return Marker(
        header=header(10 + k, f"park{k}"),
        ns=f"gsg{k}",
        id=-3 + k,
        type=1 + k,
        action=k,
        pose=pose(k),
        scale=Vector3(x=0.6, y=0.7 + k, z=-0.8),
        color=ColorRGBA(r=0.1, g=0.3 + 0.1 * k, b=1.0, a=0.5),
        lifetime=Duration(sec=-2 - k, nanosec=99 + k),
        frame_locked=(k == 0),
        points=[Point(x=1.0 * i, y=-2.0 * i, z=0.25) for i in range(k + 1)],
        colors=[ColorRGBA(r=0.25 * i, g=0.5, b=0.75, a=1.0) for i in range(k + 2)],
        texture_resource=f"file://t{k}.png",
        texture=CompressedImage(header=header(20 + k, "cam"), format="png", data=bytes(range(k + 3))),
        uv_coordinates=[UVCoordinate(u=0.125 * i, v=-0.5) for i in range(k + 1)],
        text=f"drone_{k} \u00e9",
        mesh_resource="package://gsg/m.dae",
        mesh_file=MeshFile(filename=f"m{k}.stl", data=bytes([255, k, 1])),
        mesh_use_embedded_materials=(k == 1),
    )


MESSAGES = {
    "rosgraph_msgs/msg/Clock": Clock(clock=Time(sec=-7, nanosec=123456789)),
    "nav_msgs/msg/OccupancyGrid": OccupancyGrid(
        header=header(3, "park"),
        info=MapMetaData(map_load_time=Time(sec=4, nanosec=5), resolution=0.5, width=3, height=2, origin=pose(1)),
        data=[0, 100, -1, 42, 7, 99],
    ),
    "visualization_msgs/msg/MarkerArray": MarkerArray(markers=[marker(0), marker(1)]),
}


def main():
    if sys.argv[1] == "--check":
        lines = [json.loads(l) for l in open(sys.argv[2])]
        names = [l["type"] for l in lines]
        ok = names == list(MESSAGES)
        print(f"CDR golden: types {names} {'as expected' if ok else 'differ from ' + str(list(MESSAGES))}")
        for l in lines:
            want = MESSAGES.get(l["type"])
            got = None
            if want is not None:
                # Round-tripped itself, so that float32 fields hold their rounded values.
                want = deserialize_message(serialize_message(want), type(want))
                got = deserialize_message(bytes.fromhex(l["hex"]), type(want))
            same = got == want
            ok &= same
            print(f"CDR golden: {l['type']}: rosidl decodes it to the fixed message: {'ok' if same else 'FAILED'}")
        sys.exit(0 if ok else 1)
    with open(sys.argv[1], "w") as f:
        for name, msg in MESSAGES.items():
            f.write(json.dumps({"type": name, "hex": serialize_message(msg).hex()}) + "\n")


if __name__ == "__main__":
    main()
