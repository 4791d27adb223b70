"""Reading MCAP bags (ours, rosbag2's, anybody's with ``cdr`` messages), checking them, and
repairing files cut short.

A bag is one ``.mcap`` file, several (the parts of a split recording), or a rosbag2 directory
(``metadata.yaml`` and its files). A finished file is read through its index. A file without
a summary (a recording killed hard, a file cut in transfer) is walked record by record: every
complete, intact chunk is readable, nothing past the first damaged byte is trusted, and the
error says exactly that. The walk always advances, so no input can make it hang.
"""

from __future__ import annotations

import dataclasses
import heapq
import io
import json
import mmap
import struct
from collections.abc import Iterable, Iterator
from pathlib import Path

import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, MessageIndex, Metadata, Schema
from mcap.stream_reader import MAGIC_SIZE, breakup_chunk
from mcap.writer import Writer

from .writer import COMPRESSIONS, LIBRARY, QosSpec

__all__ = ["Bag", "BagError", "BagInfo", "BagMessage", "ScanResult", "TopicInfo", "repair", "scan_file"]

MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEADER = 9  # opcode u8 + length u64


class BagError(Exception):
    """A bag that cannot be read as asked; the message says what is wrong and what is readable."""


@dataclasses.dataclass(frozen=True)
class BagMessage:
    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


@dataclasses.dataclass
class TopicInfo:
    name: str
    type_name: str
    count: int = 0
    first_ns: int | None = None
    last_ns: int | None = None
    qos: QosSpec | None = None
    type_hash: str = ""
    burst: int = 1  # messages sharing the first log time (published together, e.g. per block)

    @property
    def rate_hz(self) -> float:
        """Mean message rate [Hz]. Messages published in bursts of ``burst`` at one log time
        (the decimated topics above the block rate, e.g. ten per 10 ms block at 1 kHz) count as
        ``burst`` per burst interval."""
        if self.count < 2 or self.first_ns is None or self.last_ns == self.first_ns:
            return 0.0
        span = (self.last_ns - self.first_ns) * 1e-9
        groups = self.count / max(self.burst, 1)
        if groups < 2:
            return (self.count - 1) / span
        return self.count / (span + span / (groups - 1))


@dataclasses.dataclass
class ScanResult:
    """What a record-by-record walk of one file found."""

    path: Path
    size: int
    finalised: bool  # summary and footer present
    good_bytes: int  # bytes up to the end of the last complete record
    chunks: int  # complete, intact chunks
    bad_chunks: list[str]
    error: str | None  # what stopped the walk (None: reached the footer)
    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    metadata: list[Metadata]
    messages: int
    first_ns: int | None
    last_ns: int | None
    compression: set[str]
    log_times: dict[int, list[int]] = dataclasses.field(default_factory=dict)  # channel id -> log times

    @property
    def damaged(self) -> bool:
        return bool(self.error or self.bad_chunks)

    def describe(self) -> str:
        span = (
            f", log time {self.first_ns * 1e-9:.6f} to {self.last_ns * 1e-9:.6f} s"
            if self.first_ns is not None
            else ""
        )
        what = "; ".join(x for x in [self.error, *self.bad_chunks] if x)
        return (
            f"{self.path}: {what}. Readable: {self.chunks} complete chunks, {self.messages} messages"
            f"{span} ({self.good_bytes} of {self.size} bytes)."
        )


