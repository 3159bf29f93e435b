"""Independent checker of a recorded rosbag2 folder (metadata.yaml version 9 + .mcap storage).

It proves that a bag is readable by the standard, non-ROS tools and that it says what ROS 2
Jazzy would say about its types, with code that shares nothing with the Rust recorder:

  a. metadata.yaml: rosbag2 v9 layout, storage `mcap`, cdr topics, v9 QoS lists, RIHS01 hashes,
     consistent counts and times, a `files` entry.
  b. mcap (`mcap.reader` + `mcap_ros2.decoder.DecoderFactory`): profile `ros2`, a summary with
     statistics, `ros2msg` schemas, `cdr` channels whose metadata carries `offered_qos_profiles`
     and `topic_type_hash`, compressed chunks, every message decoded, CDR encapsulation headers,
     counts equal to the statistics and to metadata.yaml; plus a linear CRC-checked pass.
  c. rosbags (`rosbags.highlevel.AnyReader`): opens the folder (it checks every type's RIHS01 hash
     against the schemas embedded in the bag) and deserializes every message.
  d. RIHS01 hashes computed from the repo's own .msg files (MSGS_DIR) and, for standard types,
     from rosbags' ROS 2 Jazzy store, compared with metadata.yaml.

    python bag_check.py BAG_DIR --msgs MSGS_DIR [--json] [--dump FILE]

Exit status: 0 all checks passed, 1 some check failed (every failure is listed), 2 usage error.
"""

from __future__ import annotations

import argparse
import array
import json
import re
import sys
from collections import Counter
from pathlib import Path
from typing import Any, Dict, List, Optional

try:
    from mcap.reader import NonSeekingReader, make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    from ruamel.yaml import YAML  # a dependency of rosbags
except ImportError as exc:  # a usage error: the venv of tests/peers/setup.sh is not in use
    print(f"bag_check: missing Python package ({exc}); run with the python that "
          "tests/peers/setup.sh prints", file=sys.stderr)
    sys.exit(2)

RIHS01_RE = re.compile(r"^RIHS01_[0-9a-f]{64}$")
TYPE_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*/msg/[A-Za-z][A-Za-z0-9_]*$")
GSG_PKG = "gsg_msgs"
# The keys rosbag2 (Jazzy) writes for each v9 QoS profile.
QOS_KEYS = {"history", "depth", "reliability", "durability", "deadline", "lifespan",
            "liveliness", "liveliness_lease_duration", "avoid_ros_namespace_conventions"}
# Per-message failures are capped per (check, topic) so a broken topic cannot flood the report.
MAX_SAME = 3


class UsageError(Exception):
    pass


def yaml_load(text: str) -> Any:
    return YAML(typ="safe").load(text)


def load_msgs_typestore(msgs_dir: Path):
    """A rosbags typestore of MSGS_DIR/msg/*.msg (gsg_msgs) and MSGS_DIR/ros_deps/<pkg>/msg/*.msg,
    independent of the schemas embedded in any bag."""
    typs: Dict[str, Any] = {}
    sources = [(p, f"{GSG_PKG}/msg/{p.stem}") for p in sorted((msgs_dir / "msg").glob("*.msg"))]
    sources += [(p, f"{p.parent.parent.name}/msg/{p.stem}")
                for p in sorted((msgs_dir / "ros_deps").glob("*/msg/*.msg"))]
    for path, name in sources:
        typs.update(get_types_from_msg(path.read_text(), name))
    store = get_typestore(Stores.EMPTY)
    store.register(typs)
    return store


def to_plain(value: Any) -> Any:
    """mcap_ros2's decoded objects -> JSON-able dicts/lists (uint8[] arrive as bytes)."""
    if hasattr(value, "__slots__") and hasattr(value, "_type"):
        return {name: to_plain(getattr(value, name)) for name in value.__slots__}
    if isinstance(value, (bytes, bytearray, memoryview)):
        return list(bytes(value))
    if isinstance(value, (list, tuple, array.array)):
        return [to_plain(v) for v in value]
    if isinstance(value, float):
        return float(value)
    return value


