"""rosbag2 MCAP bags of q2p topics, written and read without ROS (the `mcap` libraries).

Writing: `BagWriter` stores serialized CDR bytes as they came off the wire, unchanged, with
`mcap.writer.Writer` in the layout rosbag2 uses: profile "ros2", one "ros2msg" schema per type (the
message definitions and RIHS01 type hashes `rosbags` generates for ROS 2 Jazzy, the hashes rclpy
advertises), one "cdr" channel per topic carrying its offered QoS, and metadata.yaml beside the
file, so `ros2 bag info/play`, rosbags and Foxglove read the bag.

Crash safety: a chunk reaches the file when it is full (1 MiB) and metadata.yaml is final only at
close. `flush()` (the recorder calls it every second) ends the pending chunk, flushes the file and
rewrites metadata.yaml with the counts so far, so a recorder that dies loses at most the last
second. The file of a bag never closed ends without the MCAP summary; `read_bag` reads it up to its
last whole record (`mcap recover` makes an indexed copy for other tools).

Reading: `read_bag` decodes with mcap-ros2-support's decoder, from the definitions in the file, into
objects with the ROS messages' field names, so q2p_msgs_py.convert reads them as it reads ROS ones.
The decoder reads a message's fields and ignores what follows them, which matters: rclpy's
serialize_message (rmw_fastrtps) returns buffers longer than the message.
"""

from __future__ import annotations

import struct
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import yaml
from mcap.exceptions import EndOfFile
from mcap.reader import NonSeekingReader
from mcap.records import Schema
from mcap.stream_reader import CRCValidationError
from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
from mcap.writer import CompressionType, Writer
from mcap_ros2.decoder import DecoderFactory

from q2p_msgs_py import contract

ROSBAG2_VERSION = 9  # the metadata.yaml version of ROS 2 Jazzy
MCAP_MAGIC = b"\x89MCAP0\r\n"  # opens and closes every MCAP file (the format's spec)
_TYPESTORE = None


def typestore():
    """rosbags' ROS 2 Jazzy type store: message definitions and RIHS01 hashes of the types."""
    global _TYPESTORE
    if _TYPESTORE is None:
        from rosbags.typesys import Stores, get_typestore

        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def _qos_profiles(spec: contract.QosSpec) -> list[dict]:
    """The offered QoS as rosbag2 (metadata version 9) lists it, so `ros2 bag play` re-offers the
    contract's QoS. Zero durations: the rmw defaults (no deadline, lifespan or lease)."""
    zero = {"sec": 0, "nsec": 0}
    return [
        {
            "history": "keep_last",
            "depth": spec.depth,
            "reliability": "reliable" if spec.reliable else "best_effort",
            "durability": "transient_local" if spec.transient_local else "volatile",
            "deadline": dict(zero),
            "lifespan": dict(zero),
            "liveliness": "automatic",
            "liveliness_lease_duration": dict(zero),
            "avoid_ros_namespace_conventions": False,
        }
    ]


# libyaml's emitter where PyYAML has it: metadata.yaml is rewritten every second, and the pure-Python
# emitters cost the recorder more CPU than the messages do.
_Dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def _yaml_text(data) -> str:
    return yaml.dump(data, Dumper=_Dumper, default_flow_style=False)


@dataclass
class _Channel:
    topic: contract.Topic
    channel_id: int
    type_hash: str
    qos: list[dict]


