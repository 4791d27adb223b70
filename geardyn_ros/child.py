"""What the package's spawned helper processes (the bag writer, the Rerun sink) share: how they are
started, and how they end with the process that started them."""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import types

__all__ = ["main_module_left_out", "term_with"]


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
