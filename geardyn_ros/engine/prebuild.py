"""Building exact discretisations in a second process, off the stepping thread (real time).

A new operating point needs its exact discretisation (one per fault key), several milliseconds
of work that holds the interpreter. :class:`ProcessBuilder` builds them in one worker process
(spawned: the node's threads are never forked), on the machine's other core, and hands back the
arrays; the stepper keeps the current operating point until they are there
(:class:`~geardyn_ros.core.Stepper`'s ``builder``). Only the newest request waits: a set-point
stream that moves on makes older requests moot.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import signal
import threading
from concurrent.futures import Future, ProcessPoolExecutor

from ..core import GearSystem, OperatingCondition
from ..core.config import GearboxConfig
from ..core.stepper import DiscreteCycle

__all__ = ["ProcessBuilder"]

_SYSTEM: GearSystem | None = None
_MIN_POINTS = 256


def _start(config: GearboxConfig, min_points: int, parent: int) -> None:
    global _SYSTEM, _MIN_POINTS
    _die_with(parent)
    with contextlib.suppress(OSError):  # background work: the node's stepping thread wins the CPU
        os.nice(10)
    _SYSTEM, _MIN_POINTS = GearSystem.from_config(config), min_points
    # load the compiled kernels now (a first build from their disk cache takes a few hundred ms)
    DiscreteCycle.build(_SYSTEM.model(OperatingCondition.from_config(config)), min_points=min_points)


def _die_with(parent: int) -> None:
    """End this worker when the process that started it ends, however it ends (a node killed with
    SIGKILL must not leave a builder behind holding its pipes): Linux's parent-death signal."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: the pool's own shutdown still ends the worker
        return
    if os.getppid() != parent:  # the parent ended before the signal was armed
        os._exit(1)


def _build(op: OperatingCondition, keys: tuple) -> dict:
    """The arrays of ``op``'s discretisation for each fault key, with the stiffness tables and the
    friction state its model read (the stepping process need not repeat them)."""
    out = {}
    for key in keys:
        model = _SYSTEM.model(op, key)
        tables = {key: model.table}
        if key:  # the friction law reads the healthy table at the same load
            tables[()] = _SYSTEM.stiffness.cycle_table(model.torque)
        out[key] = {**DiscreteCycle.build(model, min_points=_MIN_POINTS).arrays(), "tables": tables,
                    "friction": (model.torque, model.friction)}  # fmt: skip
    return out


def _warm() -> bool:
    return _SYSTEM is not None


class ProcessBuilder:
    """Discretisations of ``config`` built in one spawned process, for the newest requested
    operating point: an operating point is finished (all its fault keys) once started; then the
    newest request is built next, older ones are skipped."""

    def __init__(self, config: GearboxConfig, *, min_points: int = 256) -> None:
        ctx = multiprocessing.get_context("spawn")
        self._pool = ProcessPoolExecutor(1, mp_context=ctx, initializer=_start,
                                         initargs=(config, min_points, os.getpid()))  # fmt: skip
        self._lock = threading.Lock()
        self._done = threading.Condition(self._lock)
        self._target: tuple[OperatingCondition, tuple] | None = None  # the newest request (op, keys)
        self._work: OperatingCondition | None = None  # the point being built
        self._ready: tuple[OperatingCondition, dict] | None = None  # the newest finished (op, arrays by key)
        self._started: OperatingCondition | None = None
        self._error: BaseException | None = None
        self._pool.submit(_warm).result()  # the worker has imported and built its system

    def request(self, op: OperatingCondition, keys: list[tuple]) -> None:
        """Build ``op``'s discretisations for ``keys`` (after the one in progress)."""
        with self._lock:
            if self._error is not None:
                raise self._error
            self._target = (op, tuple(keys))
            self._begin()

    def newest(self, wait: float = 0.0) -> tuple[OperatingCondition, dict] | None:
        """The newest finished operating point and its arrays by key (once), or None; waits up to
        ``wait`` s for the point in progress to finish if none is ready."""
        with self._lock:
            if self._ready is None and self._work is not None and wait > 0:
                self._done.wait_for(lambda: self._ready is not None or self._work is None, wait)
            if self._error is not None:
                raise self._error
            ready, self._ready = self._ready, None
            if ready is not None and self._started == ready[0]:
                self._started = None  # handed out: asked for again (a cleared cache), it is built again
            return ready

    def _begin(self) -> None:
        """Start on the newest request if the worker is free (lock held)."""
        if self._work is not None or self._target is None or self._target[0] == self._started:
            return
        op, keys = self._target
        self._started = self._work = op
        try:
            future = self._pool.submit(_build, op, keys)  # all keys in one round trip
        except RuntimeError:  # shut down
            self._work = None
            return
        future.add_done_callback(self._finished)

    def _finished(self, future: Future) -> None:
        with self._lock:
            if future.cancelled() or self._work is None:
                return
            if future.exception() is not None:
                self._error, self._work = future.exception(), None
            else:
                self._ready, self._work = (self._work, future.result()), None
                self._begin()
            self._done.notify_all()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)  # joined: nothing left for the exit hooks
