#!/usr/bin/env python3
"""Counts the RTPS datagrams a gsg graph sends, by kind, inside a private network namespace.

Usage (inside a private namespace, e.g. `unshare -rn`): rtps_census.py SECONDS -- CMD...
Brings lo up with multicast (as gsg's graph namespaces have it), captures every UDP datagram on
lo with a packet socket while CMD runs (at most SECONDS), and prints one JSON object: datagrams
by destination (multicast / unicast, discovery / user port), by submessage kind (DATA,
HEARTBEAT, ACKNACK, ...), DATA by writer kind, the destinations each user sample went to, and
DATA / HEARTBEAT (periodic: final flag clear) / ACKNACK counts per writer's topic (topic names
from the SEDP announcements seen), and per topic how often one user sample's DATA reached one
destination (1, 2, ...: `--copies` or repairs), and `capture_drops`: datagrams the kernel dropped
because this capture fell behind (the counts are then short; a missed SEDP announcement leaves
its writer's topic unnamed, as `user? <entity>`). It only listens on the namespace's own loopback. Used by
BENCHMARKS.md (issue 12) and tests/peers/heartbeat_census.sh.
"""
import collections
import json
import socket
import struct
import subprocess
import sys
import threading
import time

SUBMSG = {0x01: "PAD", 0x06: "ACKNACK", 0x07: "HEARTBEAT", 0x08: "GAP", 0x09: "INFO_TS",
          0x0C: "INFO_SRC", 0x0D: "INFO_REPLY_IP4", 0x0E: "INFO_DST", 0x0F: "INFO_REPLY",
          0x12: "NACK_FRAG", 0x13: "HEARTBEAT_FRAG", 0x15: "DATA", 0x16: "DATA_FRAG",
          0x30: "SEC_PREFIX", 0x31: "SEC_POSTFIX", 0x32: "SEC_BODY", 0x33: "SRTPS_PREFIX",
          0x34: "SRTPS_POSTFIX"}


# Linux socket options Python's socket module does not name.
SO_RCVBUFFORCE, SOL_PACKET, PACKET_STATISTICS = 33, 263, 6
CAPTURE_BUFFER = 64 << 20


def parse(payload):
    """RTPS submessages of one datagram: [(kind, writer GUID hex or None, seq or None, body, flags)].

    The writer GUID of a DATA or HEARTBEAT is the sender's prefix with the writer entity id; of an
    ACKNACK the INFO_DST prefix (when present) with the writer entity id."""
    if len(payload) < 20 or payload[:4] != b"RTPS":
        return None
    src, dst = payload[8:20].hex(), None
    out, i = [], 20
    while i + 4 <= len(payload):
        sid, flags, length = payload[i], payload[i + 1], payload[i + 2:i + 4]
        le = flags & 1
        n = struct.unpack("<H" if le else ">H", length)[0]
        body = payload[i + 4:i + 4 + n] if n else payload[i + 4:]
        kind = SUBMSG.get(sid, hex(sid))
        writer, seq = None, None
        if sid == 0x0E and len(body) >= 12:
            dst = body[:12].hex()
        if sid == 0x15 and len(body) >= 20:
            writer = src + body[8:12].hex()
            hi, lo = struct.unpack("<iI" if le else ">iI", body[12:20])
            seq = (hi << 32) | lo
        if sid == 0x07 and len(body) >= 8:
            writer = src + body[4:8].hex()
        if sid == 0x06 and len(body) >= 8:
            writer = (dst or "?" * 24) + body[4:8].hex()
        out.append((kind, writer, seq, body, flags))
        if n == 0:
            break
        i += 4 + n
    return out


def sedp_endpoint(body, flags):
    """(GUID hex, topic name) of an SEDP publication or subscription DATA, else None."""
    off = 4 + struct.unpack("<H" if flags & 1 else ">H", body[2:4])[0]
    if flags & 0x02:  # inline QoS: skip its parameter list
        while off + 4 <= len(body):
            pid, n = struct.unpack("<HH" if flags & 1 else ">HH", body[off:off + 4])
            off += 4 + n
            if pid == 1:
                break
    if off + 4 > len(body):
        return None
    le = body[off + 1] in (1, 3)  # encapsulation PL_CDR_LE / CDR_LE
    off += 4
    guid, topic = None, None
    while off + 4 <= len(body):
        pid, n = struct.unpack("<HH" if le else ">HH", body[off:off + 4])
        v = body[off + 4:off + 4 + n]
        if pid == 1:
            break
        if pid == 0x5A and n >= 16:
            guid = v[:16].hex()
        if pid == 0x05 and n >= 4:
            ln = struct.unpack("<I" if le else ">I", v[:4])[0]
            topic = v[4:4 + ln].rstrip(b"\0").decode("utf-8", "replace")
        off += 4 + n
    return (guid, topic) if guid and topic else None