def has_cdr_header(data: bytes) -> bool:
    """CDR encapsulation: 00 01 (CDR_LE, what ROS 2 writes) or 00 00 (CDR_BE), then 2 option
    bytes, of which only the padding count in the low 2 bits may be set."""
    return len(data) >= 4 and data[:2] in (b"\0\1", b"\0\0") and data[2] == 0 and data[3] < 4


class Check:
    def __init__(self, bag: Path, msgs: Path, dump: Optional[Path]):
        self.bag = bag
        self.msgs = msgs
        self.dump = dump
        self.errors: List[str] = []
        self._capped: Counter = Counter()
        self.meta_topics: Dict[str, Dict[str, Any]] = {}  # name -> topic_metadata + message_count
        self.mcap_counts: Counter = Counter()  # decoded by mcap_ros2, per topic
        self.hash_ok: Dict[str, bool] = {}
        self.files_without_stats: List[str] = []
        self.meta_info: Dict[str, Any] = {}

    def err(self, msg: str) -> None:
        self.errors.append(msg)

    def err_capped(self, key: str, msg: str) -> None:
        self._capped[key] += 1
        if self._capped[key] <= MAX_SAME:
            self.err(msg)

    def finish_capped(self) -> None:
        for key, n in self._capped.items():
            if n > MAX_SAME:
                self.err(f"{key}: {n - MAX_SAME} more errors like the above")
        self._capped.clear()

    def topics_of_type(self, msgtype: str) -> str:
        return ", ".join(n for n, t in self.meta_topics.items() if t["type"] == msgtype) or "?"

    # ---- a. metadata.yaml ----------------------------------------------------------------

    def check_metadata(self) -> List[Path]:
        path = self.bag / "metadata.yaml"
        if not path.is_file():
            self.err(f"{path.name}: missing in {self.bag}")
            return []
        try:
            doc = yaml_load(path.read_text())
        except Exception as exc:  # noqa: BLE001 - any parse failure is a finding
            self.err(f"metadata.yaml: not valid YAML: {exc}")
            return []
        info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
        if not isinstance(info, dict):
            self.err("metadata.yaml: no top-level mapping 'rosbag2_bagfile_information'")
            return []
        pre = "metadata.yaml"
        if info.get("version") != 9:
            self.err(f"{pre}: version is {info.get('version')!r}, expected 9")
        if info.get("storage_identifier") != "mcap":
            self.err(f"{pre}: storage_identifier is {info.get('storage_identifier')!r}, expected 'mcap'")
        # File or message compression would hide the .mcap from mcap tools; chunk compression is
        # the storage's own business and leaves these empty.
        for key in ("compression_mode", "compression_format"):
            if info.get(key) not in (None, "", "none"):
                self.err(f"{pre}: {key} is {info.get(key)!r}; expected empty (compress mcap chunks instead)")

        files: List[Path] = []
        rel = info.get("relative_file_paths")
        if not isinstance(rel, list) or not rel:
            self.err(f"{pre}: relative_file_paths missing or empty")
        else:
            for r in rel:
                f = self.bag / str(r)
                if not str(r).endswith(".mcap"):
                    self.err(f"{pre}: relative_file_paths entry {r!r} is not a .mcap file")
                if not f.is_file():
                    self.err(f"{pre}: relative_file_paths entry {r!r} does not exist in the bag folder")
                else:
                    files.append(f)

        total = info.get("message_count")
        if not isinstance(total, int) or total < 0:
            self.err(f"{pre}: message_count {total!r} is not a non-negative integer")
        for key, sub in (("starting_time", "nanoseconds_since_epoch"), ("duration", "nanoseconds")):
            if not isinstance(info.get(key), dict) or not isinstance(info[key].get(sub), int):
                self.err(f"{pre}: {key}.{sub} missing or not an integer")

        topics = info.get("topics_with_message_count")
        if not isinstance(topics, list):
            self.err(f"{pre}: topics_with_message_count missing or not a list")
            topics = []
        for i, entry in enumerate(topics):
            tm = entry.get("topic_metadata") if isinstance(entry, dict) else None
            if not isinstance(tm, dict):
                self.err(f"{pre}: topics_with_message_count[{i}] has no topic_metadata mapping")
                continue
            name = tm.get("name")
            where = f"{pre}: topic {name!r}" if name else f"{pre}: topics_with_message_count[{i}]"
            if not isinstance(name, str) or not name.startswith("/"):
                self.err(f"{where}: name missing or not an absolute topic name")
                continue
            if name in self.meta_topics:
                self.err(f"{where}: listed twice")
                continue
            typ = tm.get("type")
            if not isinstance(typ, str) or not TYPE_RE.match(typ):
                self.err(f"{where}: type {typ!r} is not of the form pkg/msg/Name")
            if tm.get("serialization_format") != "cdr":
                self.err(f"{where}: serialization_format is {tm.get('serialization_format')!r}, expected 'cdr'")
            qos = tm.get("offered_qos_profiles")
            if not isinstance(qos, list):
                self.err(f"{where}: offered_qos_profiles is {type(qos).__name__}, "
                         "expected a list of mappings (version 9 layout)")
            else:
                for j, prof in enumerate(qos):
                    if not isinstance(prof, dict):
                        self.err(f"{where}: offered_qos_profiles[{j}] is not a mapping")
                    elif missing := QOS_KEYS - prof.keys():
                        self.err(f"{where}: offered_qos_profiles[{j}] lacks {sorted(missing)}")
            h = tm.get("type_description_hash")
            if not isinstance(h, str) or not RIHS01_RE.match(h):
                self.err(f"{where}: type_description_hash {h!r} is not RIHS01_<64 hex digits>")
            count = entry.get("message_count")
            if not isinstance(count, int) or count < 0:
                self.err(f"{where}: message_count {count!r} is not a non-negative integer")
                count = None
            self.meta_topics[name] = {"type": typ, "hash": h, "qos": qos, "count": count}

        counts = [t["count"] for t in self.meta_topics.values()]
        if isinstance(total, int) and None not in counts and sum(counts) != total:
            self.err(f"{pre}: message_count is {total} but the topics' message_count sum to {sum(counts)}")

        fentries = info.get("files")
        if not isinstance(fentries, list) or not fentries:
            self.err(f"{pre}: 'files' entry missing or empty")
        else:
            fsum = 0
            for i, fe in enumerate(fentries):
                if not isinstance(fe, dict) or not isinstance(fe.get("message_count"), int):
                    self.err(f"{pre}: files[{i}] lacks path/message_count")
                    fsum = None
                    continue
                if isinstance(rel, list) and fe.get("path") not in [str(r) for r in rel]:
                    self.err(f"{pre}: files[{i}].path {fe.get('path')!r} is not in relative_file_paths")
                if fsum is not None:
                    fsum += fe["message_count"]
            if fsum is not None and isinstance(total, int) and fsum != total:
                self.err(f"{pre}: files[*].message_count sum to {fsum}, message_count is {total}")
        self.meta_info = info
        return files

    # ---- b. mcap + mcap_ros2 ---------------------------------------------------------------

    def check_mcap(self, files: List[Path]) -> None:
        stats_counts: Counter = Counter()
        linear_counts: Counter = Counter()
        times: List[int] = []
        dump = self.dump.open("w") if self.dump else None
        try:
            for f in files:
                self._check_mcap_file(f, stats_counts, linear_counts, times, dump)
        finally:
            if dump:
                dump.close()
        self.finish_capped()

        for name, t in self.meta_topics.items():
            want = t["count"]
            if want is None:
                continue
            for what, have in (("decoded by mcap_ros2", self.mcap_counts[name]),
                               ("in the mcap statistics", stats_counts[name]),
                               ("in a linear read of the mcap", linear_counts[name])):
                if what == "in the mcap statistics" and self.files_without_stats:
                    self.err(f"mcap: topic {name}: its messages are not counted in any statistics "
                             f"({', '.join(self.files_without_stats)} lacks them); metadata.yaml says {want}")
                elif have != want:
                    self.err(f"mcap: topic {name}: {have} messages {what}, metadata.yaml says {want}")
        for name in sorted(set(self.mcap_counts) - set(self.meta_topics)):
            self.err(f"mcap: topic {name} has messages but is not in metadata.yaml")

        info = self.meta_info
        start = (info.get("starting_time") or {}).get("nanoseconds_since_epoch")
        dur = (info.get("duration") or {}).get("nanoseconds")
        if times and isinstance(start, int) and isinstance(dur, int):
            # rosbag2: starting_time is the first message's time, duration reaches the last one.
            if start != min(times) or start + dur != max(times):
                self.err(f"metadata.yaml: starting_time {start} / duration {dur} do not span the "
                         f"messages' log times {min(times)}..{max(times)}")

    def _check_mcap_file(self, f: Path, stats_counts: Counter, linear_counts: Counter,
                         times: List[int], dump) -> None:
        pre = f.name
        with f.open("rb") as stream:
            try:
                reader = make_reader(stream, validate_crcs=True)
                header = reader.get_header()
            except Exception as exc:  # noqa: BLE001
                self.err(f"{pre}: not a readable MCAP file: {exc!r}")
                return
            if header.profile != "ros2":
                self.err(f"{pre}: header profile is {header.profile!r}, expected 'ros2'")
            try:
                summary = reader.get_summary()
                if summary is None:
                    self.err(f"{pre}: the file has no summary section")
            except Exception as exc:  # noqa: BLE001 - e.g. a truncated file has no footer
                self.err(f"{pre}: cannot read the summary section (truncated or unfinished file?): {exc!r}")
                summary = None
            if summary is None or summary.statistics is None:
                self.files_without_stats.append(pre)
            if summary is not None:
                self._check_summary(pre, summary, stats_counts)
                messages = reader.iter_messages(log_time_order=False)  # file order
            else:
                # Salvage what a linear read gives, so the per-topic counts still get reported.
                stream.seek(0)
                messages = NonSeekingReader(stream, validate_crcs=True).iter_messages(log_time_order=False)
            factory = DecoderFactory()
            decoders: Dict[int, Any] = {}
            seen: Counter = Counter()  # read from this file, decodable or not
            try:
                for schema, channel, message in messages:
                    topic = channel.topic
                    seen[topic] += 1
                    times.append(message.log_time)
                    data = bytes(message.data)
                    if not has_cdr_header(data):
                        self.err_capped(f"{pre}: topic {topic} (encapsulation)",
                                        f"{pre}: topic {topic}: message at log_time {message.log_time} has no "
                                        f"CDR encapsulation header (starts {data[:4].hex(' ') or 'empty'})")
                    try:
                        dec = decoders.get(channel.id)
                        if dec is None:
                            dec = factory.decoder_for(channel.message_encoding, schema)
                            if dec is None:
                                raise ValueError(f"no ros2msg/cdr decoder for schema "
                                                 f"{getattr(schema, 'name', None)!r}")
                            decoders[channel.id] = dec
                        obj = dec(data)
                    except Exception as exc:  # noqa: BLE001
                        self.err_capped(f"{pre}: topic {topic} (decoding)",
                                        f"{pre}: topic {topic}: message at log_time {message.log_time} "
                                        f"does not decode with mcap_ros2: {exc!r}")
                        continue
                    self.mcap_counts[topic] += 1
                    if dump:
                        dump.write(json.dumps({"topic": topic, "type": schema.name,
                                               "log_time": int(message.log_time),
                                               "msg": to_plain(obj)}) + "\n")
            except Exception as exc:  # noqa: BLE001
                self.err(f"{pre}: reading messages failed after {sum(seen.values())} "
                         f"messages: {exc!r}")

            # An independent linear pass over every record (chunk and data-section CRCs checked),
            # so that data outside what the summary indexes cannot go unnoticed.
            if summary is not None:
                try:
                    stream.seek(0)
                    for _s, channel, _m in NonSeekingReader(stream, validate_crcs=True).iter_messages(log_time_order=False):
                        linear_counts[channel.topic] += 1
                except Exception as exc:  # noqa: BLE001
                    self.err(f"{pre}: a linear read of all records failed: {exc!r}")
            else:
                linear_counts.update(seen)  # the salvage read above was the linear read

    def _check_summary(self, pre: str, summary, stats_counts: Counter) -> None:
        stats = summary.statistics
        if stats is None:
            self.err(f"{pre}: the summary has no statistics record")
        for sid, schema in summary.schemas.items():
            if schema.encoding != "ros2msg":
                self.err(f"{pre}: schema {schema.name!r} has encoding {schema.encoding!r}, expected 'ros2msg'")
        seen_topics = set()
        for cid, ch in summary.channels.items():
            where = f"{pre}: channel {ch.topic}"
            seen_topics.add(ch.topic)
            meta = self.meta_topics.get(ch.topic)
            if meta is None:
                self.err(f"{where}: topic not in metadata.yaml")
            if ch.message_encoding != "cdr":
                self.err(f"{where}: message_encoding {ch.message_encoding!r}, expected 'cdr'")
            schema = summary.schemas.get(ch.schema_id)
            if schema is None:
                self.err(f"{where}: no schema (schema_id {ch.schema_id})")
            elif meta and schema.name != meta["type"]:
                self.err(f"{where}: schema {schema.name!r} but metadata.yaml type {meta['type']!r}")
            for key in ("offered_qos_profiles", "topic_type_hash"):
                if key not in ch.metadata:
                    self.err(f"{where}: channel metadata lacks {key!r}")
            if "topic_type_hash" in ch.metadata and meta and ch.metadata["topic_type_hash"] != meta["hash"]:
                self.err(f"{where}: topic_type_hash {ch.metadata['topic_type_hash']} != metadata.yaml "
                         f"type_description_hash {meta['hash']} (type {meta['type']})")
            if "offered_qos_profiles" in ch.metadata and meta:
                try:
                    qos = yaml_load(ch.metadata["offered_qos_profiles"]) or []
                except Exception as exc:  # noqa: BLE001
                    self.err(f"{where}: offered_qos_profiles is not YAML: {exc}")
                else:
                    # rosbags only yields a channel's messages when its QoS equals metadata.yaml's.
                    if qos != meta["qos"]:
                        self.err(f"{where}: offered_qos_profiles differ from metadata.yaml's")
            if stats is not None:
                stats_counts[ch.topic] += stats.channel_message_counts.get(cid, 0)
        for name in self.meta_topics:
            if name not in seen_topics:
                self.err(f"{pre}: topic {name} of metadata.yaml has no channel")
        if stats is not None and stats.message_count and not summary.chunk_indexes:
            self.err(f"{pre}: messages but no chunk indexes in the summary")
        for ci in summary.chunk_indexes:
            if ci.compression not in ("zstd", "lz4"):
                self.err(f"{pre}: chunk at offset {ci.chunk_start_offset} has compression "
                         f"{ci.compression!r}, expected 'zstd' or 'lz4'")
                break

    # ---- c. rosbags ------------------------------------------------------------------------

    def check_rosbags(self) -> None:
        counts: Counter = Counter()
        try:
            with AnyReader([self.bag]) as reader:
                for conn, _ts, raw in reader.messages():
                    try:
                        reader.deserialize(raw, conn.msgtype)
                    except Exception as exc:  # noqa: BLE001
                        self.err_capped(f"rosbags: topic {conn.topic}",
                                        f"rosbags: topic {conn.topic} ({conn.msgtype}): a message does not "
                                        f"deserialize: {exc}")
                        continue
                    counts[conn.topic] += 1
        except Exception as exc:  # noqa: BLE001 - includes AnyReader's RIHS01 mismatch
            text = str(exc)
            m = re.search(r"type '([^']+)' hash mismatch", text)
            hint = f" (topics: {self.topics_of_type(m.group(1))})" if m else ""
            self.err(f"rosbags: AnyReader failed after {sum(counts.values())} messages: {text}{hint}")
            self.finish_capped()
            return
        self.finish_capped()
        for name, t in self.meta_topics.items():
            if t["count"] is not None and counts[name] != t["count"]:
                self.err(f"rosbags: topic {name}: {counts[name]} messages deserialized, "
                         f"metadata.yaml says {t['count']}")

    # ---- d. RIHS01 from the repo's .msg files and from ROS 2 Jazzy --------------------------

    def check_hashes(self) -> None:
        try:
            ours = load_msgs_typestore(self.msgs)
        except Exception as exc:  # noqa: BLE001
            self.err(f"hash: cannot build types from {self.msgs}: {exc}")
            return
        jazzy = get_typestore(Stores.ROS2_JAZZY)
        for name, t in self.meta_topics.items():
            typ, want = t["type"], t["hash"]
            if not isinstance(typ, str):
                continue
            where = f"hash: topic {name} ({typ})"
            ok, known = True, False
            for label, store in ((f"the .msg files under {self.msgs}", ours), ("ROS 2 Jazzy", jazzy)):
                if label == "ROS 2 Jazzy" and typ.startswith(GSG_PKG + "/"):
                    continue  # ours only; Jazzy does not ship gsg_msgs
                if typ not in store.fielddefs:
                    continue
                known = True
                have = store.hash_rihs01(typ)
                if have != want:
                    ok = False
                    self.err(f"{where}: metadata.yaml type_description_hash {want} != {have} computed from {label}")
            if not known:
                ok = False
                self.err(f"{where}: type defined neither under {self.msgs} nor in ROS 2 Jazzy")
            self.hash_ok[name] = ok

    def run(self) -> None:
        files = self.check_metadata()
        self.check_mcap(files)
        if (self.bag / "metadata.yaml").is_file():
            self.check_rosbags()
        self.check_hashes()

    def report(self) -> Dict[str, Any]:
        return {
            "ok": not self.errors,
            "topics": {n: {"type": t["type"], "count": self.mcap_counts[n], "hash": t["hash"],
                           "hash_ok": self.hash_ok.get(n, False)}
                       for n, t in self.meta_topics.items()},
            "messages": sum(self.mcap_counts.values()),
            "errors": self.errors,
        }


