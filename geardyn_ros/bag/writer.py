"""Writing rosbag2-compatible MCAP files with the ``mcap`` library.

Layout (what ``ros2 bag record -s mcap`` writes, so ROS tools read our bags): profile ``ros2``;
one ``ros2msg`` schema per type (full text with nested types); ``cdr`` channels whose
metadata holds ``offered_qos_profiles`` (rosbag2 YAML, metadata version 9) and
``topic_type_hash``; zstd or lz4 chunks; a ``rosbag2`` metadata record at the end.

Crash safety: every finished chunk is flushed to the operating system at once, and a chunk
is closed when it holds ``chunk_size`` bytes or spans ``chunk_duration`` of log time, so a
killed process loses at most the chunk in progress (``geardyn bag repair`` recovers the
rest). Times are integer nanoseconds.
"""

from __future__ import annotations

import dataclasses
from collections import defaultdict
from pathlib import Path

import yaml
from mcap.writer import CompressionType, Writer

from .. import __version__
from .schema import message_definition, normalise_type, type_hash

__all__ = ["COMPRESSIONS", "BagWriter", "QosSpec", "check_options"]

COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
LIBRARY = f"geardyn_ros {__version__} (mcap python)"
_UNSET_DURATION = {"sec": 0, "nsec": 0}  # RMW_DURATION_UNSPECIFIED


def check_options(path: str | Path, *, compression: str = "zstd", chunk_size: int = 1 << 20,
                  chunk_duration: float = 1.0, split_size: int | None = None,
                  split_duration: float | None = None, metadata: dict | None = None) -> None:  # fmt: skip
    """Raise ValueError, naming the option, its value and what is allowed, for options of
    :class:`BagWriter` that it would refuse (the file is not touched)."""
    if compression not in COMPRESSIONS:
        raise ValueError(f"compression = {compression!r} is not allowed; allowed: {', '.join(COMPRESSIONS)}")
    for name, value, low in (
        ("chunk_size", chunk_size, 1024),
        ("chunk_duration", chunk_duration, 1e-3),
        ("split_size", split_size, 64 * 1024),
        ("split_duration", split_duration, 1e-3),
    ):
        if value is not None and not value >= low:
            raise ValueError(f"{name} = {value!r} is not allowed; allowed: >= {low}")
    path = Path(path)
    if path.suffix != ".mcap":
        raise ValueError(f"bag path {str(path)!r} must end in .mcap")
    if not path.parent.is_dir():
        raise ValueError(f"bag path {str(path)!r}: directory {str(path.parent)!r} does not exist")


@dataclasses.dataclass(frozen=True)
class QosSpec:
    """The QoS policies a publisher offered (those that decide compatibility, plus history)."""

    reliability: str = "reliable"  # reliable | best_effort
    durability: str = "volatile"  # volatile | transient_local
    history: str = "keep_last"  # keep_last | keep_all
    depth: int = 10

    def to_yaml(self) -> str:
        """rosbag2's ``offered_qos_profiles`` text (metadata version 9: policy names)."""
        profile = {
            "history": self.history,
            "depth": self.depth,
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": dict(_UNSET_DURATION),
            "lifespan": dict(_UNSET_DURATION),
            "liveliness": "automatic",
            "liveliness_lease_duration": dict(_UNSET_DURATION),
            "avoid_ros_namespace_conventions": False,
        }
        return yaml.safe_dump([profile], sort_keys=False).strip()

    @classmethod
    def from_yaml(cls, text: str) -> QosSpec | None:
        """The first profile of an ``offered_qos_profiles`` text (version 9 names or the
        integer enums of older rosbag2); None if there is none or it cannot be read."""
        try:
            profiles = yaml.safe_load(text) if text else None
        except yaml.YAMLError:
            return None
        if not profiles or not isinstance(profiles, list) or not isinstance(profiles[0], dict):
            return None
        p = profiles[0]
        enums = {
            "history": {1: "keep_last", 2: "keep_all"},
            "reliability": {1: "reliable", 2: "best_effort"},
            "durability": {1: "transient_local", 2: "volatile"},
        }
        out = {}
        for key, table in enums.items():
            value = p.get(key)
            value = table.get(value, value) if isinstance(value, int) else value
            if value in table.values():
                out[key] = value
        depth = p.get("depth")
        if isinstance(depth, int) and depth > 0:
            out["depth"] = depth
        return cls(**out)


@dataclasses.dataclass
class _Topic:
    name: str
    type_name: str
    qos: QosSpec
    count: int = 0
    first_ns: int | None = None
    last_ns: int | None = None