def main():
    secs = float(sys.argv[1])
    cmd = sys.argv[sys.argv.index("--") + 1:]
    # As gsg's own graph namespaces are made (nodes/src/netns.rs): multicast on the loopback.
    subprocess.run(["ip", "link", "set", "lo", "up"], check=True)
    subprocess.run(["ip", "link", "set", "lo", "multicast", "on"], check=True)
    subprocess.run(["ip", "route", "add", "224.0.0.0/4", "dev", "lo"], check=False)
    sock = socket.socket(socket.AF_PACKET, socket.SOCK_DGRAM, socket.htons(0x0800))
    # A large buffer, so that a burst (discovery at start-up, when the SEDP announcements that
    # name the topics pass once) is not dropped while this thread is behind; the kernel's count
    # of what it dropped anyway is reported.
    try:
        sock.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, CAPTURE_BUFFER)
    except OSError:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, CAPTURE_BUFFER)
    sock.bind(("lo", 0))
    sock.settimeout(0.2)
    stop = threading.Event()
    by_dest = collections.Counter()
    by_kind = collections.Counter()
    data_by_writer_kind = collections.Counter()
    dests_per_sample = collections.defaultdict(set)
    # DATA submessages of one user sample seen per destination (more than 1: copies or repairs).
    sends = collections.Counter()
    topic_of = {}
    per_writer = collections.defaultdict(collections.Counter)
    # User DATA submessages sent to a multicast group, per writer.
    multicast_data = collections.Counter()
    total = [0]

    def capture():
        while not stop.is_set():
            try:
                pkt, addr = sock.recvfrom(65535)
            except socket.timeout:
                continue
            if addr[2] == socket.PACKET_OUTGOING:
                continue  # lo shows each datagram twice: count the incoming copy only
            if len(pkt) < 28 or pkt[9] != 17:
                continue
            ihl = (pkt[0] & 0x0F) * 4
            dst = socket.inet_ntoa(pkt[16:20])
            dport = struct.unpack(">H", pkt[ihl + 2:ihl + 4])[0]
            subs = parse(pkt[ihl + 8:])
            if subs is None:
                continue
            total[0] += 1
            mc = dst.startswith("239.")
            port_kind = "discovery" if dport % 2 == 0 else "user"
            by_dest[("multicast " if mc else "unicast ") + port_kind] += 1
            kinds = sorted({x[0] for x in subs if x[0] not in ("INFO_TS", "INFO_DST", "PAD")})
            by_kind["+".join(kinds)] += 1
            for k, w, s, body, flags in subs:
                if w is not None and k in ("DATA", "HEARTBEAT", "ACKNACK"):
                    per_writer[w][k] += 1
                if w is not None and k == "ACKNACK" and len(body) >= 20:
                    nbits = struct.unpack("<I" if flags & 1 else ">I", body[16:20])[0]
                    words = body[20:20 + 4 * ((nbits + 31) // 32)]
                    if any(words):
                        per_writer[w]["ACKNACK asking"] += 1
                if w is not None and k == "HEARTBEAT" and flags & 0x02:
                    per_writer[w]["HEARTBEAT final"] += 1
                if k == "DATA" and w is not None and w[-8:] in ("000003c2", "000004c2"):
                    ep = sedp_endpoint(body, flags)
                    if ep:
                        topic_of[ep[0]] = ep[1]
                if k == "DATA" and w is not None:
                    ek = w[-2:]
                    builtin = int(ek, 16) & 0xC0 == 0xC0
                    data_by_writer_kind["builtin" if builtin else "user"] += 1
                    if not builtin:
                        if mc:
                            multicast_data[w] += 1
                        dests_per_sample[(w, s)].add((dst, dport))
                        sends[(w, s, dst, dport)] += 1

    t = threading.Thread(target=capture, daemon=True)
    t.start()
    proc = subprocess.Popen(cmd)
    try:
        proc.wait(timeout=secs)
    except subprocess.TimeoutExpired:
        proc.terminate()
        proc.wait()
    time.sleep(0.3)
    stop.set()
    t.join()
    # struct tpacket_stats {tp_packets, tp_drops}: since the socket opened (reading resets it).
    _packets, drops = struct.unpack("II", sock.getsockopt(SOL_PACKET, PACKET_STATISTICS, 8))
    fan = collections.Counter(len(d) for d in dests_per_sample.values())
    builtin = {"000100c2": "SPDP", "000003c2": "SEDP publications", "000004c2": "SEDP subscriptions",
               "000200c2": "participant message"}
    by_topic = collections.defaultdict(collections.Counter)
    for w, c in per_writer.items():
        name = topic_of.get(w) or builtin.get(w[-8:]) or (("user? " if w[-2:] in ("02", "03") else "builtin? ") + w[-8:])
        by_topic[name].update(c)
    copies = collections.defaultdict(collections.Counter)
    for (w, _s, _d, _p), n in sends.items():
        copies[topic_of.get(w) or ("user? " + w[-8:])][str(n)] += 1
    mc_topics = collections.Counter()
    for w, n in multicast_data.items():
        mc_topics[topic_of.get(w) or ("user? " + w[-8:])] += n
    print(json.dumps({
        "datagrams": total[0],
        "by_destination": dict(by_dest),
        "by_submessages": dict(by_kind.most_common(20)),
        "data_submessages_by_writer": dict(data_by_writer_kind),
        "user_samples": len(dests_per_sample),
        "submessages_by_writer_topic": {t: dict(c) for t, c in
                                        sorted(by_topic.items(), key=lambda x: -sum(x[1].values()))},
        "user_samples_by_destination_count": {str(k): v for k, v in sorted(fan.items())},
        "data_sends_per_sample_and_destination_by_topic": {t: dict(c) for t, c in sorted(copies.items())},
        "multicast_user_data_by_topic": {t: n for t, n in sorted(mc_topics.items())},
        "capture_drops": drops,
        "exit": proc.returncode,
    }, indent=1))


if __name__ == "__main__":
    main()