def _walk(path: Path, on_chunk=None) -> ScanResult:
    """Walk the records of one file; ``on_chunk(records)`` gets each intact chunk's records."""
    res = ScanResult(path, path.stat().st_size, False, 0, 0, [], None, {}, {}, [], 0, None, None, set())
    with open(path, "rb") as f:
        if res.size == 0:
            res.error = "the file is empty"
            return res
        buf = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        try:
            if buf[: len(MAGIC)] != MAGIC:
                res.error = "not an MCAP file (no MCAP magic at the start)"
                return res
            pos = res.good_bytes = len(MAGIC)
            while True:
                if pos + _RECORD_HEADER > res.size:
                    res.error = f"cut off at byte {res.size} (no summary or index: the file was not finished)"
                    return res
                opcode, length = struct.unpack_from("<BQ", buf, pos)
                end = pos + _RECORD_HEADER + length
                if end > res.size:
                    res.error = (
                        f"cut off at byte {res.size} inside a record that starts at byte {pos} "
                        f"(no summary or index: the file was not finished)"
                    )
                    return res
                body = ReadDataStream(io.BytesIO(buf[pos + _RECORD_HEADER : end]))
                try:
                    record = _read(opcode, body, length)
                except (McapError, struct.error, UnicodeDecodeError, ValueError) as err:
                    res.error = f"unreadable record (opcode {opcode:#04x}) at byte {pos}: {err}"
                    return res
                if isinstance(record, Chunk):
                    try:
                        inner = breakup_chunk(record, validate_crc=True)
                    except Exception as err:  # corrupt compressed data or CRC: skip the chunk
                        res.bad_chunks.append(f"chunk at byte {pos} is corrupt ({err}); skipped")
                        inner = None
                    if inner is not None:
                        res.chunks += 1
                        res.compression.add(record.compression or "none")
                        _note(res, inner)
                        if on_chunk is not None:
                            on_chunk(inner)
                elif isinstance(record, Metadata):
                    res.metadata.append(record)
                elif isinstance(record, Schema | Channel | Message):
                    _note(res, [record])
                    if on_chunk is not None:
                        on_chunk([record])
                pos = res.good_bytes = end
                if isinstance(record, DataEnd):
                    break
        finally:
            buf.close()
    with open(path, "rb") as f:
        f.seek(max(0, res.size - len(MAGIC)))
        tail_ok = res.size >= 2 * len(MAGIC) and f.read() == MAGIC
    res.finalised = tail_ok
    if not tail_ok:
        res.error = f"the summary after byte {res.good_bytes} is incomplete (the file was cut off)"
    return res


_READERS = {
    Opcode.CHUNK: Chunk,
    Opcode.SCHEMA: Schema,
    Opcode.CHANNEL: Channel,
    Opcode.METADATA: Metadata,
    Opcode.DATA_END: DataEnd,
    Opcode.FOOTER: Footer,
}


def _read(opcode: int, body: ReadDataStream, length: int):
    if opcode == Opcode.MESSAGE:
        return Message.read(body, length)
    cls = _READERS.get(opcode)
    return cls.read(body) if cls is not None else None  # indexes etc. are not needed here


def _note(res: ScanResult, records) -> None:
    for r in records:
        if isinstance(r, Schema):
            res.schemas[r.id] = r
        elif isinstance(r, Channel):
            res.channels[r.id] = r
        elif isinstance(r, Message):
            res.messages += 1
            res.log_times.setdefault(r.channel_id, []).append(r.log_time)
            res.first_ns = r.log_time if res.first_ns is None else min(res.first_ns, r.log_time)
            res.last_ns = r.log_time if res.last_ns is None else max(res.last_ns, r.log_time)


def scan_file(path: str | Path) -> ScanResult:
    """Check one MCAP file record by record (no index needed)."""
    return _walk(Path(path))


def _bag_files(paths: Iterable[str | Path]) -> list[Path]:
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            meta = p / "metadata.yaml"
            if meta.is_file():  # a rosbag2 directory
                try:
                    info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
                    names = info.get("relative_file_paths") or []
                except (yaml.YAMLError, KeyError, TypeError) as err:
                    raise BagError(f"{meta}: not a rosbag2 metadata file ({err})") from None
                if info.get("storage_identifier", "mcap") != "mcap":
                    raise BagError(
                        f"{p}: storage {info.get('storage_identifier')!r} is not supported (only mcap)"
                    )
                found = [p / n for n in names]
            else:
                found = sorted(p.glob("*.mcap"))
            if not found:
                raise BagError(f"{p}: no .mcap files in this directory")
            files += found
        elif p.is_file():
            files.append(p)
        else:
            raise BagError(f"{p}: no such file or directory")
    for f in files:
        if not f.is_file():
            raise BagError(f"{f}: no such file (listed by the bag's metadata.yaml)")
    return files


