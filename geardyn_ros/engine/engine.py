"""The engine: one block loop for every run (the node, ``geardyn simulate``, sweeps, studies).

``Engine.step()`` computes the next block: the operating point from the source, the physics
(the stepper), the virtual sensors (once per block) and the typed record, stamped with its ROS
time. ``Engine.run(sinks)`` is the loop: step (when paced, as late as is safe), hand the same
:class:`RunBlock` to every sink (to those that publish, when it is due), and every
``status_period`` of run time a :class:`RunStatus` to the sinks that take one. The node is
"engine + pacing + ROS sinks", an offline run "engine + file sinks, as fast as possible".
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import math
import os
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from ..core import Block, DivergenceError, GearSystem, OperatingCondition, SensorSuite, Stepper
from ..core.bearing_stage import BearingStage
from ..core.stepper import DiscretisationBuilder, torque_step
from .settings import RunSettings
from .sources import Constant, OperatingPointSource

__all__ = ["BATCH_SECONDS", "Engine", "Pacer", "RunBlock", "RunContext", "RunStatus", "Sink", "StatusSink",
           "block_count", "default_build_threads"]  # fmt: skip


BATCH_SECONDS = 0.1  # [s of run time] an unpaced run's blocks computed in one pass (the physics' gain
# flattens beyond a few thousand samples; a set-point sent to a run in simulated time waits as long)


@dataclasses.dataclass(frozen=True)
class RunContext:
    """What every sink is opened with."""

    system: GearSystem
    settings: RunSettings
    initial: OperatingCondition
    time_origin_ns: int  # ROS time of the run's first sample [ns] (0: simulated time from 0)
    realtime: bool = False  # stamps are wall-clock time


@dataclasses.dataclass(frozen=True)
class RunBlock:
    """One complete block: physics and sensor channels with their record, the tachometers'
    rising edges [s of run time] and the block's ROS stamps."""

    index: int
    block: Block
    tach_edges: dict[str, np.ndarray]
    stamp_ns: int  # ROS time of the block's first sample
    end_ns: int  # ROS time at its end: when its data is complete, and published
    rtf: float  # real-time factor achieved before this block (0: not reported)
    op: OperatingCondition  # the operating point in force during the block (the record's)

    @property
    def record(self):
        return self.block.record


@dataclasses.dataclass(frozen=True)
class RunStatus:
    """The run's health and timing (the node's /diagnostics)."""

    stamp_ns: int
    rtf: float
    compute_rtf: float
    misses: int
    latency_ms: np.ndarray
    healthy: bool
    message: str
    realtime: bool
    cpu_percent: float = 0.0  # the process's CPU since the previous status, % of one core
    contact: str = "linear"  # the contact model in force
    separation_fraction: float = 0.0  # of the samples since the previous status: teeth separated
    back_contact_fraction: float = 0.0  # ... coast flanks in contact
    impacts: int = 0  # flanks striking after free flight since the previous status


@runtime_checkable
class Sink(Protocol):
    """Takes the blocks of one run: ``open`` once, ``write`` every block, ``close`` once (also
    after an error). A sink with a ``stage(blocks)`` method is handed the blocks as soon as they
    are computed, before any is written, to prepare them (for example encode their messages):
    one by one in a paced run, a batch at a time in an unpaced one. A sink whose ``write``
    publishes sets ``paced = True``: in a paced run it is written at the block's due instant."""

    def open(self, run: RunContext) -> None: ...

    def write(self, block: RunBlock) -> None: ...

    def close(self) -> None: ...


@runtime_checkable
class StatusSink(Sink, Protocol):
    """A sink that also takes the run's status."""

    def status(self, status: RunStatus) -> None: ...


