"""Building exact discretisations in a second process, off the stepping thread (real time).

A new operating point needs its exact discretisation (one per fault key), several milliseconds
of work that holds the interpreter. :class:`ProcessBuilder` builds them in one worker process
(spawned: the node's threads are never forked), on the machine's other core, and hands back the
arrays; the stepper keeps the current operating point until they are there
(:class:`~geardyn_ros.core.Stepper`'s ``builder``). Only the newest request waits: a set-point
stream that moves on makes older requests moot.

The large arrays (the node products and the Hermite coefficients, about 1.2 MB a variant) travel
through one shared-memory segment per result, not the pool's pipe: pickling them and pushing them
through the pipe cost the worker more than building them, and unpickling them cost the stepping
process as much again (measured with py-spy at set-points moving every block).
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import math
import multiprocessing
import os
import signal
import threading
import time
from concurrent.futures import Future, ProcessPoolExecutor
from multiprocessing import shared_memory
from typing import NamedTuple

import numpy as np

from ..core import GearSystem, OperatingCondition
from ..core.config import GearboxConfig
from ..core.stepper import DiscreteCycle, Variant

__all__ = ["ProcessBuilder"]

_SYSTEM: GearSystem | None = None
_MIN_POINTS = 256
_SHARED_BYTES = 1 << 14  # arrays from this size on go through shared memory
_SEGMENT_BYTES = 1 << 23  # a worker's own segment, for results up to this size (a point: 1.2 MB a key)
_ATTACHED: dict[str, shared_memory.SharedMemory] = {}  # (worker) the node's segments, mapped once
QUIET_S = 0.05  # a request this long after the one before is a step: its ``later`` variants are built


def _start(config: GearboxConfig, min_points: int, parent: int) -> None:
    global _SYSTEM, _MIN_POINTS
    # a Ctrl-C at the terminal reaches the whole process group: the node ends its builders itself
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with(parent)
    with contextlib.suppress(OSError):  # background work: the node's stepping thread wins the CPU
        os.nice(10)
    _SYSTEM, _MIN_POINTS = GearSystem.from_config(config), min_points
    # load the compiled kernels now (a first build from their disk cache takes a few hundred ms)
    DiscreteCycle.build(_SYSTEM.model(OperatingCondition.from_config(config)), min_points=min_points)
    # what start-up made stays (the package, scipy, numba, the system): without this, a full collection
    # walks it every few hundred builds, 50-60 ms in which the node waits for its new point
    gc.collect()
    gc.freeze()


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


def _build(op: OperatingCondition, variants: tuple[Variant, ...], into: str | None = None) -> tuple:
    """The arrays of ``op``'s discretisation for each (fault key, contact state) variant, through
    shared memory (:func:`_to_shared`; ``into``: the segment of the node's to use); each fault key's
    drive-contact variant also carries the stiffness tables and the friction state its model read
    (the stepping process need not repeat them)."""
    out = {}
    for key, regime in variants:
        model = _SYSTEM.model(op, key, regime)
        arrays = DiscreteCycle.build(model, min_points=_MIN_POINTS).arrays()
        if regime is None:
            tables = {key: model.table}
            if key:  # the friction law reads the healthy table at the same load
                tables[()] = _SYSTEM.stiffness.cycle_table(model.torque)
            arrays.update(tables=tables, friction=(model.torque, model.friction))
        out[(key, regime)] = arrays
    return _to_shared(out, into)


def _to_shared(result: dict, into: str | None = None) -> tuple[str | None, bool, dict]:
    """(segment name, whether it is ``into``, result): the result's large arrays copied into one
    shared-memory segment, each replaced by its place there, ``(offset, shape, dtype)``. The segment
    is ``into`` (one of the node's, mapped here once and reused) if they fit in it, else a new one,
    which the receiver unlinks (:func:`_from_shared`). A new segment's pages are faulted in on both
    sides for every result: about 1 ms of the node's CPU a result, against 0.05 ms to copy out of
    pages mapped before."""
    big = [(v, name, a) for v, arrays in result.items() for name, a in arrays.items()
           if isinstance(a, np.ndarray) and a.nbytes >= _SHARED_BYTES]  # fmt: skip
    if not big:
        return None, False, result
    places, size = [], 0
    for _, _, a in big:
        places.append(size)
        size += -(-a.nbytes // 64) * 64  # 64-byte aligned
    segment = _attached(into) if into is not None else None
    pooled = segment is not None and size <= segment.size
    if not pooled:
        segment = shared_memory.SharedMemory(create=True, size=size)
    try:
        for (v, name, a), offset in zip(big, places, strict=True):
            np.ndarray(a.shape, a.dtype, buffer=segment.buf, offset=offset)[...] = a
            result[v][name] = _Shared(offset, a.shape, a.dtype.str)
    except BaseException:
        if not pooled:
            segment.close()
            segment.unlink()
        raise
    if not pooled:
        segment.close()
    return segment.name, pooled, result


def _attached(name: str) -> shared_memory.SharedMemory:
    """(worker) The node's segment ``name``, mapped once."""
    segment = _ATTACHED.get(name)
    if segment is None:
        segment = _ATTACHED[name] = shared_memory.SharedMemory(name=name)
    return segment


class _Shared(NamedTuple):
    """Where an array lies in a result's shared-memory segment."""

    offset: int  # [bytes]
    shape: tuple
    dtype: str


def _from_shared(name: str | None, result: dict, segment: shared_memory.SharedMemory | None = None) -> dict:
    """The result with its arrays copied out of the segment ``name``: ``segment``, one of the
    node's own (kept), or else a new one, which is then unlinked."""
    if name is None:
        return result
    own = segment is None
    if own:
        segment = shared_memory.SharedMemory(name=name)
    try:
        for arrays in result.values():
            for key, value in arrays.items():
                if isinstance(value, _Shared):
                    offset, shape, dtype = value
                    arrays[key] = np.ndarray(shape, dtype, buffer=segment.buf, offset=offset).copy()
    finally:
        if own:
            segment.close()
            segment.unlink()
    return result


def _warm() -> bool:
    return _SYSTEM is not None


class ProcessBuilder:
    """Discretisations of ``config`` built in ``workers`` spawned processes, for the newest requested
    operating point: an operating point is finished (all its variants, shared among the workers)
    once started; then the newest request is built next, older ones are skipped. Two workers by
    default: a new point with a tooth fault needs several fault keys built (a cracked tooth of
    Example II-B: four, about 21 ms in one process, 13 ms in two), and the node leaves most of a
    second core idle."""

    def __init__(self, config: GearboxConfig, *, min_points: int = 256, workers: int = 2) -> None:
        if workers < 1:
            raise ValueError(f"workers = {workers!r} must be at least 1")
        ctx = multiprocessing.get_context("spawn")
        # a pool of one process each: every worker started and warm before the first request
        start = (config, min_points, os.getpid())
        self._pools = [ProcessPoolExecutor(1, mp_context=ctx, initializer=_start, initargs=start)
                       for _ in range(workers)]  # fmt: skip
        self._lock = threading.Lock()
        self._done = threading.Condition(self._lock)
        self._target: tuple[OperatingCondition, tuple, tuple] | None = None  # newest (op, variants, later)
        self._work: OperatingCondition | None = None  # the point being built
        self._variants: tuple[Variant, ...] = ()  # ... its variants, in the order asked for
        self._parts: dict = {}  # ... the arrays of those built so far
        self._left = 0  # ... its jobs still running
        self._speculative = False  # ... for one of its ``later`` variants
        self._later: list[tuple[OperatingCondition, Variant]] = []  # still to build while idle
        self._extras: list[tuple[OperatingCondition, dict]] = []  # ... built
        self._asked = -math.inf  # when another point was last asked for [monotonic s]
        self._quiet = True  # ... more than QUIET_S before the newest request
        self._ready: tuple[OperatingCondition, dict] | None = None  # the newest finished
        self._started: OperatingCondition | None = None
        self._error: BaseException | None = None
        # a segment per worker for its results, mapped once on both sides (a job takes a free one)
        self._segments = {s.name: s for s in (shared_memory.SharedMemory(create=True, size=_SEGMENT_BYTES)
                                              for _ in range(workers))}  # fmt: skip
        self._free = list(self._segments)
        self._segment_of: dict[Future, str | None] = {}
        for warm in [pool.submit(_warm) for pool in self._pools]:
            warm.result()  # the worker has imported and built its system

    def request(self, op: OperatingCondition, variants: list[Variant], later: list[Variant] = ()) -> None:
        """Build ``op``'s discretisations for these (fault key, contact state) variants (after the
        one in progress), then those of ``later``, one per job, while no newer request waits — if
        ``op`` is a step from a standing point (no other point asked for in the last QUIET_S): a
        set-point that moves every block leaves no time for them, and they would only compete for
        the CPU with the stepping process."""
        with self._lock:
            if self._error is not None:
                raise self._error
            now = time.monotonic()
            if self._target is None or self._target[0] != op:
                self._quiet, self._asked = now - self._asked > QUIET_S, now
            self._target = (op, tuple(variants), tuple(later) if self._quiet else ())
            started = self._begin()
        self._watch(started)

    def extras(self) -> list[tuple[OperatingCondition, dict]]:
        """The ``later`` variants built since the last call: [(op, arrays by variant)]."""
        if not self._extras:
            return []
        with self._lock:
            out, self._extras = self._extras, []
        return out

    def newest(self, wait: float = 0.0) -> tuple[OperatingCondition, dict] | None:
        """The newest finished operating point and its arrays by variant (once), or None; waits up to
        ``wait`` s for the point in progress to finish if none is ready."""
        with self._lock:
            if self._ready is None and self._work is not None and wait > 0:
                self._done.wait_for(lambda: self._ready is not None or self._work is None, wait)
            if self._error is not None:
                raise self._error
            ready, self._ready = self._ready, None
            if ready is not None and self._started == ready[0]:
                self._started = None  # handed out: asked for again (a cleared cache), it is built again
                if self._target is not None and self._target[0] == ready[0]:
                    self._target = None  # (not before)
            return ready

    def _begin(self) -> list[Future]:
        """Start on the newest request if the workers are free, else on a ``later`` variant (lock
        held); the futures started, for ``_watch`` once the lock is released."""
        if self._work is not None:
            return []
        if self._target is not None and self._target[0] != self._started:
            op, variants, later = self._target
            self._later = [(op, v) for v in later]
            self._speculative = False
        elif self._later:
            op, variant = self._later.pop(0)
            variants, self._speculative = (variant,), True
        else:
            return []
        if not self._speculative:
            self._started = op
        n = len(self._pools)
        jobs = [variants[i::n] for i in range(n) if variants[i::n]]  # shared out, one job a worker
        self._work, self._variants, self._parts, self._left = op, variants, {}, len(jobs)
        futures = []
        for pool, job in zip(self._pools, jobs, strict=False):
            segment = self._free.pop() if self._free else None
            try:
                future = pool.submit(_build, op, job, segment)
            except RuntimeError:  # shut down
                if segment is not None:
                    self._free.append(segment)
                self._work = None
                return []
            self._segment_of[future] = segment
            futures.append(future)
        return futures

    def _watch(self, futures: list[Future]) -> None:
        """Call ``_finished`` when each is done. Not under the lock: a future already done (its
        build finished while the thread that submitted it was preempted) calls it here and now,
        and it takes the lock."""
        for future in futures:
            future.add_done_callback(self._finished)

    def _finished(self, future: Future) -> None:
        segment = self._segment_of.pop(future, None)
        if future.cancelled():
            self._release(segment)
            return
        error = future.exception()
        # the arrays out of their segment before the lock: meanwhile the stepping thread's request and
        # newest go on (a new segment goes, even if the point is dropped)
        part = {}
        if error is None:
            name, pooled, result = future.result()
            part = _from_shared(name, result, self._segments[name] if pooled else None)
        self._release(segment)
        started: list[Future] = []
        with self._lock:
            if error is not None:
                if self._work is not None:
                    self._error, self._work = error, None
                self._done.notify_all()
                return
            if self._work is None:
                return
            self._parts.update(part)
            self._left -= 1
            if self._left:
                return
            # in the order asked for: each fault key's drive-contact variant (with its tables) first
            done = (self._work, {v: self._parts[v] for v in self._variants})
            if self._speculative:
                self._extras.append(done)
            else:
                self._ready = done
            self._work = None
            started = self._begin()
            self._done.notify_all()
        self._watch(started)

    def _release(self, segment: str | None) -> None:
        """A job's segment free again (its arrays copied out)."""
        if segment is not None:
            with self._lock:
                self._free.append(segment)

    def close(self) -> None:
        for pool in self._pools:
            pool.shutdown(wait=True, cancel_futures=True)  # joined: nothing left for the exit hooks
        segments, self._segments = self._segments, {}
        for segment in segments.values():
            segment.close()
            segment.unlink()