class BagWriter:
    """One bag: an MCAP file, or a numbered series of them when split by size or duration.

    Parameters
    ----------
    path : the file (``run.mcap``); when splitting, the parts are ``run_0.mcap``, ``run_1.mcap`` ...
    compression : ``zstd``, ``lz4`` or ``none``
    chunk_size : bytes of (uncompressed) messages per chunk
    chunk_duration : longest log-time span of a chunk [s]
    split_size : start a new file once the current one holds this many bytes (None: never)
    split_duration : start a new file after this much log time [s] (None: never)
    metadata : named string maps written at the start of every file (how the bag was made)
    """

    def __init__(
        self,
        path: str | Path,
        *,
        compression: str = "zstd",
        chunk_size: int = 1 << 20,
        chunk_duration: float = 1.0,
        split_size: int | None = None,
        split_duration: float | None = None,
        metadata: dict[str, dict[str, str]] | None = None,
    ) -> None:
        check_options(path, compression=compression, chunk_size=chunk_size, chunk_duration=chunk_duration,
                      split_size=split_size, split_duration=split_duration)  # fmt: skip
        self.path = Path(path)
        self.compression = compression
        self.chunk_size = int(chunk_size)
        self.chunk_ns = round(chunk_duration * 1e9)
        self.split_size = split_size
        self.split_ns = round(split_duration * 1e9) if split_duration else None
        self.metadata = dict(metadata or {})
        self.topics: dict[str, _Topic] = {}
        self.paths: list[Path] = []
        self._closed = False
        self._open_file()

    # ---- files -------------------------------------------------------------------------------
    def _part_path(self) -> Path:
        split = self.split_size is not None or self.split_ns is not None
        return self.part_path(self.path, len(self.paths), split=split)

    @staticmethod
    def part_path(path: Path, index: int, *, split: bool) -> Path:
        """File ``index`` of the bag ``path`` (``run.mcap``; split: ``run_0.mcap``, ``run_1.mcap`` ...)."""
        return path.with_name(f"{path.stem}_{index}{path.suffix}") if split else path

    def _open_file(self) -> None:
        path = self._part_path()
        self._stream = open(path, "wb")  # noqa: SIM115 - closed in _close_file
        self.paths.append(path)
        # chunks are closed here (size and time limits), never by the library on its own
        self._writer = Writer(self._stream, chunk_size=1 << 62, compression=COMPRESSIONS[self.compression])
        self._writer.start(profile="ros2", library=LIBRARY)
        for name, data in self.metadata.items():
            self._writer.add_metadata(name, data)
        self._stream.flush()
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._file_counts: dict[str, int] = defaultdict(int)
        self._file_first_ns: int | None = None
        self._file_last_ns: int | None = None
        self._chunk_bytes = 0
        self._chunk_first_ns: int | None = None
        for topic in self.topics.values():
            self._register(topic)

    def _register(self, topic: _Topic) -> None:
        if topic.type_name not in self._schemas:
            text = message_definition(topic.type_name)
            self._schemas[topic.type_name] = self._writer.register_schema(
                name=topic.type_name, encoding="ros2msg", data=text.encode()
            )
        self._channels[topic.name] = self._writer.register_channel(
            topic=topic.name,
            message_encoding="cdr",
            schema_id=self._schemas[topic.type_name],
            metadata={
                "offered_qos_profiles": topic.qos.to_yaml(),
                "topic_type_hash": type_hash(topic.type_name),
            },
        )

    def _close_file(self) -> None:
        self._writer.add_metadata("rosbag2", {"serialized_metadata": self._rosbag2_metadata()})
        self._writer.finish()
        self._stream.close()

    def _rosbag2_metadata(self) -> str:
        first = self._file_first_ns or 0
        duration = (self._file_last_ns or first) - first
        info = {
            "version": 9,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": first},
            "message_count": sum(self._file_counts.values()),
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.name,
                        "type": t.type_name,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": yaml.safe_load(t.qos.to_yaml()),
                        "type_description_hash": type_hash(t.type_name),
                    },
                    "message_count": self._file_counts[t.name],
                }
                for t in self.topics.values()
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.paths[-1].name],
            "files": [
                {
                    "path": self.paths[-1].name,
                    "starting_time": {"nanoseconds_since_epoch": first},
                    "duration": {"nanoseconds": duration},
                    "message_count": sum(self._file_counts.values()),
                }
            ],
            "custom_data": {"writer": LIBRARY},
            "ros_distro": "kilted",
        }
        return yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False)

    # ---- writing -----------------------------------------------------------------------------
    def add_topic(self, name: str, type_name: str, qos: QosSpec | None = None) -> None:
        """Declare a topic (fully qualified name, ``pkg/msg/Type``) before writing to it."""
        if name in self.topics:
            return
        topic = _Topic(name, normalise_type(type_name), qos or QosSpec())
        self.topics[name] = topic
        self._register(topic)

    def write(self, topic: str, log_time_ns: int, data: bytes, publish_time_ns: int | None = None) -> None:
        """One serialised (CDR) message; ``log_time_ns`` must not decrease by more than a chunk."""
        t = self.topics.get(topic)
        if t is None:
            raise KeyError(f"topic {topic!r} was not declared with add_topic")
        if self._closed:
            raise RuntimeError("the bag is closed")
        if self._file_first_ns is not None and (
            (self.split_size is not None and self._stream.tell() >= self.split_size)
            or (self.split_ns is not None and log_time_ns - self._file_first_ns >= self.split_ns)
        ):
            self._close_file()
            self._open_file()
        t.count += 1
        t.first_ns = log_time_ns if t.first_ns is None else t.first_ns
        t.last_ns = log_time_ns
        self._file_counts[topic] += 1
        if self._file_first_ns is None:
            self._file_first_ns = log_time_ns
        self._file_last_ns = log_time_ns
        if self._chunk_first_ns is None:
            self._chunk_first_ns = log_time_ns
        self._writer.add_message(
            channel_id=self._channels[topic],
            log_time=log_time_ns,
            data=data,
            publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
            sequence=t.count,
        )
        self._chunk_bytes += len(data) + 31  # + the message record's header
        if self._chunk_bytes >= self.chunk_size or log_time_ns - self._chunk_first_ns >= self.chunk_ns:
            self.flush()

    def write_many(self, items: list[tuple[str, int, bytes]]) -> None:
        """``(topic, log_time_ns, CDR bytes)`` messages, in order."""
        for topic, t_ns, data in items:
            self.write(topic, t_ns, data)

    def flush(self) -> None:
        """Close the chunk in progress and hand everything to the operating system."""
        self._writer.flush()
        self._chunk_bytes = 0
        self._chunk_first_ns = None

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record in the current file only (e.g. a run's history, at the end)."""
        self._writer.add_metadata(name, data)

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    def close(self) -> None:
        """Finish the file: last chunk, summary and index. Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        self._close_file()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
