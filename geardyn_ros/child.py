"""What the package's spawned helper processes (the bag writer, the Rerun sink) share: how they are
started, and how they end with the process that started them."""

from __future__ import annotations

import contextlib
import ctypes
import os
import pickle
import signal
import sys
import time
import types

__all__ = ["TERM_GRACE_S", "Helper", "main_module_left_out", "receive", "send", "term_with"]

TERM_GRACE_S = 5.0  # after a SIGTERM, a helper ends once nothing has come for this long [s]


@contextlib.contextmanager
def main_module_left_out():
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
