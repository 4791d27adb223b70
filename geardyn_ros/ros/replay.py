"""``geardyn replay``: republish a bag's topics through the ROS graph with their recorded timing.

Messages go out in log-time order; message k is published at ``wall0 + (t_k - t_first) / rate``.
A reader thread decompresses ahead so that chunk reads never delay a due message. The
recorded bytes are published as they are, unless stamps are shifted to now (``--stamps now``):
then every ``builtin_interfaces/Time`` field in the message (headers, pulse times ...) is moved
by the same offset. Types not installed here are skipped with a warning naming them.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import queue
import signal
import sys
import threading
import time

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock

from ..bag import Bag, BagError, QosSpec
from ..bag.schema import type_hash
from . import messages as conv
from .outputs import message_class

__all__ = ["ReplayOptions", "Replayer", "add_arguments", "run", "shift_times"]

_TIME = "builtin_interfaces/Time"
_END = object()
_PRIME = 20000  # messages read ahead before the clock starts (or the whole bag)
_AHEAD = 40000  # at most this many messages read ahead
_SPIN = 3e-4  # [s] of busy waiting before a message is due


@dataclasses.dataclass
class ReplayOptions:
    rate: float = 1.0
    loop: bool = False
    start_offset: float = 0.0  # [s] from the first message
    duration: float | None = None  # [s] of bag time (None: to the end)
    topics: list[str] | None = None  # only these (None: all)
    exclude: list[str] = dataclasses.field(default_factory=list)
    remap: dict[str, str] = dataclasses.field(default_factory=dict)
    clock_hz: float | None = None  # publish /clock from the bag time at this rate
    stamps: str = "keep"  # keep | now
    wait_for_subscribers: int = 0
    allow_damaged: bool = False

    def check(self) -> None:
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise ValueError(f"--rate {self.rate!r}: allowed: a positive number")
        if not (math.isfinite(self.start_offset) and self.start_offset >= 0):
            raise ValueError(f"--start-offset {self.start_offset!r}: allowed: >= 0 s")
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"--duration {self.duration!r}: allowed: > 0 s")
        if self.clock_hz is not None and not (math.isfinite(self.clock_hz) and 0 < self.clock_hz <= 10000):
            raise ValueError(f"--clock {self.clock_hz!r}: allowed: 0 < rate <= 10000 Hz")
        if self.stamps not in ("keep", "now"):
            raise ValueError(f"--stamps {self.stamps!r}: allowed: keep or now")


def _base(field_type: str) -> tuple[str, bool]:
    """The element type of a field type string, and whether it is a sequence/array."""
    t, many = field_type, False
    if t.startswith("sequence<"):
        t, many = t[len("sequence<") : -1].split(",")[0].strip(), True
    if t.endswith("]"):
        t, many = t[: t.index("[")], True
    return t, many


def _has_time(cls, _seen=None) -> bool:
    _seen = _seen or set()
    for ftype in cls.get_fields_and_field_types().values():
        base, _ = _base(ftype)
        if base == _TIME:
            return True
        if "/" in base and base not in _seen:
            _seen.add(base)
            if _has_time(message_class(base), _seen):
                return True
    return False


def shift_times(msg, offset_ns: int) -> None:
    """Move every builtin_interfaces/Time inside ``msg`` (in place) by ``offset_ns``."""
    for name, ftype in msg.get_fields_and_field_types().items():
        base, many = _base(ftype)
        if base == _TIME:
            value = getattr(msg, name)
            if many:
                setattr(msg, name, [_shifted(x, offset_ns) for x in value])
            else:
                setattr(msg, name, _shifted(value, offset_ns))
        elif "/" in base:
            value = getattr(msg, name)
            for item in value if many else [value]:
                shift_times(item, offset_ns)


def _shifted(t, offset_ns: int):
    return conv.time_msg(max(0, t.sec * 1_000_000_000 + t.nanosec + offset_ns))


def _installed_hash(type_name: str) -> str:
    """The RIHS01 hash of the installed definition of ``type_name``, or "" if it is not known."""
    try:
        return type_hash(type_name)
    except (LookupError, OSError, ValueError):
        return ""


def _qos(spec: QosSpec | None) -> QoSProfile:
    spec = spec or QosSpec()
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if spec.history == "keep_all" else HistoryPolicy.KEEP_LAST,
        depth=max(spec.depth, 100),  # a deeper publisher queue never breaks compatibility
        reliability=ReliabilityPolicy.BEST_EFFORT
        if spec.reliability == "best_effort"
        else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL
        if spec.durability == "transient_local"
        else DurabilityPolicy.VOLATILE,
    )


class Replayer(Node):
    """A node that republishes one bag."""

    def __init__(self, bag: Bag, options: ReplayOptions, **kwargs) -> None:
        super().__init__("geardyn_replay", **kwargs)
        options.check()
        self.bag, self.o = bag, options
        info = bag.info()
        if info.start_ns is None:
            raise BagError(f"{', '.join(info.files)}: the bag holds no messages")
        names = list(info.topics)
        unknown = [
            t for t in [*(options.topics or []), *options.exclude, *options.remap] if t not in info.topics
        ]
        if unknown:
            raise BagError(f"topic(s) {', '.join(unknown)} not in the bag; it has: {', '.join(names)}")
        wanted = [t for t in (options.topics or names) if t not in options.exclude]
        self.pubs: dict[str, object] = {}
        self.classes: dict[str, type] = {}
        self.skipped: dict[str, str] = {}
        for topic in wanted:
            t = info.topics[topic]
            try:
                cls = message_class(t.type_name)
            except (ImportError, AttributeError, ValueError):
                self.skipped[topic] = t.type_name
                self.get_logger().warning(
                    f"skipping {topic}: type {t.type_name or '(none)'} is not installed here"
                )
                continue
            installed = _installed_hash(t.type_name)
            if t.type_hash and installed and t.type_hash != installed:
                # the bag's bytes are of another definition of the type: subscribers could not read them
                self.skipped[topic] = t.type_name
                self.get_logger().warning(
                    f"skipping {topic}: recorded as {t.type_name} of another definition (type hash "
                    f"{t.type_hash} in the bag, {installed} installed here)"
                )
                continue
            self.classes[topic] = cls
            self.pubs[topic] = self.create_publisher(cls, options.remap.get(topic, topic), _qos(t.qos))
        if not self.pubs:
            raise BagError(
                "nothing to replay: "
                + (", ".join(f"{k} ({v})" for k, v in self.skipped.items()) or "no topics")
            )
        self.shift = (
            {tp: _has_time(cls) for tp, cls in self.classes.items()} if options.stamps == "now" else {}
        )
        self.pub_clock = self.create_publisher(Clock, "/clock", 10) if options.clock_hz else None
        self.start_ns = info.start_ns + round(options.start_offset * 1e9)
        self.end_ns = None if options.duration is None else self.start_ns + round(options.duration * 1e9)
        if self.start_ns > info.end_ns:
            raise BagError(
                f"--start-offset {options.start_offset} s is past the bag's end ({info.duration_s:.3f} s)"
            )
        self.published = 0
        self.late_ms: list[float] = []

    def drain(self, timeout: float = 2.0) -> None:
        """Wait (a bounded time) until reliable subscribers have acknowledged everything, so
        the last messages are not lost when the process ends right after publishing them."""
        deadline = time.monotonic() + timeout
        for pub in self.pubs.values():
            left = deadline - time.monotonic()
            if left <= 0:
                return
            pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))

    def matched(self) -> int:
        return sum(p.get_subscription_count() for p in self.pubs.values())

    def _read_ahead(self, out: queue.Queue, stop: threading.Event) -> None:
        try:
            for m in self.bag.messages(self.pubs, start_ns=self.start_ns, end_ns=self.end_ns):
                while not stop.is_set():
                    try:
                        out.put(m, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            out.put(_END)
        except BaseException as err:  # handed to the player, which raises it
            out.put(err)

    def play(self, stop: threading.Event) -> None:
        """Replay once, or until ``stop`` when looping."""
        while not stop.is_set() and self.matched() < self.o.wait_for_subscribers:
            time.sleep(0.01)
        first = True
        while first or (self.o.loop and not stop.is_set()):
            first = False
            self._play_once(stop)

    def _play_once(self, stop: threading.Event) -> None:
        q: queue.Queue = queue.Queue(maxsize=_AHEAD)
        reader_stop = threading.Event()
        reader = threading.Thread(target=self._read_ahead, args=(q, reader_stop), daemon=True)
        reader.start()
        hz = self.o.clock_hz
        next_tick = self.start_ns
        # the clock starts once the read-ahead is primed: a reader thread working flat out
        # would compete with the publishing thread for the interpreter
        while not stop.is_set() and reader.is_alive() and q.qsize() < _PRIME:
            time.sleep(0.005)
        item = q.get()
        offset = self.get_clock().now().nanoseconds - self.start_ns if self.o.stamps == "now" else 0
        wall0 = time.monotonic_ns()
        try:
            while not stop.is_set():
                if item is None:
                    item = q.get()
                if item is _END:
                    return
                if isinstance(item, BaseException):
                    raise item
                while hz and next_tick <= item.log_time_ns and not stop.is_set():
                    self._wait(wall0, next_tick, stop)
                    self.pub_clock.publish(Clock(clock=conv.time_msg(next_tick + offset)))
                    next_tick += round(1e9 / hz)
                late = self._wait(wall0, item.log_time_ns, stop)
                if stop.is_set():
                    return
                data = item.data
                if self.shift.get(item.topic):
                    msg = deserialize_message(data, self.classes[item.topic])
                    shift_times(msg, offset)
                    data = serialize_message(msg)
                self.pubs[item.topic].publish(data)
                self.published += 1
                self.late_ms.append(late)
                item = None
        finally:
            reader_stop.set()
            reader.join(timeout=2.0)

    def _wait(self, wall0: int, t_ns: int, stop: threading.Event) -> float:
        """Sleep until bag time ``t_ns`` is due; returns how late it is then [ms]."""
        due = wall0 + (t_ns - self.start_ns) / self.o.rate
        while not stop.is_set():
            left = (due - time.monotonic_ns()) * 1e-9
            if left <= 0:
                break
            if left > _SPIN:  # sleep (it overshoots by ~0.1 ms), then spin the last bit
                time.sleep(min(left - _SPIN, 0.05))
        return (time.monotonic_ns() - due) * 1e-6


def _remap(text: str) -> tuple[str, str]:
    if ":=" not in text:
        raise argparse.ArgumentTypeError(f"--remap {text!r}: expected FROM:=TO")
    a, b = text.split(":=", 1)
    if not a.startswith("/") or not b.startswith("/"):
        raise argparse.ArgumentTypeError(f"--remap {text!r}: both topics must be absolute (start with /)")
    return a, b


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``geardyn replay`` (geardyn_ros.cli.replay registers the command)."""
    p.add_argument("bag", nargs="+", help="an .mcap file, the parts of a split bag, or a rosbag2 directory")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1)")
    p.add_argument("--loop", action="store_true", help="start again at the end, until Ctrl-C")
    p.add_argument("--start-offset", type=float, default=0.0, metavar="S", help="skip the first S seconds")
    p.add_argument("--duration", type=float, metavar="S", help="play S seconds of bag time")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="play only these topics")
    p.add_argument("--exclude", nargs="+", default=[], metavar="TOPIC", help="do not play these topics")
    p.add_argument("--remap", type=_remap, action="append", default=[], metavar="FROM:=TO",
                   help="publish topic FROM under the name TO (repeatable)")  # fmt: skip
    p.add_argument("--clock", type=float, nargs="?", const=100.0, metavar="HZ",
                   help="publish /clock from the bag time (default 100 Hz)")  # fmt: skip
    p.add_argument("--stamps", choices=["keep", "now"], default="keep",
                   help="keep the recorded stamps, or shift every time in a message to now")  # fmt: skip
    p.add_argument("--wait-for-subscribers", type=int, default=0, metavar="N",
                   help="start once the replayed topics have N subscriptions in total")  # fmt: skip
    p.add_argument("--allow-damaged", action="store_true", help="play the intact chunks of a damaged file")


