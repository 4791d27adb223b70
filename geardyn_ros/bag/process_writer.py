"""A :class:`~geardyn_ros.bag.BagWriter` in a process of its own (the node's and ``simulate``'s bags).

The pure-Python ``mcap`` writer costs about 20 µs a message, plus compression, and in a thread it
holds the interpreter the stepping thread needs: measured, a recording added about 0.3 ms of
work to every 10 ms block. Here the parent only hands each block's serialised messages to a
bounded queue, a thread of its own sends them down a pipe, and a spawned process writes the bag
on another core. The pipe is widened to 1 MB where Linux allows, so a block's messages (about
90 kB at the defaults) go in one write instead of two through 64 kB.

What reached the pipe is not lost when the parent goes (the feeder sends each block at once, so
a crash loses at most the blocks it had not sent yet). The writer process ignores SIGINT: a
Ctrl-C at the terminal reaches the whole process group, and the parent decides when the bag
ends. When its parent dies, however it dies (Linux's parent-death signal, then SIGTERM), it
writes what is queued and finishes the file: summary, index and the ``rosbag2`` record. A
SIGTERM while the parent lives (a service manager stopping the whole group) lets the parent
finish first: the writer ends with the parent's close, or once nothing has come for
``child.TERM_GRACE_S``. A parent that exits without closing the writer closes it on the way out. The
parent-death signal comes when the *thread* that made the writer ends: make it from one that
lives as long as the writer (the main thread, as the node and ``simulate`` do).
"""

from __future__ import annotations

import atexit
import contextlib
from pathlib import Path

from ..background import Background
from ..child import Helper, reply, send, spawn
from .writer import BagWriter, QosSpec, check_options

__all__ = ["ProcessBagWriter"]

_CLOSE_TIMEOUT_S = 600.0  # a long queue of blocks to compress and write (a slow disk)


class ProcessBagWriter:
    """Writes one bag in a spawned process; takes :class:`BagWriter`'s arguments, which are checked
    here, at once. ``max_pending``: blocks queued at most; when the disk cannot keep up, the caller
    waits rather than data being dropped. A failure of the writer (a full disk) is raised on the
    next call."""

    def __init__(self, path: str | Path, *, max_pending: int = 1000, **options) -> None:
        check_options(path, **options)
        self._proc, self._outbox, self._replies = spawn(_serve, "geardyn-bag-writer", str(path), options)
        self._feeder = Background("geardyn-bag-feeder", max_pending=max_pending)
        self.path = Path(path)
        self._split = bool(options.get("split_size") or options.get("split_duration"))
        self._paths: list[Path] | None = None
        self._closed = False
        atexit.register(self._close_at_exit)  # before multiprocessing's own exit hook stops the process

    @property
    def paths(self) -> list[Path]:
        """The bag's files (all of them once closed; before that, the first)."""
        if self._paths is not None:
            return self._paths
        return [BagWriter.part_path(self.path, 0, split=self._split)]

    def add_topic(self, name: str, type_name: str, qos: QosSpec | None = None) -> None:
        self._send(("topic", name, type_name, qos))

    def write_many(self, items: list[tuple[str, int, bytes]]) -> None:
        """``(topic, log_time_ns, CDR bytes)`` messages, in order."""
        self._send(("write", items))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._send(("metadata", name, data))

    def close(self) -> None:
        """Write out everything queued, finish the file and end the process. Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        atexit.unregister(self._close_at_exit)
        self._feeder.submit(lambda: send(self._outbox, None))
        self._feeder.close()  # (a send that failed: the writer's reply says why)
        self._outbox.close()
        last = reply(self._replies, _CLOSE_TIMEOUT_S)
        self._proc.join(timeout=10.0)
        if last is None:
            raise RuntimeError(f"the bag writer of {self.path} ended without finishing the file "
                               f"(exit code {self._proc.exitcode})")  # fmt: skip
        kind, value = last
        if kind == "error":
            raise RuntimeError(f"writing {self.path} failed: {value}")
        self._paths = [Path(p) for p in value]

    def _close_at_exit(self) -> None:
        with contextlib.suppress(Exception):
            self.close()

    def _send(self, job: tuple) -> None:
        if self._closed:
            raise RuntimeError("the bag is closed")
        if self._replies.poll():  # the process only ever speaks to fail or to say it closed
            self._closed = True
            kind, value = self._replies.recv()
            if kind == "closed":  # SIGTERM, or the thread that made this writer ended (see above)
                raise RuntimeError(f"the bag writer of {self.path} was told to finish; "
                                   f"written: {', '.join(value)}")  # fmt: skip
            raise RuntimeError(f"writing {self.path} failed: {value}")
        if not self._proc.is_alive():
            self._closed = True
            raise RuntimeError(f"the bag writer of {self.path} ended (exit code {self._proc.exitcode})")
        self._feeder.submit(lambda: send(self._outbox, job))  # waits while max_pending jobs wait


def _serve(path: str, options: dict, inbox, replies, parent: int) -> None:  # pragma: no cover - child
    helper = Helper(parent)
    writer = None
    try:
        writer = BagWriter(path, **options)
        for job in helper.incoming(inbox):
            _do(writer, job)
        writer.close()
        replies.send(("closed", [str(p) for p in writer.paths]))
    except BaseException as err:
        if writer is not None:
            with contextlib.suppress(BaseException):
                writer.close()  # what was written stays readable
        with contextlib.suppress(OSError):
            replies.send(("error", f"{type(err).__name__}: {err}"))


def _do(writer: BagWriter, job: tuple) -> None:  # pragma: no cover - child
    kind = job[0]
    if kind == "write":
        for topic, t_ns, data in job[1]:
            writer.write(topic, t_ns, data)
    elif kind == "topic":
        writer.add_topic(*job[1:])
    elif kind == "metadata":
        writer.add_metadata(*job[1:])
