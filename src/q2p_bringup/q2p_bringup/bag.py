"""rosbag2 MCAP bags of q2p topics, written and read without ROS (the `rosbags` package).

Writing: `BagWriter` takes serialized CDR bytes as they came off the wire and stores them unchanged,
with the message definitions and RIHS01 type hashes that `rosbags` generates for ROS 2 Jazzy (the
same hashes rclpy advertises), so `ros2 bag info/play` and Foxglove read the bag.

Crash safety: rosbags only writes a chunk when it reaches 1 MiB and metadata.yaml only at close.
`flush()` (the recorder calls it every second) closes the pending chunk, flushes the file and
rewrites a provisional metadata.yaml, so a crash of the recorder loses at most the last second and
the bag stays readable (the reader falls back to a linear scan of an MCAP without footer).

Reading: `read_bag` returns the messages per topic, deserialized into rosbags' dataclasses, which
have the same field names as the ROS messages, so q2p_msgs_py.convert reads them as it reads ROS ones.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from io import StringIO
from pathlib import Path

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from ruamel.yaml import YAML

from q2p_msgs_py import contract

_TYPESTORE = None
MCAP_MAGIC = b"\x89MCAP0\r\n"
# DataEnd (op 0x0f, crc 0) + Footer (op 0x02, summary_start 0 = no summary, crc 0) + magic.
_TRAILER = (
    b"\x0f" + (4).to_bytes(8, "little") + (0).to_bytes(4, "little")
    + b"\x02" + (20).to_bytes(8, "little") + bytes(20)
    + MCAP_MAGIC
)


def typestore():
    """The ROS 2 Jazzy type store (message definitions, hashes, CDR (de)serialization)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def _qos_of(spec: contract.QosSpec) -> Qos:
    """The offered QoS as rosbag2 stores it, so `ros2 bag play` re-offers the contract's QoS."""
    zero = QosTime(sec=0, nsec=0)
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=spec.depth,
        reliability=QosReliability.RELIABLE if spec.reliable else QosReliability.BEST_EFFORT,
        durability=QosDurability.TRANSIENT_LOCAL if spec.transient_local else QosDurability.VOLATILE,
        deadline=zero,
        lifespan=zero,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=zero,
        avoid_ros_namespace_conventions=False,
    )


class BagWriter:
    """One rosbag2 (MCAP storage) directory; one connection per contract topic."""

    def __init__(self, path: str | Path, topics: Sequence[contract.Topic] = contract.ALL_TOPICS):
        self.path = Path(path)
        self._writer = Writer(self.path, version=Writer.VERSION_LATEST, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections = {}
        for topic in topics:
            self._connections[topic.name] = self._writer.add_connection(
                topic.name,
                topic.type_name,
                typestore=typestore(),
                offered_qos_profiles=[_qos_of(topic.qos)],
            )
        self.counts: dict[str, int] = {t.name: 0 for t in topics}
        self._closed = False
        self.flush()

    @property
    def topic_names(self) -> list[str]:
        return list(self._connections)

    def write(self, topic_name: str, log_time_ns: int, data: bytes | memoryview) -> None:
        """Stores one serialized message as it is; log_time_ns is its receive time."""
        storage = self._writer.storage
        chunks_before = len(storage.chunks)
        self._writer.write(self._connections[topic_name], int(log_time_ns), data)
        self.counts[topic_name] += 1
        if len(storage.chunks) != chunks_before:  # a full chunk went to the file
            self._write_trailer()

    def flush(self) -> None:
        """Everything written so far reaches the disk, readable even if close() never runs."""
        storage = self._writer.storage
        if storage is None:
            return
        if storage.chunk.bio.tell():
            storage.close_chunk()
        self._write_trailer()
        self._write_metadata(provisional=True)

    def _write_trailer(self) -> None:
        """A DataEnd record and a footer without summary after the last chunk: a valid MCAP that
        readers index by scanning. The file position stays before it, so the next chunk (or the
        real summary at close) overwrites it."""
        bio = self._writer.storage.bio
        pos = bio.tell()
        bio.write(_TRAILER)
        bio.flush()
        bio.seek(pos)

    def _write_metadata(self, provisional: bool) -> None:
        # The same layout rosbags writes at close, with the counts so far; replaced at close.
        w = self._writer
        start = w.min_timestamp if w.min_timestamp < 2**63 - 1 else 0
        duration = max(0, w.max_timestamp - start)
        total = sum(self.counts.values())
        name = f"{self.path.name}.mcap"
        info = {
            "version": w.version,
            "storage_identifier": "mcap",
            "relative_file_paths": [name],
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": total,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": c.topic,
                        "type": c.msgtype,
                        "serialization_format": c.ext.serialization_format,
                        "offered_qos_profiles": _dump_qos(c.ext.offered_qos_profiles),
                        "type_description_hash": c.digest,
                    },
                    "message_count": w.counts[c.id],
                }
                for c in w.connections
            ],
            "compression_format": "",
            "compression_mode": "",
            "files": [
                {
                    "path": name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": total,
                }
            ],
            "custom_data": {"q2p_provisional": "true"} if provisional else None,
            "ros_distro": "rosbags",
        }
        yaml = YAML(typ="safe")
        yaml.default_flow_style = False
        text = StringIO()
        yaml.dump({"rosbag2_bagfile_information": info}, text)
        tmp = self.path / "metadata.yaml.tmp"
        tmp.write_text(text.getvalue(), "utf8")
        tmp.replace(self.path / "metadata.yaml")

    def close(self) -> None:
        """Writes the MCAP summary and the final metadata.yaml (rosbags' own)."""
        if self._closed:
            return
        self._closed = True
        self._writer.storage.bio.truncate()  # drop the provisional trailer before the summary
        self._writer.close()