class BagWriter:
    """One rosbag2 (MCAP storage) directory; one channel per contract topic."""

    def __init__(self, path: str | Path, topics: Sequence[contract.Topic] = contract.ALL_TOPICS):
        self.path = Path(path)
        self.path.mkdir(parents=True)  # a new bag only: an existing one is never overwritten
        self._file_name = f"{self.path.name}.mcap"
        self._file = (self.path / self._file_name).open("xb")
        # Uncompressed chunks, as rosbag2 writes by default: compression would cost the recorder CPU.
        self._writer = Writer(self._file, compression=CompressionType.NONE)
        self._writer.start(profile=Profile.ROS2, library="q2p")
        store = typestore()
        schema_ids: dict[str, int] = {}
        self._channels: dict[str, _Channel] = {}
        for topic in topics:
            if topic.type_name not in schema_ids:
                msgdef, _ = store.generate_msgdef(topic.type_name, ros_version=2)
                schema_ids[topic.type_name] = self._writer.register_schema(
                    topic.type_name, SchemaEncoding.ROS2, msgdef.encode()
                )
            type_hash = store.hash_rihs01(topic.type_name)
            qos = _qos_profiles(topic.qos)
            channel_id = self._writer.register_channel(
                topic.name,
                MessageEncoding.CDR,
                schema_ids[topic.type_name],
                {"offered_qos_profiles": _yaml_text(qos).strip(), "topic_type_hash": type_hash},
            )
            self._channels[topic.name] = _Channel(topic, channel_id, type_hash, qos)
        self.counts: dict[str, int] = {t.name: 0 for t in topics}
        self._ids = {name: c.channel_id for name, c in self._channels.items()}
        self._add_message = self._writer.add_message
        self._first_ns = 2**63 - 1  # the log time span, for metadata.yaml
        self._last_ns = -1
        self._closed = False
        self.flush()

    @property
    def topic_names(self) -> list[str]:
        return list(self._channels)

    def write(self, topic_name: str, log_time_ns: int, data: bytes | memoryview) -> None:
        """Stores one serialized message as it is; log_time_ns is its receive time (also its
        publish_time, as rosbag2 writes when the sender's time is unknown)."""
        t = int(log_time_ns)
        self._add_message(self._ids[topic_name], t, data, t)
        self.counts[topic_name] += 1
        if t > self._last_ns:
            self._last_ns = t
        if t < self._first_ns:
            self._first_ns = t

    def flush(self) -> None:
        """Everything written so far reaches the disk, readable even if close() never runs."""
        if self._closed:
            return
        self._writer.flush()
        self._write_metadata(provisional=True)

    def _metadata(self, provisional: bool) -> dict:
        start = self._first_ns if self._last_ns >= 0 else 0
        duration = max(0, self._last_ns - start)
        total = sum(self.counts.values())
        return {
            "version": ROSBAG2_VERSION,
            "storage_identifier": "mcap",
            "relative_file_paths": [self._file_name],
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": total,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": name,
                        "type": c.topic.type_name,
                        "serialization_format": MessageEncoding.CDR,
                        "offered_qos_profiles": c.qos,
                        "type_description_hash": c.type_hash,
                    },
                    "message_count": self.counts[name],
                }
                for name, c in self._channels.items()
            ],
            "compression_format": "",
            "compression_mode": "",
            "files": [
                {
                    "path": self._file_name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": total,
                }
            ],
            "custom_data": {"q2p_provisional": "true"} if provisional else None,
            "ros_distro": "jazzy",
        }

    def _write_metadata(self, provisional: bool) -> None:
        text = _yaml_text({"rosbag2_bagfile_information": self._metadata(provisional)})
        tmp = self.path / "metadata.yaml.tmp"
        tmp.write_text(text, "utf8")
        tmp.replace(self.path / "metadata.yaml")

    def close(self) -> None:
        """Writes the MCAP summary (with the metadata record rosbag2 writes) and the final
        metadata.yaml."""
        if self._closed:
            return
        self._closed = True
        info = self._metadata(provisional=False)
        self._writer.add_metadata("rosbag2", {"serialized_metadata": _yaml_text(info).strip()})
        self._writer.finish()
        self._file.close()
        self._write_metadata(provisional=False)


@dataclass
class BagMessage:
    topic: str
    log_time_ns: int  # receive time, as recorded
    msg: object  # decoded message with the ROS message's field names


def _ends_with_footer(f) -> bool:
    """Whether the MCAP file was finished (a footer and the closing magic after the summary)."""
    size = f.seek(0, 2)
    f.seek(max(0, size - len(MCAP_MAGIC)))
    closed = size > len(MCAP_MAGIC) and f.read() == MCAP_MAGIC
    f.seek(0)
    return closed