def main(argv: Optional[List[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", type=Path, metavar="BAG_DIR", help="rosbag2 folder (metadata.yaml + .mcap)")
    ap.add_argument("--msgs", type=Path, required=True, metavar="MSGS_DIR",
                    help="the repo's msgs/ folder (msg/*.msg, ros_deps/<pkg>/msg/*.msg)")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    ap.add_argument("--dump", type=Path, metavar="FILE",
                    help="write every decoded message as JSON Lines, in file order")
    args = ap.parse_args(argv)
    try:
        if not args.bag.is_dir():
            raise UsageError(f"BAG_DIR {args.bag} is not a folder")
        if not (args.msgs / "msg").is_dir():
            raise UsageError(f"MSGS_DIR {args.msgs} has no msg/ folder")
        if args.dump and not args.dump.parent.is_dir():
            raise UsageError(f"--dump: folder {args.dump.parent} does not exist")
    except UsageError as exc:
        print(f"bag_check: {exc}", file=sys.stderr)
        return 2

    check = Check(args.bag, args.msgs, args.dump)
    check.run()
    rep = check.report()
    if args.json:
        print(json.dumps(rep, indent=1))
    else:
        print(f"bag {args.bag}: {rep['messages']} messages decoded")
        width = max([len(n) for n in rep["topics"]] + [5])
        for n, t in rep["topics"].items():
            print(f"  {n:<{width}}  {t['type']}  {t['count']} msgs  hash {'OK' if t['hash_ok'] else 'BAD'}")
        if rep["ok"]:
            print("OK: metadata.yaml, mcap + mcap_ros2, rosbags and RIHS01 checks passed")
        else:
            print(f"FAILED: {len(rep['errors'])} error(s):")
            for e in rep["errors"]:
                print(f"  - {e}")
    return 0 if rep["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
