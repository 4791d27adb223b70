"""What the package's spawned helper processes (the bag writer, the Rerun sink) share: how they are
started and fed, and how they end with the process that started them."""

from __future__ import annotations

import contextlib
import ctypes
import fcntl
import multiprocessing
import os
import pickle
import signal
import sys
import time
import types

__all__ = ["TERM_GRACE_S", "Helper", "receive", "reply", "send", "spawn", "term_with"]

TERM_GRACE_S = 5.0  # after a SIGTERM, a helper ends once nothing has come for this long [s]
PIPE_BYTES = 1 << 20  # the pipe to a helper: Linux's default limit for an unprivileged process


def spawn(target, name: str, *args):
    """A helper process running ``target(*args, inbox, replies, parent pid)``, spawned (the caller's
    threads are never forked) with a bare ``__main__``: (the process, the pipe to it, the pipe of
    its replies). The pipe to it is widened to ``PIPE_BYTES`` where Linux allows, so a block's
    data goes in one write."""
    ctx = multiprocessing.get_context("spawn")
    inbox, outbox = ctx.Pipe(duplex=False)
    replies, child_end = ctx.Pipe(duplex=False)
    with contextlib.suppress(OSError, AttributeError):  # F_SETPIPE_SZ: Linux only
        fcntl.fcntl(outbox.fileno(), fcntl.F_SETPIPE_SZ, PIPE_BYTES)
    proc = ctx.Process(target=target, name=name, daemon=True, args=(*args, inbox, child_end, os.getpid()))
    with _main_module_left_out():
        proc.start()
    inbox.close()
    child_end.close()
    return proc, outbox, replies


def reply(conn, timeout: float) -> tuple | None:
    """The helper's next reply on ``conn`` within ``timeout`` s, or None (none, or it has ended)."""
    try:
        if conn.poll(timeout):
            return conn.recv()
    except (EOFError, OSError):
        pass
    return None


@contextlib.contextmanager
def _main_module_left_out():
    """While a process is spawned: a spawned child first runs the parent's main script (to find
    what its target may need from it). For ``geardyn`` that imports the whole package, scipy and
    numba with it: 1.1–1.3 s of a short run's start-up, where a helper may need far less. Its
    target needs nothing from ``__main__``, so the child is shown a bare one."""
    main = sys.modules["__main__"]
    sys.modules["__main__"] = types.ModuleType("__main__")
    try:
        yield
    finally:
        sys.modules["__main__"] = main


def term_with(parent: int) -> None:  # pragma: no cover - child
    """SIGTERM this process when ``parent`` ends (Linux's parent-death signal; it comes when the
    *thread* that started this process ends)."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: the parent's absence is noticed by polling
        return
    if os.getppid() != parent:
        os.kill(os.getpid(), signal.SIGTERM)


class Helper:  # pragma: no cover - child
    """What a helper process does first (its target's first call), and how it knows when to end: it
    ignores SIGINT (a Ctrl-C at the terminal reaches the whole process group, and the parent
    decides when the run ends), notes a SIGTERM, gets SIGTERM when ``parent`` dies (however it
    dies), and runs at nice 10 (background work: the stepping thread wins the CPU)."""

    def __init__(self, parent: int) -> None:
        self.parent = parent
        self.terminated = False
        self._last = time.monotonic()
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, self._terminate)
        term_with(parent)
        with contextlib.suppress(OSError):
            os.nice(10)

    def _terminate(self, *_) -> None:
        self.terminated = True

    def heard(self) -> None:
        """Something came from the parent."""
        self._last = time.monotonic()

    def incoming(self, inbox):
        """What the parent sends down ``inbox`` (:func:`send`), in order, until it sends None or
        closes its end (all it sent read), or nothing more is coming (:meth:`nothing_more`)."""
        while True:
            if not inbox.poll(0.2):
                if self.nothing_more():
                    return
                continue
            self.heard()
            try:
                item = receive(inbox)
            except EOFError:
                return
            if item is None:
                return
            yield item

    def nothing_more(self) -> bool:
        """Whether nothing more is coming: the parent is gone, or a SIGTERM came (a service manager
        stopping the whole group: the parent finishes first, and sends its last) and nothing has come
        for ``TERM_GRACE_S`` since."""
        quiet = time.monotonic() - self._last > TERM_GRACE_S
        return os.getppid() != self.parent or (self.terminated and quiet)


def send(conn, obj) -> None:
    """``obj`` down a pipe ``conn`` (read with :func:`receive`). Not the pipe's own ``send``, whose
    pickler copies its dispatch table on every call and writes through a BytesIO: measured, 12 µs
    against 7 µs for a block's 90 kB of messages (hot), and about 130 against 90 µs for the Rerun
    process's small header in the paced node, where the caches are cold."""
    conn.send_bytes(pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL))


def receive(conn):
    """What :func:`send` sent (EOFError once the other end is closed and all is read)."""
    return pickle.loads(conn.recv_bytes())