@dataclasses.dataclass
class BagInfo:
    files: list[str]
    size_bytes: int
    message_count: int
    start_ns: int | None
    end_ns: int | None
    topics: dict[str, TopicInfo]
    chunks: int
    compression: list[str]
    profile: str
    library: str
    metadata: dict[str, dict[str, str]]
    damage: list[str]

    @property
    def duration_s(self) -> float:
        return 0.0 if self.start_ns is None else (self.end_ns - self.start_ns) * 1e-9

    def geardyn(self) -> dict | None:
        """The run description geardyn embeds (configuration, settings, seed, version)."""
        meta = self.metadata.get("geardyn")
        if not meta:
            return None
        out = {k: (json.loads(v) if k in _JSON_KEYS else v) for k, v in meta.items()}
        history = self.metadata.get("geardyn.operating_points")
        if history:
            out["operating_points"] = json.loads(history["history"])
            out["operating_points_truncated"] = history.get("truncated") == "true"
        return out

    def to_json(self) -> dict:
        return {
            "files": self.files,
            "size_bytes": self.size_bytes,
            "message_count": self.message_count,
            "start_s": None if self.start_ns is None else self.start_ns * 1e-9,
            "end_s": None if self.end_ns is None else self.end_ns * 1e-9,
            "duration_s": self.duration_s,
            "chunks": self.chunks,
            "compression": self.compression,
            "profile": self.profile,
            "library": self.library,
            "topics": [
                {
                    "name": t.name,
                    "type": t.type_name,
                    "count": t.count,
                    "rate_hz": t.rate_hz,
                    "qos": None if t.qos is None else dataclasses.asdict(t.qos),
                    "type_hash": t.type_hash,
                }
                for t in self.topics.values()
            ],
            "geardyn": self.geardyn(),
            "metadata_records": sorted(self.metadata),
            "damage": self.damage,
        }


_JSON_KEYS = ("configuration", "settings", "operating_point", "faults")


