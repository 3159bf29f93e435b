"""Cyclone DDS (Python) types for gsg_msgs, generated at run time from msgs/msg/*.msg and
msgs/srv/*.srv, the same files the Rust crate gsg-msgs is generated from.

This is an independent implementation (it shares no code with the Rust generator), so that a
peer built from it checks the Rust side on the wire.

    from msggen import load
    m = load()
    ws = m.WorldState(drones=[m.Cell(row=1, col=2)], team_reward=0.5)
    data = ws.serialize(use_version_2=False)      # XCDR1, as ROS 2 and ros2-client use
    m.WorldState.deserialize(data)

Each class is a cyclonedds.idl.IdlStruct dataclass named with its ROS 2 DDS type name
(`gsg_msgs::msg::dds_::WorldState_`); every field has a default (zero, empty string, empty list,
default nested message), and the constants of a .msg are class attributes
(`m.AgentSensor.STATUS_FLED == 3`). The standard types (std_msgs/Header, builtin_interfaces/Time,
nav_msgs/OccupancyGrid, visualization_msgs/MarkerArray, rosgraph_msgs/Clock and what they contain)
are built from msgs/ros_deps/ (ROS names `std_msgs::msg::dds_::Header_`, ...).
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

from cyclonedds.idl import IdlStruct
from cyclonedds.idl._main import IdlMeta
import cyclonedds.idl.types as T

REPO = Path(__file__).resolve().parents[2]
MSGS = REPO / "msgs"
PACKAGE = "gsg_msgs"

PRIMITIVES: Dict[str, Any] = {
    "bool": bool,
    "byte": T.byte,
    "char": T.uint8,  # ROS 2 `char` is an unsigned octet
    "int8": T.int8,
    "uint8": T.uint8,
    "int16": T.int16,
    "uint16": T.uint16,
    "int32": T.int32,
    "uint32": T.uint32,
    "int64": T.int64,
    "uint64": T.uint64,
    "float32": T.float32,
    "float64": T.float64,
}
PY_DEFAULTS = {"bool": False, "float32": 0.0, "float64": 0.0}

FIELD_RE = re.compile(r"^[a-z][a-z0-9_]*$")
CONST_RE = re.compile(r"^[A-Z][A-Z0-9_]*$")


class MsgError(ValueError):
    pass


@dataclasses.dataclass
class FieldDef:
    name: str
    type: str  # base type as written, resolved: "uint8", "string", "gsg_msgs/Cell"
    is_array: bool


@dataclasses.dataclass
class MsgDef:
    package: str
    name: str
    kind: str  # "msg" or "srv"
    fields: List[FieldDef]
    constants: Dict[str, Tuple[str, Any]]

    @property
    def ros_name(self) -> str:
        return f"{self.package}/{self.kind}/{self.name}"

    @property
    def dds_name(self) -> str:
        return f"{self.package}::{self.kind}::dds_::{self.name}_"


def _const_value(ty: str, text: str, where: str) -> Any:
    if ty == "bool":
        if text not in ("true", "false", "True", "False", "0", "1"):
            raise MsgError(f"{where}: bad bool constant {text!r}")
        return text in ("true", "True", "1")
    if ty.startswith("float"):
        return float(text)
    return int(text, 10)


def parse_msg(package: str, name: str, text: str, kind: str = "msg", where: str = "") -> MsgDef:
    """Parses the ROS 2 .msg subset gsg uses (see msgs/src/idl.rs for the same rules in Rust)."""
    fields: List[FieldDef] = []
    constants: Dict[str, Tuple[str, Any]] = {}
    for lineno, raw in enumerate(text.splitlines(), 1):
        body = raw.split("#", 1)[0].strip()
        if not body:
            continue
        at = f"{where}:{lineno}"
        parts = body.split(None, 1)
        if len(parts) != 2:
            raise MsgError(f"{at}: expected 'TYPE NAME': {body!r}")
        ty, rest = parts[0], parts[1].strip()
        if "=" in rest:
            cname, value = (s.strip() for s in rest.split("=", 1))
            if not CONST_RE.match(cname) or ty not in PRIMITIVES:
                raise MsgError(f"{at}: unsupported constant {body!r}")
            constants[cname] = (ty, _const_value(ty, value, at))
            continue
        if len(rest.split()) != 1 or not FIELD_RE.match(rest):
            raise MsgError(f"{at}: bad field {body!r}")
        is_array = ty.endswith("[]")
        base = ty[:-2] if is_array else ty
        if "[" in base or "<=" in base:
            raise MsgError(f"{at}: only unbounded arrays T[] and strings are supported: {ty!r}")
        if base not in PRIMITIVES and base != "string":
            if "/" in base:
                pkg, _, tname = base.partition("/")
                tname = tname[4:] if tname.startswith("msg/") else tname
            else:
                pkg, tname = package, base
            base = f"{pkg}/{tname}"
        fields.append(FieldDef(rest, base, is_array))
    return MsgDef(package, name, kind, fields, constants)


def parse_srv(package: str, name: str, text: str, where: str = "") -> Tuple[MsgDef, MsgDef]:
    lines = text.splitlines()
    seps = [i for i, l in enumerate(lines) if l.strip() == "---"]
    if len(seps) != 1:
        raise MsgError(f"{where}: a .srv needs exactly one '---' line")
    req = "\n".join(lines[: seps[0]])
    resp = "\n".join(lines[seps[0] + 1 :])
    return (
        parse_msg(package, f"{name}_Request", req, "srv", where),
        parse_msg(package, f"{name}_Response", resp, "srv", where),
    )


class Interfaces:
    """The generated classes: `by_ros_name["gsg_msgs/msg/Cell"]`, or by short name (`.Cell`,
    `.Header`, `.GetDeployment_Request`). `defs` holds the parsed definitions by ROS name."""

    def __init__(self) -> None:
        self.by_ros_name: Dict[str, type] = {}
        self.defs: Dict[str, MsgDef] = {}

    def __getattr__(self, short: str) -> type:
        for ros_name, cls in self.by_ros_name.items():
            if ros_name.rsplit("/", 1)[1] == short:
                return cls
        raise AttributeError(short)

    def gsg_messages(self) -> List[str]:
        return [n for n in self.by_ros_name if n.startswith(f"{PACKAGE}/msg/")]


def _build(defn: MsgDef, done: Dict[str, type], pending: Dict[str, MsgDef], stack: Tuple[str, ...]) -> type:
    key = f"{defn.package}/{defn.name}" if defn.kind == "msg" else defn.ros_name
    if key in done:
        return done[key]
    if key in stack:
        raise MsgError(f"{defn.ros_name} contains itself")
    annotations: Dict[str, Any] = {}
    defaults: Dict[str, Any] = {}
    for f in defn.fields:
        if f.type in PRIMITIVES:
            el: Any = PRIMITIVES[f.type]
            default: Any = PY_DEFAULTS.get(f.type, 0)
        elif f.type == "string":
            el, default = str, ""
        else:
            if f.type not in pending:
                raise MsgError(f"{defn.ros_name}: unknown type {f.type}")
            el = _build(pending[f.type], done, pending, stack + (key,))
            default = el
        if f.is_array:
            annotations[f.name] = T.sequence[el]
            defaults[f.name] = dataclasses.field(default_factory=list)
        elif isinstance(default, type):
            annotations[f.name] = el
            defaults[f.name] = dataclasses.field(default_factory=default)
        else:
            annotations[f.name] = el
            defaults[f.name] = default
    # What cyclonedds.idl.make_idl_struct does, plus field defaults.
    namespace = IdlMeta.__prepare__(defn.name, (IdlStruct,), typename=defn.dds_name)
    for name, ann in annotations.items():
        namespace["__annotations__"][name] = ann
        namespace[name] = defaults[name]
    cls = IdlMeta(defn.name, (IdlStruct,), namespace, typename=defn.dds_name)
    cls = dataclasses.dataclass(cls)
    for cname, (_, value) in defn.constants.items():
        setattr(cls, cname, value)
    cls.ROS_TYPE_NAME = defn.ros_name
    cls.DDS_TYPE_NAME = defn.dds_name
    done[key] = cls
    return cls


def with_cyclone_header(cls: type) -> type:
    """A service request or reply class as `rmw_cyclonedds_cpp` puts it on the wire: the same DDS
    type name, its fields behind a request-id header `{uint64 guid; int64 seq}` (Cyclone's
    `cdds_request_header_t`). Only one of the two classes can be used in a process (same name)."""
    annotations = {"request_guid": T.uint64, "request_seq": T.int64}
    defaults: Dict[str, Any] = {"request_guid": 0, "request_seq": 0}
    for f in dataclasses.fields(cls):
        annotations[f.name] = cls.__annotations__[f.name]
        defaults[f.name] = f if f.default is dataclasses.MISSING else f.default
    namespace = IdlMeta.__prepare__(cls.__name__, (IdlStruct,), typename=cls.DDS_TYPE_NAME)
    for name, ann in annotations.items():
        namespace["__annotations__"][name] = ann
        d = defaults[name]
        namespace[name] = dataclasses.field(default_factory=d.default_factory) if isinstance(d, dataclasses.Field) else d
    out = dataclasses.dataclass(IdlMeta(cls.__name__, (IdlStruct,), namespace, typename=cls.DDS_TYPE_NAME))
    for k, v in vars(cls).items():
        if k.isupper():
            setattr(out, k, v)
    return out


def load(msgs_dir: Optional[Path] = None) -> Interfaces:
    """Parses every definition and builds its class."""
    root = Path(msgs_dir) if msgs_dir else MSGS
    defs: List[MsgDef] = []
    # The standard definitions gsg_msgs depends on and the standard types the graph publishes
    # (map, markers, clock): every msgs/ros_deps/<package>/msg/*.msg, as the Rust build reads them.
    for pkg_dir in sorted(p for p in (root / "ros_deps").iterdir() if p.is_dir()):
        for path in sorted((pkg_dir / "msg").glob("*.msg")):
            defs.append(parse_msg(pkg_dir.name, path.stem, path.read_text(), "msg", str(path)))
    for path in sorted((root / "msg").glob("*.msg")):
        defs.append(parse_msg(PACKAGE, path.stem, path.read_text(), "msg", str(path)))
    for path in sorted((root / "srv").glob("*.srv")):
        defs.extend(parse_srv(PACKAGE, path.stem, path.read_text(), str(path)))
    pending = {f"{d.package}/{d.name}": d for d in defs if d.kind == "msg"}
    done: Dict[str, type] = {}
    out = Interfaces()
    for d in defs:
        out.by_ros_name[d.ros_name] = _build(d, done, pending, ())
        out.defs[d.ros_name] = d
    return out


if __name__ == "__main__":
    m = load()
    for ros_name, cls in m.by_ros_name.items():
        fields = ", ".join(f"{f.name}: {f.type}{'[]' if f.is_array else ''}" for f in m.defs[ros_name].fields)
        print(f"{ros_name} ({cls.DDS_TYPE_NAME}): {fields}")