# The longest lead, as a fraction of a block. A block's lead is also how much later than it could a
# set-point from a continuous stream is taken: 0.7 of a 10 ms block holds the blocks of a moving
# operating point with a tooth fault on time (their work: a median of 2.5-3 ms, 7 ms in one block
# of a hundred; their lateness p99 was 2.8-3.3 ms at 0.4, 0.8-1.8 ms at 0.7), and a torque step
# still reaches the state within about a block and 5 ms (``Pacer.in_time_for``).
MAX_LEAD = 0.7


class Pacer:
    """Paces a run at ``rate`` simulated s per wall s: each block goes out when its data would be
    complete in real time (its due instant), and is computed as late as is safe before that, so
    a set-point that arrives meanwhile is in it. Measures how late blocks went out.

    The lead (how long before its due instant a block is computed) follows the work of recent
    blocks: 1.5 times the longest of the last 100 (computing and preparing them, without the time
    spent waiting for a discretisation) plus 1 ms, at least 1.5 ms and at most ``MAX_LEAD`` of a
    block. A torque step that comes after the block due next was computed is computed into it
    again if a block of the median recent work would still go out on time (``in_time_for``): the
    step's block may go out late by its work beyond the median, where the alternative is the step
    a block later. A block that is a torque step is computed at once, when the step comes or the
    block before it has gone out, not its lead before it is due (``wait_compute``): the step's
    contact changes cost it several times a standing block's work.

    ``lookahead`` [s of run time]: while the operating point stands still, the run computes the
    blocks of up to this much time ahead, several in one go right after publishing a block (once
    half of them have gone out, and only as many as leave the next block on time), and publishes
    each when it is due: work done in one go costs a fraction of the same work done after a sleep
    each block. A change (a set-point, a fault, a reset) wakes the run, which drops every block
    computed ahead that would not have been computed yet just in time, goes back to the state
    before the first of them, and computes it just in time: each block holds what it would hold
    computed just in time. 0: every block just in time."""

    def __init__(self, block_seconds: float, rate: float = 1.0, *, stop: threading.Event | None = None,
                 lookahead: float = 0.0) -> None:  # fmt: skip
        if not (math.isfinite(lookahead) and lookahead >= 0.0):
            raise ValueError(f"lookahead = {lookahead!r} s must be finite and at least 0")
        self.t_block = block_seconds
        self.rate = rate
        self.ahead_blocks = math.floor(lookahead / block_seconds + 1e-9)  # the lookahead [blocks]
        self.stop = stop or threading.Event()
        self.wall0 = time.monotonic()
        self.misses = 0
        self.latency_ms: deque[float] = deque(maxlen=2000)
        self.work_s: deque[float] = deque(maxlen=100)
        self._due = 0.0

    def start(self) -> None:
        self.wall0 = time.monotonic()

    def due(self, k: int) -> float:
        """Monotonic time at which block ``k`` (counted from the start) goes out."""
        return self.wall0 + (k + 1) * self.t_block / self.rate

    @property
    def expected_work(self) -> float:
        """The work a block is allowed for: 1.5 times the longest of the recent blocks' [s]."""
        return 1.5 * max(self.work_s, default=1e-3)

    @property
    def typical_work(self) -> float:
        """The median work of the recent blocks [s]."""
        return float(np.median(self.work_s)) if self.work_s else 1e-3

    @property
    def lead(self) -> float:
        """How long before its due instant a block is computed [s]."""
        return min(max(self.expected_work + 1e-3, 1.5e-3), MAX_LEAD * self.t_block / self.rate)

    def wait_compute(self, k: int, wake: threading.Event | None = None,
                     step: Callable[[], bool] | None = None) -> float:  # fmt: skip
        """Sleep until block ``k`` is to be computed; returns how long its computation may wait
        for a discretisation being built, beyond its expected work [s]. With ``wake`` and ``step``:
        at once if ``step()`` says the block is a torque step, now or when ``wake`` is set before
        then (0: the step's block takes its interim point, and all the time to its due instant)."""
        if wake is None or step is None:
            self._sleep_until(self.due(k) - self.lead)
        else:
            while not step():
                if not self._sleep_until(self.due(k) - self.lead, wake):
                    break
            else:
                return 0.0
        return max(self.due(k) - time.monotonic() - self.expected_work - 0.5e-3, 0.0)

    def worked(self, seconds: float) -> None:
        """Note the work of a block (computing and preparing it) [s]."""
        self.work_s.append(seconds)

    def committed(self, k: int) -> bool:
        """Block ``k`` would be computed by now just in time."""
        return time.monotonic() >= self.due(k) - self.lead

    def in_time_for(self, k: int) -> bool:
        """Block ``k``, computed again now, would still go out on time by the median recent work."""
        return self.due(k) - time.monotonic() >= self.typical_work

    def wait(self, k: int, wake: threading.Event | None = None) -> bool:
        """Sleep until block ``k`` is due; True if ``wake`` was set first (and is cleared)."""
        self._due = self.due(k)
        return self._sleep_until(self._due, wake)

    def _sleep_until(self, t: float, wake: threading.Event | None = None) -> bool:
        while not self.stop.is_set():
            left = t - time.monotonic()
            if left <= 0:
                return False
            if wake is None:
                time.sleep(min(left, 0.05))
            elif wake.wait(min(left, 0.05)):
                wake.clear()
                return True
        return False

    def sent(self) -> None:
        """The block went out now: note its lateness."""
        late = (time.monotonic() - self._due) * 1e3
        self.latency_ms.append(late)
        if late > self.t_block * 1e3:
            self.misses += 1