def _dump_qos(profiles):
    from rosbags.rosbag2.metadata import dump_qos_v9

    return dump_qos_v9(list(profiles))


@dataclass
class BagMessage:
    topic: str
    log_time_ns: int  # receive time, as recorded
    msg: object  # rosbags dataclass with the ROS message's field names


def read_bag(path: str | Path, topics: Iterable[str] | None = None) -> dict[str, list[BagMessage]]:
    """{topic: [BagMessage, ...] in recording order} for the given topics (default: all)."""
    store = typestore()
    out: dict[str, list[BagMessage]] = defaultdict(list)
    with Reader(Path(path)) as reader:
        wanted = set(topics) if topics is not None else None
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        for conn, t_ns, raw in reader.messages(connections=conns):
            out[conn.topic].append(BagMessage(conn.topic, t_ns, deserialize(raw, conn.msgtype, store)))
    return dict(out)


def deserialize(raw: bytes | memoryview, msgtype: str, store=None):
    """CDR bytes -> rosbags dataclass. Tolerates trailing padding after the message: rclpy's
    serialize_message (rmw_fastrtps) returns buffers a few bytes longer than the message, which
    rosbags' strict size check rejects although every field is there."""
    from rosbags.serde import SerdeError

    store = store or typestore()
    try:
        return store.deserialize_cdr(raw, msgtype)
    except SerdeError:
        if len(raw) < 4 or bytes(raw[:2]) not in (b"\x00\x00", b"\x00\x01"):
            raise
        msgdef = store.get_msgdef(msgtype)
        func = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
        message, _ = func(memoryview(raw)[4:], 0, msgdef.cls, store)
        return message


def read_stamps(path: str | Path, topics: Iterable[str]) -> dict[str, list[tuple[int, int]]]:
    """{topic: [(stamp_ns, log_time_ns), ...]} without deserializing: every q2p message starts with
    its time (std_msgs/Header.stamp, or Clock.clock), so the stamp is the first 8 CDR bytes after
    the 4-byte encapsulation header (little endian, as Fast DDS writes it)."""
    import struct

    out: dict[str, list[tuple[int, int]]] = defaultdict(list)
    with Reader(Path(path)) as reader:
        wanted = set(topics)
        conns = [c for c in reader.connections if c.topic in wanted]
        for conn, t_ns, raw in reader.messages(connections=conns):
            if len(raw) < 12 or raw[1] != 1:
                continue
            sec, nanosec = struct.unpack_from("<iI", raw, 4)
            out[conn.topic].append((sec * 1_000_000_000 + nanosec, t_ns))
    return dict(out)


def bag_topic_counts(path: str | Path) -> dict[str, int]:
    """{topic: message count} from the bag's index (every recorded topic, zeros included)."""
    with Reader(Path(path)) as reader:
        return {c.topic: c.msgcount for c in reader.connections}


def bag_topic_types(path: str | Path) -> dict[str, str]:
    with Reader(Path(path)) as reader:
        return {c.topic: c.msgtype for c in reader.connections}


def now_ns() -> int:
    return time.time_ns()