class Bag:
    """A bag to read. Raises :class:`BagError` for a damaged file unless ``allow_damaged``,
    in which case only its complete, intact chunks are read."""

    def __init__(self, paths: str | Path | Iterable[str | Path], *, allow_damaged: bool = False) -> None:
        if isinstance(paths, str | Path):
            paths = [paths]
        self.files = _bag_files(paths)
        self.allow_damaged = allow_damaged
        self._scans: dict[Path, ScanResult] = {}
        for f in self.files:
            if not _finished(f):
                scan = scan_file(f)
                if not allow_damaged:
                    raise BagError(
                        f"{scan.describe()} Run `geardyn bag repair {f}` to rewrite the readable part "
                        "with an index."
                    )
                self._scans[f] = scan
        self._info: BagInfo | None = None

    # ---- summary -----------------------------------------------------------------------------
    def info(self) -> BagInfo:
        if self._info is None:
            self._info = self._make_info()
        return self._info

    def _make_info(self) -> BagInfo:
        topics: dict[str, TopicInfo] = {}
        metadata: dict[str, dict[str, str]] = {}
        damage: list[str] = []
        size = chunks = 0
        compression: set[str] = set()
        profile = library = ""
        for f in self.files:
            size += f.stat().st_size
            if f in self._scans:
                scan = self._scans[f]
                damage.append(scan.describe())
                chunks += scan.chunks
                compression |= scan.compression
                channels, schemas = scan.channels, scan.schemas
                stats = {cid: (len(ts), min(ts), max(ts), ts.count(min(ts)))
                         for cid, ts in scan.log_times.items()}  # fmt: skip
                for m in scan.metadata:
                    metadata[m.name] = dict(m.metadata)
                header = _header(f)
            else:
                with open(f, "rb") as fh:
                    reader = make_reader(fh)
                    header = reader.get_header()
                    summary = reader.get_summary()
                    if summary is None:
                        raise BagError(f"{f}: the file has no summary section; run `geardyn bag repair {f}`")
                    channels, schemas = summary.channels, summary.schemas
                    st = summary.statistics
                    chunks += len(summary.chunk_indexes)
                    compression |= {c.compression or "none" for c in summary.chunk_indexes}
                    stats = {
                        cid: (n, *_channel_span(fh, summary.chunk_indexes, cid))
                        for cid, n in (st.channel_message_counts if st else {}).items()
                    }
                    for m in reader.iter_metadata():
                        metadata[m.name] = dict(m.metadata)
            profile, library = header.profile, header.library
            for cid, ch in channels.items():
                schema = schemas.get(ch.schema_id)
                t = topics.get(ch.topic)
                if t is None:
                    t = topics[ch.topic] = TopicInfo(
                        ch.topic,
                        schema.name if schema else "",
                        qos=QosSpec.from_yaml(ch.metadata.get("offered_qos_profiles", "")),
                        type_hash=ch.metadata.get("topic_type_hash", ""),
                    )
                n, lo, hi, burst = stats.get(cid, (0, None, None, 1))
                if t.first_ns is None:
                    t.burst = burst
                t.count += n
                if lo is not None:
                    t.first_ns = lo if t.first_ns is None else min(t.first_ns, lo)
                    t.last_ns = hi if t.last_ns is None else max(t.last_ns, hi)
        firsts = [t.first_ns for t in topics.values() if t.first_ns is not None]
        lasts = [t.last_ns for t in topics.values() if t.last_ns is not None]
        return BagInfo(
            files=[str(f) for f in self.files],
            size_bytes=size,
            message_count=sum(t.count for t in topics.values()),
            start_ns=min(firsts) if firsts else None,
            end_ns=max(lasts) if lasts else None,
            topics=dict(sorted(topics.items())),
            chunks=chunks,
            compression=sorted(compression),
            profile=profile,
            library=library,
            metadata=metadata,
            damage=damage,
        )

    # ---- messages ----------------------------------------------------------------------------
    def _iter_scanned(self, f: Path, fn) -> None:
        channels: dict[int, Channel] = {}

        def on_chunk(records) -> None:
            for r in records:
                if isinstance(r, Channel):
                    channels[r.id] = r
                elif isinstance(r, Message):
                    fn(r, channels.get(r.channel_id))

        _walk(f, on_chunk)

    def _file_messages(self, f: Path, topics: set[str] | None, start_ns, end_ns) -> Iterator[BagMessage]:
        if f in self._scans:
            scan = self._scans[f]
            msgs: list[BagMessage] = []

            def keep(m: Message, ch: Channel | None) -> None:
                if ch is None or (topics is not None and ch.topic not in topics):
                    return
                if (start_ns is not None and m.log_time < start_ns) or (
                    end_ns is not None and m.log_time >= end_ns
                ):
                    return
                schema = scan.schemas.get(ch.schema_id)
                msgs.append(
                    BagMessage(ch.topic, schema.name if schema else "", m.log_time, m.publish_time, m.data)
                )

            self._iter_scanned(f, keep)
            msgs.sort(key=lambda m: m.log_time_ns)
            yield from msgs
            return
        with open(f, "rb") as fh:
            reader = make_reader(fh, validate_crcs=True)
            try:
                for schema, channel, message in reader.iter_messages(
                    topics=None if topics is None else sorted(topics),
                    start_time=start_ns,
                    end_time=end_ns,
                    log_time_order=True,
                ):
                    yield BagMessage(
                        channel.topic,
                        schema.name if schema else "",
                        message.log_time,
                        message.publish_time,
                        message.data,
                    )
            except (McapError, struct.error, ValueError, OSError) as err:
                raise BagError(
                    f"{f}: a chunk could not be read ({err}); "
                    f"`geardyn bag repair {f}` keeps the intact chunks"
                ) from None
            except Exception as err:  # zstd / lz4 errors have no common base class
                raise BagError(f"{f}: a chunk could not be decompressed ({err!r})") from None

    def messages(
        self,
        topics: Iterable[str] | None = None,
        *,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[BagMessage]:
        """Messages in log-time order across all files; ``end_ns`` is exclusive."""
        wanted = None if topics is None else set(topics)
        streams = [self._file_messages(f, wanted, start_ns, end_ns) for f in self.files]
        yield from heapq.merge(*streams, key=lambda m: m.log_time_ns)


def _channel_span(fh, chunk_indexes, channel_id: int) -> tuple[int | None, int | None, int]:
    """First and last log time of a channel, and how many messages share the first, from
    the message indexes of its first and last chunks (no decompression)."""
    idx = sorted(
        (c for c in chunk_indexes if channel_id in c.message_index_offsets),
        key=lambda c: c.message_start_time,
    )
    if not idx:
        return None, None, 1
    times = []
    for c in {id(idx[0]): idx[0], id(idx[-1]): idx[-1]}.values():
        fh.seek(c.message_index_offsets[channel_id])
        head = fh.read(_RECORD_HEADER)
        opcode, length = struct.unpack("<BQ", head)
        if opcode != Opcode.MESSAGE_INDEX:
            return idx[0].message_start_time, idx[-1].message_end_time, 1
        entry = MessageIndex.read(ReadDataStream(io.BytesIO(fh.read(length))))
        times.append([t for t, _ in entry.records])
    flat = [t for ts in times for t in ts]
    if not flat:
        return idx[0].message_start_time, idx[-1].message_end_time, 1
    first = min(times[0])
    return min(flat), max(flat), times[0].count(first)


def _finished(path: Path) -> bool:
    """Ends in the footer and magic, with a summary the library can open."""
    size = path.stat().st_size
    if size < 2 * MAGIC_SIZE + _RECORD_HEADER:
        return False
    with open(path, "rb") as f:
        if f.read(len(MAGIC)) != MAGIC:
            return False
        f.seek(-len(MAGIC), io.SEEK_END)
        if f.read() != MAGIC:
            return False
        f.seek(0)
        try:
            return make_reader(f).get_summary() is not None
        except (McapError, struct.error, ValueError):
            return False


def _header(path: Path) -> Header:
    """A file's header record (empty profile and library if the file is too damaged to say)."""
    unknown = Header(profile="", library="")
    with open(path, "rb") as f:
        head = f.read(len(MAGIC) + _RECORD_HEADER)
        if len(head) < len(MAGIC) + _RECORD_HEADER or head[: len(MAGIC)] != MAGIC:
            return unknown
        opcode, length = struct.unpack_from("<BQ", head, len(MAGIC))
        if opcode != Opcode.HEADER or length > 1 << 20:
            return unknown
        try:
            return Header.read(ReadDataStream(io.BytesIO(f.read(length))))
        except (McapError, struct.error, UnicodeDecodeError):
            return unknown


def repair(src: str | Path, dst: str | Path, *, compression: str = "zstd") -> ScanResult:
    """Rewrite the intact chunks (and metadata) of ``src`` into a finished, indexed ``dst``."""
    src, dst = Path(src), Path(dst)
    if src.resolve() == dst.resolve():
        raise BagError(f"{dst}: the repaired file must not overwrite its source")
    if compression not in COMPRESSIONS:
        raise ValueError(f"compression = {compression!r} is not allowed; allowed: {', '.join(COMPRESSIONS)}")
    profile = _header(src).profile
    out = open(dst, "wb")  # noqa: SIM115
    writer = Writer(out, compression=COMPRESSIONS[compression])
    writer.start(profile=profile, library=f"{LIBRARY}, repaired from {src.name}")
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    pending_schemas: dict[int, Schema] = {}

    def on_chunk(records) -> None:
        for r in records:
            if isinstance(r, Schema):
                pending_schemas[r.id] = r
            elif isinstance(r, Channel) and r.id not in channel_ids:
                if r.schema_id and r.schema_id not in schema_ids and r.schema_id in pending_schemas:
                    s = pending_schemas[r.schema_id]
                    schema_ids[r.schema_id] = writer.register_schema(s.name, s.encoding, s.data)
                channel_ids[r.id] = writer.register_channel(
                    r.topic, r.message_encoding, schema_ids.get(r.schema_id, 0), dict(r.metadata)
                )
            elif isinstance(r, Message) and r.channel_id in channel_ids:
                writer.add_message(channel_ids[r.channel_id], r.log_time, r.data, r.publish_time, r.sequence)

    try:
        scan = _walk(src, on_chunk)
        for m in scan.metadata:
            writer.add_metadata(m.name, dict(m.metadata))
        writer.finish()
    finally:
        out.close()
    return scan