def run(args, ros_args: list[str]) -> int:
    """Run a replay from parsed arguments; exit status 0, or 2 on an unusable bag/option."""
    options = ReplayOptions(
        rate=args.rate,
        loop=args.loop,
        start_offset=args.start_offset,
        duration=args.duration,
        topics=args.topics,
        exclude=args.exclude,
        remap=dict(args.remap),
        clock_hz=args.clock,
        stamps=args.stamps,
        wait_for_subscribers=args.wait_for_subscribers,
        allow_damaged=args.allow_damaged,
    )
    try:
        options.check()
        bag = Bag(args.bag, allow_damaged=options.allow_damaged)
        bag.info()
    except (BagError, ValueError) as err:
        print(f"geardyn replay: error: {err}", file=sys.stderr)
        return 2
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    # A thread holding the interpreter keeps it for up to the switch interval (5 ms by
    # default) after the publishing thread wakes up for a due message: keep that short.
    sys.setswitchinterval(1e-4)
    rclpy.init(args=["geardyn replay", *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    node = None
    status = 0
    try:
        node = Replayer(bag, options)
        t0 = time.monotonic()
        node.play(stop)
        wall = time.monotonic() - t0
        node.drain()
        late = sorted(node.late_ms) or [0.0]
        print(
            f"geardyn replay: {node.published} messages on {len(node.pubs)} topics in {wall:.3f} s "
            f"(rate {options.rate:g}); publish lateness p50 {late[len(late) // 2]:.3f} ms, "
            f"max {late[-1]:.3f} ms" + (f"; skipped {', '.join(node.skipped)}" if node.skipped else ""),
            file=sys.stderr,
        )
    except (BagError, ValueError) as err:
        print(f"geardyn replay: error: {err}", file=sys.stderr)
        status = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return status