DEFAULT_BUILD_THREADS_MAX = 3  # beyond this the interpreter's lock (the builds' Python part) holds them back


def default_build_threads() -> int:
    """Build threads for an unpaced run of one process (``Engine``'s ``build_threads``): one per CPU
    this process may run on beyond the one that steps, at most DEFAULT_BUILD_THREADS_MAX."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cpus = os.cpu_count() or 1
    return max(0, min(cpus - 1, DEFAULT_BUILD_THREADS_MAX))


class Engine:
    """One run, block by block. ``time_origin_ns``: the ROS time of the first sample (wall-clock
    time for a real-time node, 0 for simulated time). ``builder``: the discretisations of new
    operating points built in other processes (real time). ``build_threads``: threads that build
    those of the points a batch of blocks will use while the engine steps (an unpaced run whose
    point moves, a run-up offline; the data are the same without them)."""

    def __init__(self, system: GearSystem, settings: RunSettings, source: OperatingPointSource | None = None,
                 *, time_origin_ns: int = 0, builder: DiscretisationBuilder | None = None,
                 build_threads: int = 0) -> None:  # fmt: skip
        if source is None:
            source = Constant(OperatingCondition.from_config(system.config, kind=settings.model))
        if source.initial.kind != settings.model:
            raise ValueError(f"the operating point's model {source.initial.kind!r} differs from the run "
                             f"setting model = {settings.model!r}")  # fmt: skip
        self.system = system
        self.settings = settings
        self.source = source
        self.op = source.initial
        self.stepper = Stepper(system, self.op, sample_rate=settings.sample_rate, initial=settings.initial,
                               builder=builder, build_threads=build_threads)  # fmt: skip
        self.bearings = BearingStage(system, settings.sample_rate, seed=settings.seed)
        self.sensors = SensorSuite(system.config.sensors, settings.sample_rate, seed=settings.seed,
                                   tach_pulses_per_rev=settings.tach_pulses_per_rev,
                                   tach_duty=settings.tach_duty)  # fmt: skip
        self.time_origin_ns = int(time_origin_ns)
        self.index = 0
        self._samples = 0
        self._reset: str | None = None
        self.rtf = 0.0
        self.compute_rtf = 0.0
        self._cpu_mark = (time.monotonic(), time.process_time())
        self._contact = ContactTally()
        # set by any change to later blocks: the source's set-points, faults, a reset
        self.changed: threading.Event = getattr(source, "changed", None) or threading.Event()
        self._ahead_passes = True  # blocks computed ahead in passes (until a pass meets a contact change)
        self._ahead_cost = 0.0  # [s] per block computed ahead, the last time
        self._planned: dict[tuple[int, float], OperatingCondition] = {}  # (block, t) -> its point (``steps``)

    @property
    def time(self) -> float:
        """Run time of the next block's first sample [s]."""
        return self._samples / self.settings.sample_rate

    def context(self, *, realtime: bool = False) -> RunContext:
        return RunContext(self.system, self.settings, self.source.initial, self.time_origin_ns, realtime)

    def prepare(self, op: OperatingCondition) -> None:
        """A set-point the source will return from the next block: with a builder (real time), its
        discretisations are started now (any thread), not when the block asks for them."""
        self.stepper.prepare(op)
        self.changed.set()

    def set_bearing_faults(self, faults: tuple | None) -> None:
        """The bearing defects in force from the next block (None: as configured; any thread)."""
        self.bearings.set_faults(faults)
        self.changed.set()

    def request_reset(self, initial: str = "steady") -> None:
        """Reset the state before the next block (any thread)."""
        self._reset = initial
        self.changed.set()

    def standing(self) -> bool:
        """Every later block is at the operating point in force, until a change: the source stands,
        no change is pending in the stepper, no reset, no bearing defect (whose slip is random)."""
        standing = getattr(self.source, "standing", None)
        return (standing is not None and standing(self.op) and self.stepper.pending is None
                and self._reset is None and self.bearings.idle)  # fmt: skip

    def _stepping(self) -> bool:
        """The source's next block is a torque step from the point in force (``SetPoints.stepping``),
        which a paced run computes at once."""
        stepping = getattr(self.source, "stepping", None)
        return stepping is not None and stepping(self.op)

    def state(self) -> tuple:
        """The run's state before the next block, to go back to with :meth:`restore`."""
        return (self.index, self._samples, self.op, self.stepper.state(), self.sensors.state(),
                self.bearings.state())  # fmt: skip

    def restore(self, state: tuple) -> None:
        """Back to a :meth:`state` taken while ``standing``."""
        self.index, self._samples, self.op, stepper, sensors, bearings = state
        self._planned.clear()
        self.stepper.restore(stepper)
        self.sensors.restore(sensors)
        self.bearings.restore(bearings)

    def stamp_ns(self, sample: int) -> int:
        """ROS time [ns] of run sample ``sample``."""
        return self.time_origin_ns + round(sample * 1e9 / self.settings.sample_rate)

    def step(self, n: int | None = None, *, wait: float = 0.0) -> RunBlock:
        """The next block (``n`` samples; default the settings' block). ``wait``: how long it may
        wait for the builder to finish a new operating point's discretisations [s]."""
        return self.steps(1, n, wait=wait)[0]

    def steps(self, count: int, n: int | None = None, *, wait: float = 0.0, plan: int = 0) -> list[RunBlock]:
        """The next ``count`` blocks of ``n`` samples (default the settings' block), the operating
        points asked of the source block by block first; consecutive blocks at one point are
        computed in one pass (physics, sensors), which costs less than block by block and gives
        the same data to rounding. ``wait`` as in ``step``, for the first block. ``plan``: of a
        source whose points are known ahead (``planned``: a profile, a schedule), the points of
        that many blocks after these are asked too, and the build threads start on them now,
        while these are stepped (the next call takes them as asked)."""
        n = self.settings.block_samples if n is None else n
        if self._reset is not None:
            initial, self._reset = self._reset, None
            self.stepper.reset(initial)
            self.bearings.reset()
        ops, op = [], self.op
        for i in range(count):
            op = self._point_at(self.index + i, (self._samples + i * n) / self.settings.sample_rate, op)
            ops.append(op)
        later = []
        if plan and count > 1 and getattr(self.source, "planned", False):
            self._planned.clear()
            for i in range(count, count + plan):
                t = (self._samples + i * n) / self.settings.sample_rate
                op = self._planned[(self.index + i, t)] = self.source.at(self.index + i, t, op)
                later.append(op)
        if count > 1:
            self.stepper.prefetch(ops + later, n / self.settings.sample_rate)
        c0, physics, waited = time.perf_counter(), [], 0.0
        i = 0
        while i < count:  # (the physics in one pass per run of blocks at one point, the sensors in one)
            run = 1
            while i + run < count and ops[i + run] == ops[i]:
                run += 1
            if ops[i] != self.op:
                self.stepper.set_operating_point(ops[i])
                self.op = ops[i]
            blocks = self.stepper.advance_blocks(n, run, wait=wait if i == 0 else 0.0)
            physics += [self.bearings.process(b) for b in blocks]
            waited += self.stepper.waited
            i += run
        return self._blocks(physics, self.sensors.sense(physics, self._samples), n, c0, waited)

    def _point_at(self, block: int, t: float, current: OperatingCondition) -> OperatingCondition:
        """The source's point of block ``block`` at run time ``t`` (planned by ``steps`` before, or
        asked now)."""
        op = self._planned.pop((block, t), None)
        return self.source.at(block, t, current) if op is None else op

    def ahead(self, count: int) -> tuple[list[RunBlock], list[tuple]] | None:
        """While ``standing``: the next ``count`` whole blocks, the physics in one pass and the
        sensors block by block, and the :meth:`state` before each. None, the state as before, when
        the pass cannot give the states within it (a contact change)."""
        n = self.settings.block_samples
        before = self.state()
        events = self.stepper.contact_events
        c0 = time.perf_counter()
        phys, stepper_states = self.stepper.advance_blocks_with_states(n, count)
        if stepper_states is None:
            self.restore(before)
            if self.stepper.contact_events != events:  # contact changes: the next passes would meet more
                self._ahead_passes = False
            return None
        physics = [self.bearings.process(b) for b in phys]
        states, sensed = [], []
        for j, (b, st) in enumerate(zip(physics, stepper_states, strict=True)):
            k0 = self._samples + j * n
            states.append((self.index + j, k0, self.op, st, self.sensors.state(), before[5]))
            sensed += self.sensors.sense([b], k0)
        return self._blocks(physics, sensed, n, c0, self.stepper.waited), states

    def _blocks(self, physics: list[Block], sensed: list, n: int, c0: float, waited: float) -> list[RunBlock]:
        """The run blocks of consecutive blocks of ``n`` samples (their physics and sensors), the
        run's counters advanced past them (``c0``: when their computation began; ``waited``: how
        long of it the stepper waited for builds [s])."""
        count, k, k0 = len(physics), self.index, self._samples
        busy = time.perf_counter() - c0 - waited
        self.compute_rtf = count * n / self.settings.sample_rate / max(busy, 1e-9)
        self.index += count
        self._samples += count * n
        out = []
        for j, (b, (channels, edges)) in enumerate(zip(physics, sensed, strict=True)):
            block = dataclasses.replace(b, channels={**b.channels, **channels}, sequence=k + j)
            a = k0 + j * n
            out.append(RunBlock(index=k + j, block=block, tach_edges=edges, op=b.record.op, rtf=self.rtf,
                                stamp_ns=self.stamp_ns(a), end_ns=self.stamp_ns(a + n)))  # fmt: skip
        return out

    def run(self, sinks: Sequence[Sink], *, samples: int | None = None, pacer: Pacer | None = None,
            stop: threading.Event | None = None, status_period: float | None = None,
            report_rtf: bool = True, realtime: bool = False,
            progress: Callable[[int, int], None] | None = None) -> int:  # fmt: skip
        """Run until ``samples`` samples are done (the last block may be shorter) or ``stop`` is
        set; every sink sees every block. Returns the number of blocks. A DivergenceError is
        reported to the status sinks (unhealthy) and raised; the sinks are closed in any case."""
        stop = stop or (pacer.stop if pacer else threading.Event())
        statuses = [s for s in sinks if isinstance(s, StatusSink)]
        opened: list[Sink] = []
        start = self.index
        # what exists by now (the libraries' and the model's ~1.5e5 objects) lives as long as the
        # process: kept out of the cyclic collector's full passes, each a ~50 ms pause in the run
        # (measured in a run-up: one such pass, 54 ms; the blocks' own garbage is collected as before)
        gc.freeze()
        try:
            for s in sinks:
                s.open(self.context(realtime=realtime))
                opened.append(s)
            self._loop(sinks, statuses, start=start, samples=samples, pacer=pacer, stop=stop,
                       status_period=status_period, report_rtf=report_rtf, realtime=realtime,
                       progress=progress)  # fmt: skip
        except BaseException:
            _close(opened, quiet=True)
            raise
        _close(opened)
        return self.index - start

    def _loop(self, sinks, statuses, *, start, samples, pacer, stop, status_period, report_rtf, realtime,
              progress) -> None:  # fmt: skip
        if pacer is not None:
            pacer.start()
        deliver = _Delivery(self, sinks, statuses, start=start, samples=samples, pacer=pacer,
                            status_period=status_period, report_rtf=report_rtf, realtime=realtime,
                            progress=progress)  # fmt: skip
        if pacer is not None:
            self._paced(deliver, pacer, start=start, samples=samples, stop=stop)
            return
        # an unpaced run computes its blocks BATCH_SECONDS at a time (the physics and sensors of
        # a block cost less in one pass with the next ones)
        batch = max(1, math.floor(BATCH_SECONDS / self.settings.block_seconds + 1e-9))
        block_samples = self.settings.block_samples
        while not stop.is_set() and (samples is None or self._samples < samples):
            count, n = self._next_count(batch, samples)
            # the next batch's points planned (not beyond the run: their builds would be waited for)
            after = batch if samples is None else (samples - self._samples) // block_samples - count
            with deliver.reporting_divergence():
                blocks = self.steps(count, n, plan=max(min(batch, after), 0))
            for rb in deliver.computed(blocks):
                deliver.write(rb)

    def _next_count(self, batch: int, samples: int | None) -> tuple[int, int | None]:
        """How many blocks to compute next, at most ``batch``, and of how many samples (None: the
        settings'; the run's last block may be shorter)."""
        if samples is None:
            return batch, None
        n_block = self.settings.block_samples
        whole = (samples - self._samples) // n_block
        return (min(batch, whole), None) if whole else (1, samples - self._samples)

    def _paced(self, deliver: _Delivery, pacer: Pacer, *, start: int, samples: int | None,
               stop: threading.Event) -> None:  # fmt: skip
        """One block just in time, or, while the operating point stands still, blocks computed ahead
        (``_compute_ahead``); a change drops the blocks computed ahead that were not due to be
        computed yet, and goes back to the state before them. A torque step from a standing point
        drops the block computed just in time too, if it has not gone out yet: it is computed again,
        at once, with the new torque (``_drop_ahead``)."""
        ahead: deque[tuple[RunBlock, tuple | None]] = deque()  # computed, not written: (block, state before)
        self.changed.clear()
        while not stop.is_set() and (samples is None or self._samples < samples or ahead):
            if not ahead:
                count, n = self._next_count(1, samples)
                wait = pacer.wait_compute(self.index - start, self.changed, self._stepping)
                before = self.state() if self.standing() else None
                t_work = time.monotonic()
                with deliver.reporting_divergence():
                    blocks = deliver.computed(self.steps(count, n, wait=wait))
                pacer.worked(time.monotonic() - t_work - self.stepper.waited)
                ahead.append((blocks[0], before))
            rb = ahead[0][0]
            if pacer.wait(rb.index - start, wake=self.changed):
                self._drop_ahead(ahead, pacer, start)
                continue  # the first block left, or none: computed just in time
            ahead.popleft()
            deliver.write(rb)
            if pacer.ahead_blocks and len(ahead) <= pacer.ahead_blocks // 2 and self.standing():
                self._compute_ahead(ahead, deliver, pacer, start, samples)

    def _compute_ahead(self, ahead: deque, deliver: _Delivery, pacer: Pacer, start: int,
                       samples: int | None) -> None:  # fmt: skip
        """Up to the pacer's lookahead of whole blocks ahead (fewer before the run's end) in one
        pass, each with the state before it, as many as leave the first one not yet published on
        time (by the cost of the last pass, decaying while it alone stops one); block by block after a
        pass met a contact change."""
        count = pacer.ahead_blocks - len(ahead)
        if samples is not None:
            count = min(count, (samples - self._samples) // self.settings.block_samples)
        first = ahead[0][0].index if ahead else self.index  # the next block to go out
        t0 = time.monotonic()
        if self._ahead_cost:
            room = pacer.due(first - start) - t0 - 1e-3  # [s] before the next block must go out
            fits = math.floor(room / (1.5 * self._ahead_cost))
            if room > 0 and fits < 1:
                # the cost is from the last pass, which a stall of the host inflates: let it decay,
                # or one stall would stop the blocks ahead for the rest of the run
                self._ahead_cost *= 0.8
            count = min(count, fits)
        if count <= 0 or self.changed.is_set() or not self.bearings.idle:
            return
        with deliver.reporting_divergence():
            got = self.ahead(count) if self._ahead_passes else None
            if got is None:
                got = [], []
                for _ in range(count):
                    if self.changed.is_set() or not self.bearings.idle:
                        break
                    got[1].append(self.state())
                    got[0].extend(self.steps(1))
        blocks, states = got
        if blocks:
            deliver.computed(blocks)
            ahead.extend(zip(blocks, states, strict=True))
            self._ahead_cost = (time.monotonic() - t0) / len(blocks)

    def _drop_ahead(self, ahead: deque, pacer: Pacer, start: int) -> None:
        """After a change: drop the blocks computed ahead that just in time would not be computed
        yet, back to the state before the first of them. After a torque step (more than NEARBY of
        the torque in force: the block that asks takes it at once, ``Stepper``'s interim point), the
        next block to go out is dropped too, though computed, if it can be computed again in time
        (``Pacer.in_time_for``): a step that comes after a block was computed is in that block, not
        the one after (the worst case from a step to the state that carries it: a block's duration
        and its median work, not a block and the pacer's lead)."""
        target = getattr(self.source, "target", None)
        step = (bool(ahead) and target is not None and torque_step(ahead[0][0].op, target)
                and pacer.in_time_for(ahead[0][0].index - start))  # fmt: skip
        for i, (rb, state) in enumerate(ahead):
            if state is not None and (step or not pacer.committed(rb.index - start)):
                self.restore(state)
                while len(ahead) > i:
                    ahead.pop()
                return

    def _status(self, sinks, pacer: Pacer | None, *, healthy: bool, message: str, realtime: bool,
                stamp_ns: int | None = None) -> None:  # fmt: skip
        lat = np.array(pacer.latency_ms) if pacer is not None and pacer.latency_ms else np.zeros(0)
        wall, cpu = time.monotonic(), time.process_time()
        last_wall, last_cpu = self._cpu_mark
        self._cpu_mark = (wall, cpu)
        cpu_percent = 100.0 * (cpu - last_cpu) / max(wall - last_wall, 1e-9)
        stamp_ns = self.stamp_ns(self._samples) if stamp_ns is None else stamp_ns
        st = RunStatus(stamp_ns=stamp_ns, rtf=self.rtf, compute_rtf=self.compute_rtf,
                       misses=pacer.misses if pacer else 0, latency_ms=lat, healthy=healthy, message=message,
                       realtime=realtime, cpu_percent=cpu_percent, **self._contact.take())  # fmt: skip
        for s in sinks:
            s.status(st)


class ContactTally:
    """The contact state over the blocks since it was last taken (for the run's status)."""

    def __init__(self) -> None:
        self.contact = "linear"
        self._reset()

    def _reset(self) -> None:
        self.samples = 0
        self.separated = 0.0
        self.back = 0.0
        self.impacts = 0

    def add(self, block) -> None:
        rec = block.record
        if rec is None:
            return
        n = block.n
        self.contact = rec.contact
        self.samples += n
        self.separated += rec.separation_fraction * n
        self.back += rec.back_contact_fraction * n
        self.impacts += rec.impacts

    def take(self) -> dict:
        n = max(self.samples, 1)
        out = {"contact": self.contact, "separation_fraction": self.separated / n,
               "back_contact_fraction": self.back / n, "impacts": self.impacts}  # fmt: skip
        self._reset()
        return out


class _Delivery:
    """Hands computed blocks to the sinks: ``computed`` (the staging sinks prepare them) and, block by
    block in order, ``write`` (in a paced run at the block's due instant to the sinks that publish,
    then to the others), with the run's real-time factor, progress and status."""

    def __init__(self, engine: Engine, sinks, statuses, *, start, samples, pacer, status_period, report_rtf,
                 realtime, progress) -> None:  # fmt: skip
        self.engine, self.statuses, self.start, self.samples = engine, statuses, start, samples
        self.pacer, self.status_period, self.report_rtf = pacer, status_period, report_rtf
        self.realtime, self.progress = realtime, progress
        # sinks that publish go out at the due instant (prepared before it), the others after them:
        # their threads then work while the loop sleeps, not around the instant
        self.paced = [s for s in sinks if getattr(s, "paced", False)] if pacer is not None else []
        self.rest = [s for s in sinks if s not in self.paced]
        self.staging = [s for s in sinks if hasattr(s, "stage")]
        self.wall0 = time.monotonic()
        self.next_status = 0.0

    def computed(self, blocks: list[RunBlock]) -> list[RunBlock]:
        for s in self.staging:
            s.stage(blocks)
        return blocks

    @contextlib.contextmanager
    def reporting_divergence(self) -> Iterator[None]:
        """A DivergenceError inside is reported to the status sinks (unhealthy), then raised."""
        try:
            yield
        except DivergenceError as err:
            self.engine._status(self.statuses, self.pacer, healthy=False, message=str(err),
                                realtime=self.realtime)
            raise

    def write(self, rb: RunBlock) -> None:
        e = self.engine
        e._contact.add(rb.block)
        for s in self.paced:
            s.write(rb)
        if self.pacer is not None:
            self.pacer.sent()
        for s in self.rest:
            s.write(rb)
        done = round(rb.block.t0 * e.settings.sample_rate) + rb.block.n  # samples of the run so far
        if self.report_rtf:
            run_time = done / e.settings.sample_rate - self.start * e.settings.block_seconds
            e.rtf = run_time / max(time.monotonic() - self.wall0, 1e-9)
        if self.progress is not None and self.samples is not None:
            self.progress(done, self.samples)
        if self.status_period is not None and rb.block.t0 >= self.next_status - 1e-12:
            e._status(self.statuses, self.pacer, healthy=True, message="running", realtime=self.realtime,
                      stamp_ns=rb.end_ns)  # fmt: skip
            self.next_status = rb.block.t0 + self.status_period


def block_count(duration: float, settings: RunSettings) -> int:
    """Whole blocks covering ``duration`` seconds (at least one)."""
    return max(1, math.ceil(duration / settings.block_seconds - 1e-9))


def _close(sinks: Sequence[Sink], *, quiet: bool = False) -> None:
    """Close every sink; raise the first failure (unless ``quiet``: an error is in flight)."""
    first = None
    for s in sinks:
        try:
            s.close()
        except Exception as err:
            first = first or err
    if first is not None and not quiet:
        raise first