def _messages(path: str | Path, topics: Iterable[str] | None):
    """(schema, channel, message) of every message of the topics, in recording order. A linear
    read, so a bag whose writer died (no summary) reads up to its last whole chunk: a cut chunk
    fails its CRC, a cut record its read, and what was cut is what the crash lost."""
    bag_dir = Path(path)
    with open(bag_dir / f"{bag_dir.name}.mcap", "rb") as f:
        finished = _ends_with_footer(f)
        reader = NonSeekingReader(f, validate_crcs=True)
        messages = reader.iter_messages(topics=set(topics) if topics is not None else None, log_time_order=False)
        if finished:
            yield from messages
            return
        try:
            yield from messages
        except (EndOfFile, CRCValidationError, struct.error):
            return


def read_bag(path: str | Path, topics: Iterable[str] | None = None) -> dict[str, list[BagMessage]]:
    """{topic: [BagMessage, ...] in recording order} for the given topics (default: all)."""
    decoders = DecoderFactory()
    out: dict[str, list[BagMessage]] = defaultdict(list)
    for schema, channel, message in _messages(path, topics):
        msg = decoders.decoder_for(channel.message_encoding, schema)(message.data)
        out[channel.topic].append(BagMessage(channel.topic, message.log_time, msg))
    return dict(out)


def read_raw(path: str | Path, topics: Iterable[str] | None = None) -> dict[str, list[tuple[int, bytes]]]:
    """{topic: [(log_time_ns, serialized CDR bytes), ...] in recording order}: for readers of the
    loop's own shapes (q2p_msgs_py.convert's *_from_bytes; report.load_run took 1.4-2.6x less
    time so than through read_bag's decoding of every field, and a failed run's report is due
    within 2 s of the failure)."""
    out: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
    for _schema, channel, message in _messages(path, topics):
        out[channel.topic].append((message.log_time, bytes(message.data)))
    return dict(out)


# Every q2p message begins with its time (std_msgs/Header.stamp, or Clock.clock) and CDR lays the
# fields out in order without framing, so decoding a message as a builtin_interfaces/Time reads its
# stamp without the rest (the decoder ignores what follows the fields it reads).
_TIME_SCHEMA = Schema(
    id=1, name="builtin_interfaces/msg/Time", encoding=SchemaEncoding.ROS2, data=b"int32 sec\nuint32 nanosec\n"
)


def read_stamps(path: str | Path, topics: Iterable[str]) -> dict[str, list[tuple[int, int]]]:
    """{topic: [(stamp_ns, log_time_ns), ...]} without decoding the messages' other fields."""
    stamp_of = DecoderFactory().decoder_for(MessageEncoding.CDR, _TIME_SCHEMA)
    out: dict[str, list[tuple[int, int]]] = defaultdict(list)
    for _, channel, message in _messages(path, topics):
        stamp = stamp_of(message.data)
        out[channel.topic].append((stamp.sec * 1_000_000_000 + stamp.nanosec, message.log_time))
    return dict(out)


def _metadata_topics(path: str | Path) -> list[dict]:
    """The topics of the bag's metadata.yaml (rosbag2's index, kept current by every flush)."""
    text = (Path(path) / "metadata.yaml").read_text("utf8")
    info = yaml.load(text, Loader=_Loader)["rosbag2_bagfile_information"]
    return info["topics_with_message_count"]


def bag_topic_counts(path: str | Path) -> dict[str, int]:
    """{topic: message count} from the bag's metadata (every recorded topic, zeros included)."""
    return {t["topic_metadata"]["name"]: int(t["message_count"]) for t in _metadata_topics(path)}


def bag_topic_types(path: str | Path) -> dict[str, str]:
    return {t["topic_metadata"]["name"]: t["topic_metadata"]["type"] for t in _metadata_topics(path)}
