"""Real-time stepping of the LTV model by exact discretisation over the mesh cycle.

At a fixed operating point the model z' = A(s) z + b is periodic in the mesh cycle. The
cycle is cut into intervals (a uniform grid of M per cycle, refined until
h * rho(A) <= 0.25, plus every point where A jumps: a pair entering, leaving, crossing the
pitch point). Over each interval the transition of the augmented state [z; 1] is the
matrix exponential of the fourth-order Magnus exponent (two Gauss points), so stepping is
exact to O(h^5) with no stability limit; the products P_j from the cycle start to every
node are formed once. Then

* cycle to cycle: z_{c+1} = P_M z_c (one 11x11 product per mesh cycle);
* at any sample inside the cycle: z(t) = sum_p theta^p C_jp z_c, the cubic Hermite
  interpolant between the exact node states (its derivatives A z + b are exact too),
  vectorised over all samples of a block. Where the grid cannot be made fine enough
  (very low speed), samples are propagated exactly from their node instead.

Operating-point changes take effect at the next sample (a block's first): the state there is the
node states' Hermite interpolant, and the new discretisation continues from it with the mesh
phase continuous, so run-ups and load steps give real transients. The discretisation is
``discretisation``'s; on a speed trajectory (a run-up offline) a block's point takes it from a
family of exact ones (``speed_family``).
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ._kernels import (
    BASE_CHANNELS,
    channel_names,
    sample_phases,
)
from .block import Block, BlockRecord
from .config import check_tooth_faults
from .discretisation import EPS, DiscreteCycle, periodic_state
from .disk_cache import ArrayStore
from .faults import FaultSchedule
from .model import GearSystem, LTVModel, OperatingCondition, Regime, gear_faults, tooth_faults
from .speed_family import SpeedFamilies, form_together

__all__ = ["SAMPLE_RATE_RANGE_HZ", "DiscreteCycle", "DivergenceError", "Stepper", "check_operating_point"]

SAMPLE_RATE_RANGE_HZ = (100.0, 1e7)  # every run's output rate (the run settings' bound too)


Variant = tuple[tuple, "Regime | None"]  # (fault key, contact state; None: every pair in drive contact)
RECENT_BLOCKS = 20  # contact states used within this many blocks are built with a new point
MAX_RECENT = 12  # ... at most this many of them
MAX_LATER = 40  # contact states built for the point in force while the builder is idle
NEARBY = 0.05  # those of RECENT_BLOCKS go with a new point only this close (fraction of speed and torque)
MAX_BUILD_THREADS = 64
CACHE_BYTES = 96 << 20  # a stepper's cached discretisations (about 40 points of Example II-B at 3000 rpm)

# contact changes whose force stays below this x the static mesh load are not switched: no chattering at
# grazing, and no switch for a pair at the end of its contact that barely pulls (1e-3 instead of 1e-5
# changes the DTE and bearing forces by < 3e-5 of their variation where it matters, and saves 0.46 ms
# of real time per change; tests/test_contact.py)
CONTACT_TOLERANCE = 1e-3
_MAX_CHUNK = 1 << 20  # samples checked at once while the contact state holds
_TIE = 1e-9  # [mesh cycles] a sample this close to a cycle start is counted in the new cycle
_PINION_ANGLE = BASE_CHANNELS.index("pinion_angle")  # (the gear's next)
# channels the stepper adds after the kernels' columns
_KINEMATIC = ("pinion_rotation_angle", "gear_rotation_angle", "mesh_phase", "mesh_cycle", "ste")


def _shift(regime: Regime, cycles: int) -> Regime:
    """The contact state ``cycles`` mesh cycles on: each pair moves on by one slot per cycle (slot 0,
    the oldest, leaves), and the pair entering a slot takes the state of the one before it there."""
    if cycles <= 0:
        return regime
    return tuple(f[cycles:] + (f[-1],) * min(cycles, len(f)) for f in regime)  # type: ignore[return-value]


@dataclass
class _Span:
    """Samples computed from the anchor, before they are committed."""

    t: np.ndarray  # sample times [s]
    cyc: np.ndarray  # their mesh cycle, counted from the anchor's
    s: np.ndarray  # their roll distance in it [m]
    z: np.ndarray  # their states
    Z0: np.ndarray  # augmented states at the cycle starts
    adv: int  # cycles from the anchor to the one containing sample k_b
    k_b: int
    hit: tuple[int, int]  # (sample, pair) of the first contact-state contradiction, or (-1, -1)
    discs: list | None  # per cycle, or None: one discretisation for all


class DivergenceError(RuntimeError):
    """The state became non-finite or ran away: no output is emitted for the block."""


def torque_step(op: OperatingCondition, to: OperatingCondition) -> bool:
    """Whether ``to``'s torque is a step from ``op``'s, beyond NEARBY of it: one that a paced run
    takes at once, as an interim point (:class:`Stepper`)."""
    return abs(to.torque - op.torque) > NEARBY * abs(op.torque)


class DiscretisationBuilder(Protocol):
    """Builds discretisations away from the stepping thread (see ``engine.prebuild``)."""

    def request(self, op: OperatingCondition, variants: list[Variant], later: list[Variant] = ()) -> None:
        """Build the discretisations of ``op`` for these (fault key, contact state) variants (the
        newest request next), then, while no newer request waits, those of ``later`` one by one."""

    def extras(self) -> list[tuple[OperatingCondition, dict]]:
        """The ``later`` variants finished since the last call, as (op, arrays by variant)."""

    def newest(self, wait: float = 0.0) -> tuple[OperatingCondition, dict] | None:
        """The newest finished operating point and :meth:`DiscreteCycle.arrays` by variant, once
        (waiting up to ``wait`` s for the one in progress when none is ready); each may carry
        ``tables``: the stiffness tables its model reads, by fault key."""


class Stepper:
    """Streaming integrator: ``advance(n)`` returns the next n samples as a Block.

    The state carries across calls; ``set_operating_point`` takes effect at the next block.
    ``initial``: ``steady`` (periodic steady state, the default), ``static`` (static
    deflection at rest) or ``rest`` (undeformed, at rest: the load is applied suddenly).
    With a ``builder`` (real time), a new operating point whose discretisations are not built yet
    waits until the builder has them: the blocks stay on time and the change enters a block or two
    later (the records say what was in force). A new torque takes effect at once meanwhile, as an
    *interim* point (``OperatingCondition.stiffness_torque``): the point in force with the new
    torque's forcing, its mesh stiffness and friction those of the load in force. Its
    discretisations are those of the point in force with the forcing scaled (the forcing enters
    the exact discretisation linearly), no build; the stiffness's own dependence on the load
    follows with the new point's build.

    Without a builder, ``build_threads`` threads (0: none) build the discretisations of the points
    announced with :meth:`prefetch` while the stepper steps, and the stepper builds one of them
    itself whenever it would wait for another (the compiled part of a build releases the
    interpreter): a run whose point moves every block, a run-up offline, builds its points in
    parallel. The discretisations are those built without them, bit for bit.
    """

    def __init__(self, system: GearSystem, op: OperatingCondition, *, sample_rate: float = 51200.0,
                 t0: float = 0.0, initial: str = "steady", min_points: int = 256,
                 builder: DiscretisationBuilder | None = None, build_threads: int = 0) -> None:  # fmt: skip
        lo, hi = SAMPLE_RATE_RANGE_HZ
        if not (math.isfinite(sample_rate) and lo <= sample_rate <= hi):
            raise ValueError(f"sample_rate = {sample_rate!r} Hz is outside {lo:g} Hz to {hi:g} Hz")
        self.system = system
        self.sample_rate = float(sample_rate)
        self.min_points = min_points
        self.builder = builder
        if not (isinstance(build_threads, int) and 0 <= build_threads <= MAX_BUILD_THREADS):
            raise ValueError(f"build_threads = {build_threads!r} is not allowed; allowed: an integer from 0 "
                             f"to {MAX_BUILD_THREADS}")  # fmt: skip
        self._pool = ThreadPoolExecutor(build_threads, "geardyn-build") if build_threads else None
        # (op, fault key) -> its build announced by prefetch, and what it runs (``_ahead``)
        self._futures: dict[tuple, tuple[Future | None, Callable[[], DiscreteCycle]]] = {}
        self._previous: dict[OperatingCondition, OperatingCondition] = {}  # announced op -> the one before it
        # a speed trajectory's points from families of exact discretisations (``speed_family``); not
        # with a builder (real time: it builds each new point in another process)
        self._families = None if builder is not None else SpeedFamilies(
            system, min_points=min_points, store=ArrayStore.default("speed_families"))
        self._before: OperatingCondition | None = None  # the point in force before the current one
        self._cache: dict[tuple, DiscreteCycle] = {}
        self._sizes: dict[tuple, int] = {}  # the bytes counted for each entry (``DiscreteCycle.nbytes``)
        self._cached_bytes = 0  # ... their sum
        self._passing: list[tuple] = []  # the entries of speed families' points (see ``_store``)
        self._fault_records: tuple = (None, ())  # ((faults' sizes, eccentricities), their records)
        self._period_keys: dict[tuple, list[tuple]] = {}
        self._sequence = 0
        self._used: dict[Variant, int] = {}  # contact-state variants by the block that last used them
        self._recent: tuple[Variant, ...] = ()  # ... those of the last RECENT_BLOCKS blocks (any thread)
        self._seen: tuple[Regime, ...] = ()  # every contact state used, the latest first (any thread)
        self.waited = 0.0  # how long the last block waited for the builder [s]
        self._k = 0  # index of the next sample
        self._t0 = float(t0)
        self._pending: OperatingCondition | None = None
        self._interim_base: dict[OperatingCondition, OperatingCondition] = {}  # interim -> scaled point
        self._cycles_done = 0  # mesh cycles completed since the start (continuous across op changes)
        self._faults = FaultSchedule((), system)
        self._checked: set[tuple] = set()  # tooth-fault sets found usable
        n_coast = system.coast_slots[1]
        self._all_drive: Regime = ((True,) * system.stiffness.slot_offsets.size, (False,) * n_coast)
        self._regime = self._all_drive  # the contact state of the cycle in progress
        self.contact_events = 0  # contact-state changes so far (separations, impacts)
        self._impacts: list[int] = []  # the samples at which flanks struck, in the pass being computed
        self._models: list[tuple[int, LTVModel]] = []  # (first sample, model) in force, in the pass
        self._chunk = _MAX_CHUNK
        self._last_change = -math.inf  # time of the last contact change [s]
        self._spans: list[_Span] | None = None  # a pass's committed spans, when asked for
        self.check_faults(op)
        self._use(op)
        self._anchor(self._t0)  # time at which the current mesh cycle started
        self._rot0 = 0.0  # nominal pinion rotation at the cycle start [rad]
        self.reset(initial)

    # ---- public API ----------------------------------------------------------------------
    @property
    def op(self) -> OperatingCondition:
        return self._op

    @property
    def pending(self) -> OperatingCondition | None:
        """An operating point set and not in force yet (waiting for its discretisations)."""
        return self._pending

    @property
    def time(self) -> float:
        """Time of the next sample [s]."""
        return self._t0 + self._k / self.sample_rate

    @property
    def discretisation(self) -> DiscreteCycle:
        return self._disc

    def reset(self, initial: str = "steady") -> None:
        """Reset the state (keeps time and operating point; the teeth in drive contact)."""
        if self._regime != self._all_drive:
            self._regime = self._all_drive
            self._disc = self._discretise(self._op)
            self._model = self._disc.model
        d, m = self._disc, self._model
        n = d.monodromy.shape[0]
        # the shafts keep turning: their nominal angle at the next sample, where the cycle restarts
        self._rot0 += self._op.speed * (self.time - self._t_cs)
        w = m.oscillator(self._rot0, self._rot0 / self.system.geometry.gear_ratio)
        N, o = m.n_dof, slice(2 * m.n_dof, 2 * m.n_dof + m.n_osc)
        if initial == "steady" and self._faults:
            # periodic over the faults' period: the product of the cycles' transitions
            Phi = np.eye(n)
            for disc in self._cycle_discs(self._cycles_done + np.arange(self._faults.period)):
                Phi = disc.monodromy @ Phi
            z = periodic_state(Phi, m.n_osc, w)
        elif initial == "steady":
            z = d.steady_state(w)
        elif initial == "rest":
            z = np.zeros(n)
            z[o], z[-1] = w, 1.0
        elif initial == "static":
            K, _ = m.stiffness_damping(np.array(EPS * self._lam))
            eK, _ = m.coupling(np.array(EPS * self._lam))
            z = np.zeros(n)
            z[:N] = np.linalg.solve(K, m.forcing - (eK * (m.exc @ w) if m.n_osc else 0.0))
            z[o], z[-1] = w, 1.0
        else:
            raise ValueError(f"initial = {initial!r} is not one of steady, static, rest")
        # Re-anchor the cycle at the next sample time with phase 0 (a new mesh cycle begins).
        if self._k > 0:
            self._cycles_done += 1
        self._anchor(self.time)
        self._z_cs = z

    def warm(self) -> None:
        """Load the compiled kernels a contact change uses (a normal block does not), so that the first
        change in real time does not load them (about 8 ms)."""
        d = self._current_disc()
        self._margins(d, self._z_cs, np.array([0.5 * self._lam]), 0)
        j, theta = d.locate(np.array([0.5 * self._lam]))
        d.margins(j, theta, np.ascontiguousarray(self._z_cs[None, :]), 0)  # (the other pairs at a change)
        d.states(j, theta, np.zeros(1, dtype=np.int64), self._z_cs.reshape(1, -1).copy())  # (an impact's)
        d.transition(0.5 * self._lam)  # (the state at a change)
        t = self._t_c
        d.crossing(np.ascontiguousarray(self._z_cs), 0.0, 0.0, 2e-7 * t, 1.0, 1.0, True, 1e-7 * t, 0)

    def state(self) -> dict:
        """Everything advancing changes, to go back to with :meth:`restore` (a paced run computing
        blocks ahead). Advancing rebinds its attributes and never changes their objects in place,
        so a shallow copy is the state; the caches of discretisations stay shared."""
        state = dict(vars(self))
        del state["_spans"]
        return state

    def restore(self, state: dict) -> None:
        """Back to a :meth:`state` of this stepper."""
        vars(self).update(state)

    def set_operating_point(self, op: OperatingCondition) -> None:
        """Change speed/torque/friction/oil temperature from the next block on."""
        if op.kind != self._op.kind:
            raise ValueError("the model kind (mdof/sdof) cannot change while stepping; create a new Stepper")
        self.check_faults(op)
        self._pending = op

    def prepare(self, op: OperatingCondition) -> None:
        """Have the builder start on ``op`` now (any thread), ahead of ``set_operating_point``: for a
        set-point that arrives between blocks. Without a builder, nothing."""
        if self.builder is not None:
            self._request(op)

    def prefetch(self, ops: Sequence[OperatingCondition], block_seconds: float) -> None:
        """The operating points of the next blocks (``ops[i]``: the ``i``-th block from the next one,
        each ``block_seconds`` long): the build threads start on the discretisations they will need,
        every pair in drive contact, each with the fault keys of the mesh cycles its block will meet
        (estimated from the mesh periods, with a cycle's margin either side); builds announced before
        and not among these are dropped. Without build threads (or with a builder), nothing."""
        if self._pool is None or self.builder is not None:
            return
        wanted = self._wanted(ops, block_seconds)
        for k in [k for k in self._futures if k not in wanted]:
            self._drop(k)
        products, switches = [], []
        for (op, key), switch in wanted.items():
            if (op, key) in self._cache or (op, key) in self._futures:
                continue
            previous = self._previous[op]
            made = None if self._families is None else self._families.ahead(op, key, previous)
            if made is None:  # the whole build there (a family point's members loaded or built there)
                task = functools.partial(self._build_ahead, op, key, previous, switch)
                self._futures[(op, key)] = (self._pool.submit(task), task)
                continue
            # a speed family's point whose members are at hand is made here, and the build threads
            # form only its node products: their Python would hold the interpreter this thread needs
            # (measured: a threaded run-up then took as long as one without threads)
            disc, formed = made
            task = functools.partial(_formed, disc, formed.form, switch)
            self._futures[(op, key)] = (None, task)
            products.append(formed)
            if switch:
                switches.append(task)
        # a few points' products a task, in the order the blocks need them (the first at once)
        products = list(dict.fromkeys(products))
        for a, b in itertools.pairwise([0, 1, 3, 6, len(products)]):
            if a < min(b, len(products)):
                self._pool.submit(form_together, products[a:b])
        if switches:
            self._pool.submit(_form_all, switches)

    def _drop(self, entry: tuple) -> None:
        """Forget the build announced for (op, key) ``entry``, cancelled if it has not started."""
        future, _ = self._futures.pop(entry)
        if future is not None:
            future.cancel()

    def _wanted(self, ops: Sequence[OperatingCondition], block_seconds: float) -> dict[tuple, bool]:
        """``prefetch``'s discretisations, (op, fault key) -> whether a block switch will likely fall
        in one of its cycles (the cycles in progress where the block starts and where it ends)."""
        wanted: dict[tuple, bool] = {}
        cycle = self._cycles_done + (self.time - self._t_cs) / self._t_c  # [cycles] at the next block
        previous = self._op
        if len(self._previous) > 4096:
            self._previous.clear()
        for op in ops:
            start, cycle = cycle, cycle + block_seconds / self.system.geometry.mesh_period(op.speed)
            before, previous = previous, op
            if op == self._op:
                continue
            self._previous.setdefault(op, before)
            switches: tuple = ()
            if tooth_faults(self.system.config.gear_errors, op) == self._faults.faults and self._faults:
                first = max(math.floor(start) - 1, self._cycles_done)
                keys = self._faults.keys(np.arange(first, math.ceil(cycle) + 1))
                at = [min(max(math.floor(c) - first, 0), len(keys) - 1) for c in (start, cycle)]
                switches = tuple(keys[i] for i in at)
            else:
                keys = self._keys(op)
            for key in dict.fromkeys(keys):  # (one per distinct key: a block meets 5-25 cycles)
                wanted[(op, key)] = wanted.get((op, key), False) or key in switches
        return wanted

    def _build_ahead(self, op: OperatingCondition, key: tuple, previous: OperatingCondition | None,
                     switch: bool) -> DiscreteCycle:  # fmt: skip
        """A build thread's ``_build``; with ``switch`` (a block will likely start or end in one of
        its cycles), what a switch asks of it made too (``DiscreteCycle.ready``)."""
        disc = self._build(op, key, previous)
        return disc.ready() if switch else disc

    def _build(self, op: OperatingCondition, key: tuple = (), previous: OperatingCondition | None = None,
               model: LTVModel | None = None) -> DiscreteCycle:  # fmt: skip
        """The discretisation of ``op`` with every pair in drive contact: from its speed family if it
        follows ``previous`` on a speed trajectory, else built exactly (from ``model``, if given)."""
        if self._families is not None:
            disc = self._families.disc(op, key, previous, model)
            if disc is not None:
                return disc
        model = self.system.model(op, key) if model is None else model
        return DiscreteCycle.build(model, min_points=self.min_points)

    def _previous_of(self, op: OperatingCondition) -> OperatingCondition | None:
        """The point in force before ``op``: for the point in force, the one before it; for the next
        one (being switched to), the point in force."""
        current = getattr(self, "_op", None)
        return self._before if op == current else current

    def _built(self, op: OperatingCondition, key: tuple) -> DiscreteCycle | None:
        """The prefetched discretisation of (op, key), or None if it was not announced. A build not
        started yet is done here; while one is running, this thread builds those not started yet
        (in their order), so that it does not sit idle."""
        entry = self._futures.pop((op, key), None)
        if entry is None:
            return None
        future, task = entry
        if future is None or future.cancel():  # (a family point's products: formed here if not yet)
            return task()
        while not future.done():
            other = next(((k, e) for k, e in self._futures.items() if e[0] and e[0].cancel()), None)
            if other is None:
                break
            (o, k), (_, work) = other
            del self._futures[(o, k)]
            self._store(o, k, work())
        return future.result()

    def advance(self, n_samples: int, *, wait: float = 0.0) -> Block:
        """The next ``n_samples`` samples. With a builder, the block may wait up to ``wait`` seconds
        for a pending operating point's discretisations (``waited`` says how long it did)."""
        return self.advance_blocks(n_samples, 1, wait=wait)[0]

    def advance_blocks(self, n_samples: int, count: int, *, wait: float = 0.0) -> list[Block]:
        """The next ``count`` blocks of ``n_samples`` each, computed in one pass at one operating
        point (a change set now enters at the first; one set later, at the next call): the samples
        of ``count`` calls of ``advance`` (to rounding), each block with its own record, for a
        fraction of the per-call work. A run that is not paced takes its blocks this way."""
        return self._advance_blocks(n_samples, count, wait=wait)

    def advance_blocks_with_states(self, n_samples: int, count: int) -> tuple[list[Block], list[dict] | None]:
        """``advance_blocks``, and the :meth:`state` before each block: exactly the state ``count``
        calls of ``advance`` would have there (each block's commit of the pass's cycle-start states,
        in turn). None instead of the states unless the pass was one span in full drive contact at
        the operating point in force (no contact change, no new operating point)."""
        before = self.state()
        self._spans = []
        try:
            blocks = self._advance_blocks(n_samples, count)
            spans = self._spans
        finally:
            self._spans = None
        if (spans is None or len(spans) != 1 or self._op is not before["_op"] or len(self._models) != 1
                or before["_regime"] != self._all_drive):  # fmt: skip
            return blocks, None
        span = spans[0]
        states, st, cycles = [before], before, 0
        for i in range(1, count):
            st = dict(st)  # what _commit of a span ending at the block's start leaves
            k = before["_k"] + i * n_samples
            adv = max(math.floor((st["_t0"] + k / self.sample_rate - st["_t_cs"]) / st["_t_c"] + _TIE), 0)
            st["_cycles_done"] += adv
            st["_rot0"] += st["_op"].speed * adv * st["_t_c"]
            st["_cycles"] += adv
            st["_t_cs"] = st["_t_anchor"] + st["_cycles"] * st["_t_c"]
            cycles += adv
            st["_z_cs"] = span.Z0[cycles]
            st["_k"] = k
            if self._nonlinear:
                st["_chunk"] = min(2 * st["_chunk"], _MAX_CHUNK)
            st["_sequence"] = before["_sequence"] + i
            states.append(st)
        return blocks, states

    def _advance_blocks(self, n_samples: int, count: int, *, wait: float = 0.0) -> list[Block]:
        if n_samples <= 0:
            raise ValueError(f"n_samples = {n_samples!r} must be positive")
        if count <= 0:
            raise ValueError(f"count = {count!r} must be positive")
        k_first = self._k
        k_stop = self._k + n_samples * count
        target = self._pending
        self.waited = 0.0
        if self.builder is not None:
            for done, arrays in self.builder.extras():
                self._take(done, arrays)
        if target is not None and self.builder is not None:
            target = self._prebuilt(target, wait)
        if target is not None:  # the change enters at the block's first sample
            wanted, self._pending = self._pending, target
            self._apply_pending()
            if wanted != target:
                self._pending = wanted  # still to come, once built
        self._impacts = []
        self._models = [(k_first, self._model)]
        channels = self._emit(k_stop)
        blocks = []
        for i in range(count):
            a, b = i * n_samples, (i + 1) * n_samples
            part = channels if count == 1 else {name: v[a:b] for name, v in channels.items()}
            blocks.append(Block(t0=self._t0 + (k_first + a) / self.sample_rate, sample_rate=self.sample_rate,
                                channels=part, sequence=self._sequence,
                                record=self._record(part, k_first + a, k_first + b)))  # fmt: skip
            self._sequence += 1
        if self._used:
            self._note_recent()
        return blocks

    # ---- internals ---------------------------------------------------------------------------
    def _discretise(self, op: OperatingCondition, key: tuple = (),
                    regime: Regime | None = None) -> DiscreteCycle:  # fmt: skip
        """The discretisation at ``op`` of a cycle with the faulty teeth of ``key`` in mesh and the
        contact state ``regime`` (None: every pair in drive contact, the linear model's)."""
        regime = None if regime == self._all_drive else regime
        if regime is not None:
            self._used[(key, regime)] = self._sequence
        disc = self._cache.get((op, key) if regime is None else (op, key, regime))
        if disc is None:
            base = self._interim_base.get(op)
            disc = self._built(op, key) if regime is None and self._futures else None
            if disc is None:
                model = self._model_of(op, key, regime)
                # (the coast flanks' backlash term is not the load's)
                if base is not None and not model.coasting:
                    disc = self._discretise(base, key, regime).scaled(model)
                elif regime is None:
                    disc = self._build(op, key, self._previous_of(op), model)
                else:
                    disc = DiscreteCycle.build(model, min_points=self.min_points)
            self._store(op, key, disc, regime)
        return disc

    def _model_of(self, op: OperatingCondition, key: tuple, regime: Regime | None) -> LTVModel:
        """The model of ``op`` with the faulty teeth of ``key`` in mesh and the contact state ``regime``:
        the model in force's with other faulty teeth, if it is ``op``'s in that state (a cycle's fault
        key), else made."""
        m = getattr(self, "_model", None)
        if m is not None and m.op is op and m.regime == (self._all_drive if regime is None else regime):
            return m.with_slot_faults(key)
        return self.system.model(op, key, regime)

    def _keys(self, op: OperatingCondition) -> list[tuple]:
        """The fault keys of the cycles ahead under ``op`` (one period of its faults)."""
        faults = tooth_faults(self.system.config.gear_errors, op)
        if not faults:
            return [()]
        schedule = self._faults if faults == self._faults.faults else FaultSchedule(faults, self.system)
        if schedule.growing:
            return list(dict.fromkeys(schedule.keys(self._cycles_done + np.arange(schedule.period))))
        # without growth the keys repeat with the period: the same set whichever cycle comes next
        keys = self._period_keys.get(faults)
        if keys is None:
            keys = self._period_keys[faults] = list(dict.fromkeys(schedule.keys(np.arange(schedule.period))))
        return keys

    def _variants(self, op: OperatingCondition) -> list[Variant]:
        """What a new point ``op`` needs built: its fault keys with every pair in drive contact, and,
        if ``op`` is near the point in force (within NEARBY of its speed and torque), the contact
        states (separations, coast-flank contact) the stepper used lately with those keys. Near a
        contact loss the next point will likely meet them too; built ahead, they are not built on the
        stepping path when it does. A larger step starts a transient of its own, whose contact states
        need not be those before it: it is not kept waiting for them (measured: a cracked tooth's
        step from 100 to 60 N m waited 62 ms for twelve of them, and then met others), and the
        builder's idle time makes them after it (``_later``)."""
        keys = [(key, None) for key in self._keys(op)]
        cur = self._op
        d_speed, d_torque = abs(op.speed - cur.speed), abs(op.torque - cur.torque)
        if d_speed > NEARBY * abs(cur.speed) or d_torque > NEARBY * abs(cur.torque):
            return keys
        known = {key for key, _ in keys}
        return keys + [v for v in self._recent if v[0] in known]

    def _later(self, op: OperatingCondition, variants: list[Variant]) -> list[Variant]:
        """The contact states worth having at ``op`` before they are met, for the builder's idle time:
        the separations from full drive contact (where a transient first lets go: a step of the
        load meets them in its first cycles), each pair alone first, then two at once and so on,
        then those used in the run, with each fault key, less what ``variants`` has. (Measured:
        Example II-B's first step down from 100 to 60 N m let two of its three pairs go at once, a
        build of 6 ms in the block that asked.)"""
        if self.system.contact_law(op) != "nonlinear":
            return []
        drive, coast = self._all_drive
        slots = range(len(drive))
        gone = [g for n in range(1, len(slots) + 1) for g in itertools.combinations(slots, n)]
        separations = [(tuple(i not in g for i in slots), coast) for g in gone]
        have = set(variants)
        out = [(key, r) for r in dict.fromkeys((*separations, *self._seen)) for key in self._keys(op)]
        return [v for v in out if v not in have][:MAX_LATER]

    def _request(self, op: OperatingCondition) -> None:
        variants = self._variants(op)
        self.builder.request(op, variants, self._later(op, variants))

    def _note_recent(self) -> None:
        """Keep the contact states of the last RECENT_BLOCKS blocks (the newest first)."""
        old = self._sequence - RECENT_BLOCKS
        used = self._used = {v: k for v, k in self._used.items() if k >= old}
        self._recent = tuple(sorted(used, key=used.__getitem__, reverse=True)[:MAX_RECENT])
        self._seen = tuple(dict.fromkeys((*(r for _, r in self._recent), *self._seen)))[:MAX_RECENT]

    def _prebuilt(self, op: OperatingCondition, wait: float = 0.0) -> OperatingCondition | None:
        """The operating point to switch to now: ``op`` if its discretisations are at hand, else the
        newest one the builder finished (a step towards it; waiting up to ``wait`` s for the one in
        progress), else None (the current one holds)."""
        keys = self._keys(op)
        if all((op, key) in self._cache for key in keys):
            return op
        self._request(op)
        t0 = time.monotonic()
        got = self.builder.newest(wait)
        self.waited = time.monotonic() - t0
        if got is None:
            return self._interim(op, self._op)
        self._take(*got)
        done = got[0]
        if done == op:
            return op
        # a step towards op (the newest point built), with op's torque at once
        step = self._interim(op, done) or done
        return step if step != self._op else None

    def _interim(self, op: OperatingCondition, point: OperatingCondition) -> OperatingCondition | None:
        """``point`` (in force, or built) with ``op``'s torque, its stiffness and friction at the load
        of ``point`` (see the class docstring), while ``op`` is built; None if the torque does not
        change, or there is no load to scale from."""
        base = self._interim_base.get(point, point)
        # a step: a stream of set-points that moves a little every block is followed by the builds
        # (each interim is one more switch of point, with its models and monodromies per fault key)
        if not torque_step(point, op) or base.stiffness_torque is not None:
            return None
        load = self.system.mesh_torque(base)
        interim = dataclasses.replace(point, torque=op.torque, stiffness_torque=load)
        try:
            if not load > 0 or self.system.mesh_torque(interim) < 0:
                return None
        except ValueError:  # the gear's inertia would drive the pinion at the new torque
            return None
        self._interim_base[interim] = base
        while len(self._interim_base) > 64:  # (oldest first)
            del self._interim_base[next(iter(self._interim_base))]
        return interim

    def _take(self, done: OperatingCondition, arrays: dict) -> None:
        """Cache what the builder made for ``done`` (arrays by variant)."""
        for (key, regime), a in arrays.items():  # (each fault key's drive-contact variant first)
            a = dict(a)
            for k, table in a.pop("tables", {}).items():  # the loaded contact analysis, already done
                self.system.stiffness.seed(table, k)
            if "friction" in a:  # and the friction state (Benedict-Kelley along the path of contact)
                torque, state = a.pop("friction")
                self.system.friction.seed(state, torque=torque, speed=done.speed, oil_temp_c=done.oil_temp_c,
                                          law=done.friction_law, mu=done.mu)  # fmt: skip
            self._store(done, key, DiscreteCycle.from_arrays(self.system.model(done, key, regime), a), regime)

    def _store(self, op: OperatingCondition, key: tuple, disc: DiscreteCycle,
               regime: Regime | None = None) -> None:  # fmt: skip
        """Cache a discretisation; beyond CACHE_BYTES of arrays, the oldest of other operating points
        go, down to three quarters of it (never the point in force: dropping it would rebuild it on
        the stepping path). A run-up meets a new point every block and never again: a cache by
        count (160 entries, 0.4-0.8 GB) grew the process by that much and faulted in new pages for
        every build. A speed family's point (``disc.deferred``) goes as soon as another point is in
        force (``_leave``): a trajectory does not come back to it, and it is made again for a
        fraction of a millisecond if one does; its arrays' memory then serves the next points."""
        entry = (op, key) if regime is None else (op, key, regime)
        size = disc.nbytes
        self._cached_bytes += size - self._sizes.get(entry, 0)
        self._cache[entry] = disc
        self._sizes[entry] = size
        if disc.deferred is not None:
            self._passing.append(entry)
        if self._cached_bytes > CACHE_BYTES:
            cur = getattr(self, "_op", None)
            keep = {cur, self._interim_base.get(cur), self._pending, op}
            for k in [k for k in self._cache if k[0] not in keep]:
                self._evict(k)
                if self._cached_bytes <= 0.75 * CACHE_BYTES:
                    break

    def _evict(self, entry: tuple) -> None:
        if self._cache.pop(entry, None) is not None:
            self._cached_bytes -= self._sizes.pop(entry)

    def _leave(self, op: OperatingCondition) -> None:
        """The speed families' points of other points than ``op`` (now in force) leave the cache."""
        keep = []
        for entry in self._passing:
            if entry[0] is op or entry[0] == op:
                keep.append(entry)
            else:
                self._evict(entry)
        self._passing = keep

    def _cycle_discs(self, cycles: np.ndarray) -> list[DiscreteCycle]:
        """The discretisation of each of the given (absolute) mesh cycles, from the cycle in progress
        on: its faulty teeth in mesh and its contact state (the current one, the pairs moving on by
        one slot per cycle)."""
        keys = self._faults.keys(cycles) if self._faults else [()] * len(cycles)
        if self._regime == self._all_drive:
            # each distinct key looked up once (hashing a key hashes its faults): the keys of a
            # schedule without growth are the same objects cycle after cycle
            found: dict[int, DiscreteCycle] = {}
            return [found.get(id(key)) or found.setdefault(id(key), self._discretise(self._op, key))
                    for key in keys]  # fmt: skip
        return [self._discretise(self._op, key, _shift(self._regime, int(c) - self._cycles_done))
                for key, c in zip(keys, cycles, strict=True)]  # fmt: skip

    def _current_disc(self) -> DiscreteCycle:
        """The discretisation of the mesh cycle in progress."""
        return self._cycle_discs(np.array([self._cycles_done]))[0] if self._per_cycle else self._disc

    @property
    def _per_cycle(self) -> bool:
        """Whether cycles differ (faulty teeth, or a contact state that moves on with the pairs)."""
        return bool(self._faults) or _shift(self._regime, 1) != self._regime

    def check_faults(self, op: OperatingCondition) -> tuple:
        """The tooth faults of ``op``, checked once per distinct set (see :func:`check_operating_point`)."""
        faults = tooth_faults(self.system.config.gear_errors, op)
        if faults in self._checked:  # the faults' checks do not depend on speed or torque
            self.system.check_speed(op)
            self.system.mesh_torque(op)
        else:
            check_operating_point(self.system, op)
            self._checked.add(faults)
        return faults

    def _use(self, op: OperatingCondition) -> None:
        faults = tooth_faults(self.system.config.gear_errors, op)  # checked by check_faults
        if faults != self._faults.faults:
            self._faults = FaultSchedule(faults, self.system, since=self._cycles_done)
        if self.system.contact_law(op) == "linear":
            self._regime = self._all_drive  # (the teeth back in drive contact)
        if op.stiffness_torque is not None and op not in self._interim_base:
            self._interim_base_for(op)
        prev = getattr(self, "_op", None)
        if prev != op:  # the builds announced for the point left: fault keys it did not meet
            self._before = prev
            # (by identity: the points prefetch announces are the objects the engine then sets; an
            # equal one's entries go at the next prefetch, which drops what it does not ask for)
            for k in [k for k in self._futures if k[0] is prev]:
                self._drop(k)
        if prev is not None and prev != op and prev.stiffness_torque is not None:
            for k in [k for k in self._cache if k[0] == prev]:  # an interim's entries go when it does
                self._evict(k)
        if self._passing:
            self._leave(op)
        disc = self._discretise(op, (), self._regime)
        self._op, self._disc, self._model = op, disc, disc.model
        self._nonlinear = disc.model.contact == "nonlinear"
        # contact-state changes whose force stays below this are not switched (no chattering at grazing)
        self._tol = CONTACT_TOLERANCE * max(disc.model.W, 1.0)
        self._lam = self.system.geometry.base_pitch
        self._t_c = disc.model.mesh_period
        self._limit = 1e3 * max(float(disc.model.table.ste.max()), 1e-9)
        self._names = (*channel_names(disc.kS.shape[1]), *_KINEMATIC)

    def _interim_base_for(self, op: OperatingCondition) -> None:
        """For an interim point ``op`` set from outside (a replay of a recorded run): the point whose
        discretisations it scales is the one in force (or the one that scales), where ``op``
        differs from it in its torque alone and its load is ``op``'s stiffness torque, as it was in
        the run. Otherwise ``op``'s discretisations are built (the same to rounding)."""
        cur = getattr(self, "_op", None)
        base = self._interim_base.get(cur, cur)
        if base is None or base.stiffness_torque is not None:
            return
        same = dataclasses.replace(op, torque=base.torque, acceleration=base.acceleration,
                                   stiffness_torque=None)  # fmt: skip
        if same == base and self.system.mesh_torque(base) == op.stiffness_torque > 0:
            self._interim_base[op] = base

    def _anchor(self, t_cycle_start: float) -> None:
        self._t_anchor = self._t_cs = t_cycle_start
        self._cycles = 0

    def _record(self, channels: dict[str, np.ndarray], k_a: int, k_b: int) -> BlockRecord:
        """The record of samples k_a ... k_b-1 (``channels``): the model in force at the first."""
        m = next(model for k, model in reversed(self._models) if k <= k_a)
        cycle = int(channels["mesh_cycle"][0])
        if not self._faults:
            faults = m.faults
        else:  # (the same records block after block unless a fault grows or the eccentricities change)
            sized = self._faults.sized(cycle)
            key = (sized, self._op.pinion_eccentricity_m, self._op.gear_eccentricity_m)
            if self._fault_records[0] != key:
                records = gear_faults(self.system.config.gear_errors, self._op, sized)
                self._fault_records = (key, tuple(records))
            faults = self._fault_records[1]
        pinion, gear = self.system.slot_teeth(cycle)
        slots = len(pinion)
        on = tuple(bool(channels[f"pair{i}_normal_load"][0] > 0) for i in range(slots))
        return BlockRecord(
            op=self._op, friction_law=m.friction.law, mu_mean=m.friction.mu_mean,
            mesh_frequency=1.0 / self._t_c, pinion_eccentricity_m=m.eccentricity[0],
            gear_eccentricity_m=m.eccentricity[1], faults=tuple(faults), mesh_cycle=cycle,
            pinion_teeth=tuple(int(t) for t in pinion), gear_teeth=tuple(int(t) for t in gear),
            pairs_in_contact=on, ltv_model=m, static_mesh_load=float(m.table.total_load),
            mesh_torque=m.torque, drive_torque=m.torque + self.system.bodies.J_p * self._op.acceleration,
            contact=m.contact, impacts=sum(k_a <= k < k_b for k in self._impacts),
            **self._contact_fractions(channels["contact_state"]),
        )  # fmt: skip

    def _contact_fractions(self, state: np.ndarray) -> dict[str, float]:
        """The fractions of samples (``state``: their contact state) in free flight and on the coast
        flanks."""
        if not self._nonlinear:
            return {}
        n = max(state.size, 1)
        return {"separation_fraction": np.count_nonzero(state == 0.0) / n,
                "back_contact_fraction": np.count_nonzero(state < 0.0) / n}  # fmt: skip

    def _emit(self, k_stop: int) -> dict[str, np.ndarray]:
        """Samples self._k ... k_stop-1; advances the state (the anchor to the cycle containing the
        next sample). With unilateral contact, block by block while the contact state holds, else
        from one located contact change to the next."""
        if not self._nonlinear:
            table, span = self._samples(self._k, k_stop)
            self._commit(span)
        else:
            table = self._emit_contact(k_stop)
        return dict(zip(self._names, table.T, strict=True))

    def _samples(self, k_a: int, k_b: int, *, check: bool = False) -> tuple[np.ndarray, _Span]:
        """Samples k_a ... k_b-1 from the anchor, (samples, channels as ``_names``), and their span (the
        state is not advanced: ``_commit`` does). With ``check``, the span has the first sample and
        pair whose contact state the samples contradict (the samples after it are not computed)."""
        n = k_b - k_a
        t, cyc, frac, s = np.empty(n), np.empty(n, dtype=np.int64), np.empty(n), np.empty(n)
        # a sample within _TIE cycles of a cycle's start begins it, whichever anchor it is counted
        # from (rounding would otherwise put it at the end of the cycle before, or at its start)
        sample_phases(k_a, self._t0, self.sample_rate, self._t_cs, self._t_c, self._lam, _TIE,
                      t, cyc, frac, s)  # fmt: skip
        t_next = self._t0 + k_b / self.sample_rate
        adv = max(math.floor((t_next - self._t_cs) / self._t_c + _TIE), 0)
        Z0 = np.empty((max(int(cyc[-1]), adv) + 1, self._z_cs.size))
        z = np.empty((n, self._z_cs.size - 1))
        table = np.empty((n, len(self._names)))
        ste = np.empty(n)
        tol = self._tol if check else math.inf
        if not self._per_cycle:
            discs = None
            self._disc.cycle_starts(self._z_cs, Z0)
            hit = self._disc.sample(np.arange(n), s, cyc, Z0, tol, z, table, ste)
        else:  # each cycle with the discretisation of its faulty teeth and contact state
            discs = self._cycle_discs(self._cycles_done + np.arange(Z0.shape[0]))
            Z0[0] = self._z_cs
            runs = [0]  # the first cycle of each run of cycles on one discretisation, and the end
            runs += [c for c in range(1, len(discs)) if discs[c] is not discs[c - 1]] + [len(discs)]
            for a, b in itertools.pairwise(runs):
                discs[a].cycle_starts(Z0[a], Z0[a : b + 1] if b < len(discs) else Z0[a:b])
            hit = (-1, -1)
            bounds = np.searchsorted(cyc, runs)
            for a, (lo, hi) in zip(runs, itertools.pairwise(bounds.tolist()), strict=False):
                if lo < hi:  # (samples after a contradiction are not used: none computed)
                    hit = discs[a].sample(np.arange(lo, hi), s, cyc, Z0, tol, z, table, ste)
                    if hit[0] >= 0:
                        break
        m = hit[0] if hit[0] >= 0 else n  # the samples computed (none after a contact change)
        q = z[:m, : self._model.n_dof]
        if q.size and not np.abs(q).max() <= self._limit:  # (NaN too)
            raise DivergenceError(
                f"the state ran away at t = {t[0]:.6f}..{t[-1]:.6f} s "
                f"(|q| max {np.abs(q).max():.3g} m, limit {self._limit:.3g} m)"
            )
        rot = self._rot0 + self._op.speed * (t[:m] - self._t_cs)
        kin = table[:m, -len(_KINEMATIC) :]
        kin[:, 0] = rot + table[:m, _PINION_ANGLE]
        kin[:, 1] = rot / self.system.geometry.gear_ratio + table[:m, _PINION_ANGLE + 1]
        kin[:, 2] = frac[:m]
        kin[:, 3] = self._cycles_done + cyc[:m]
        kin[:, 4] = ste[:m]
        return table, _Span(t=t, cyc=cyc, s=s, z=z, Z0=Z0, adv=adv, k_b=k_b, hit=hit, discs=discs)

    def _commit(self, span: _Span) -> None:
        """Advance to sample span.k_b: the anchor to the cycle containing it."""
        if self._spans is not None:
            self._spans.append(span)
        adv = span.adv
        # Keep the cycle containing the next sample as the anchor.
        self._advance_anchor(adv)
        self._z_cs = span.Z0[adv]
        self._k = span.k_b
        if adv and self._regime != self._all_drive:
            self._set_regime(_shift(self._regime, adv))

    def _advance_anchor(self, cycles: int) -> None:
        """Move the anchor ``cycles`` mesh cycles on (the state there is the caller's)."""
        self._cycles_done += cycles
        self._rot0 += self._op.speed * cycles * self._t_c
        self._cycles += cycles
        self._t_cs = self._t_anchor + self._cycles * self._t_c  # no accumulated rounding

    def _set_regime(self, regime: Regime) -> None:
        if regime != self._regime:
            self._regime = regime
            self._disc = self._discretise(self._op, (), regime)
            self._model = self._disc.model

    # ---- unilateral contact --------------------------------------------------------------------
    def _emit_contact(self, k_stop: int) -> np.ndarray:
        """Samples self._k ... k_stop-1 under unilateral contact: each span of samples on the exact
        discretisation of the contact state in force, checked sample by sample; at the first sample
        that contradicts it (a pair in contact pulling, a separated one compressed), the change is
        located between samples, the state there taken exactly, and the new contact state's
        discretisation continues from it (the mesh phase unchanged)."""
        parts = []
        events = 0
        n = k_stop - self._k
        # a change may lie after the last sample emitted (and the last change), also before this block
        t_seg = max(self._last_change, self.time - 1.0 / self.sample_rate)
        while True:
            table, span = self._samples(self._k, min(k_stop, self._k + self._chunk), check=True)
            first, pair = span.hit
            if first < 0:  # the contact state held through the span
                parts.append(table)
                self._commit(span)
                if self._model is not self._models[-1][1]:  # the contact state renumbered to the new anchor
                    self._models.append((self._k, self._model))
                self._chunk = min(2 * self._chunk, _MAX_CHUNK)
                if self._k >= k_stop:
                    break
                continue
            # of the pairs the sample contradicts, the one whose change came first
            t_sw, c_sw, regime, impact = min(
                (self._locate_change(span, first, p, t_seg) for p in self._contradicted(span, first, pair)),
                key=lambda change: change[0],
            )
            keep = int(np.count_nonzero(span.t < t_sw))
            if keep:
                parts.append(table[:keep])
            self._change_contact(span, t_sw, c_sw, regime)
            self._spans = None  # (no states within the pass)
            self._k += keep
            self._models.append((self._k, self._model))
            if impact:
                self._impacts.append(self._k)
            t_seg = self._last_change = t_sw
            events += 1
            per_cycle = self._t_c * self.sample_rate
            self._chunk = max(int(per_cycle), 8)
            limit = 64 + int(32 * n / per_cycle)
            if events > limit:
                raise DivergenceError(
                    f"the contact state changed more than {limit} times in {n} samples near t = {t_sw:.6f} s "
                    "(chattering)"
                )
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    def _contradicted(self, span: _Span, first: int, pair: int) -> list[int]:
        """The pairs whose contact state sample ``first`` of the span contradicts beyond the tolerance
        (``pair`` is the first of them)."""
        c = int(span.cyc[first])
        disc = self._span_disc(span, c)
        regime = _shift(self._regime, c)
        states = (*regime[0], *regime[1])
        j, theta = disc.locate(span.s[first : first + 1])
        z = np.ascontiguousarray(span.z[first : first + 1])
        out = [pair]
        for p in range(pair + 1, len(states)):
            m = float(disc.margins(j, theta, z, p)[0])
            if (states[p] and m < -self._tol) or (not states[p] and m > self._tol):
                out.append(p)
        return out

    def _span_disc(self, span: _Span, c: int) -> DiscreteCycle:
        return self._disc if span.discs is None else span.discs[c]

    def _margins(self, disc: DiscreteCycle, Z0: np.ndarray, s: np.ndarray, pair: int) -> np.ndarray:
        """The contact margin [N] (``DiscreteCycle.margins``) of one pair at phases s of the cycle that
        starts in state Z0 (augmented)."""
        return disc.cycle_margins(np.ascontiguousarray(Z0), s, pair)

    def _locate_change(self, span: _Span, first: int, pair: int,
                       t_seg: float) -> tuple[float, int, Regime, bool]:  # fmt: skip
        """(instant, cycle offset from the anchor, new contact state, whether a flank closes: an
        impact) of the contact change that sample ``first`` of the span shows for ``pair``: after the
        last sample (and ``t_seg``) at which the pair's margin still had the sign of its state, where
        the margin crosses zero, to 1e-7 of a sample period (nested 33-point grids on the cubic
        Hermite state, then the secant). The change may lie in the cycle before the sample's, where
        the same pair sat one slot further on."""
        c, p = int(span.cyc[first]), pair
        hi = float(span.t[first])
        regime = _shift(self._regime, c)
        nd = len(regime[0])
        on = regime[0][pair] if pair < nd else regime[1][pair - nd]
        while True:
            t_c0 = self._t_cs + c * self._t_c  # start of cycle c
            lo = self._last_right(span, c, p, on, max(t_seg, t_c0), hi)
            last = nd - 1 if p < nd else nd + len(regime[1]) - 1
            if lo is not None or c == 0 or p == last or t_seg >= t_c0:
                break
            c, p, hi = c - 1, p + 1, t_c0  # still wrong where cycle c starts: look in the one before
        t_c0 = self._t_cs + c * self._t_c
        disc, z0 = self._span_disc(span, c), span.Z0[c]

        def wrong(m):
            return m < 0.0 if on else m > 0.0

        def phase(t):
            return np.clip((np.asarray(t, dtype=float) - t_c0) / self._t_c, 0.0, 1.0) * self._lam

        if lo is None:  # wrong (within the tolerance) from where the search may start: change there
            lo = hi = max(t_seg, t_c0)
        m_lo = float(self._margins(disc, z0, phase([lo]), p)[0])
        m_hi = float(self._margins(disc, z0, phase([hi]), p)[0])
        lo, hi, m_lo, m_hi = disc.crossing(np.ascontiguousarray(z0), t_c0, lo, hi, m_lo, m_hi, on,
                                           1e-7 / self.sample_rate, p)  # fmt: skip
        t_sw = hi if m_lo == m_hi or not wrong(m_hi) else lo + (hi - lo) * m_lo / (m_lo - m_hi)
        # the new state: the pair flips; a flank that closes (compression crossing zero) brings all
        # its pairs in mesh into contact at once, as they share the compression
        regime = _shift(self._regime, c)
        drive, coast = (list(regime[0]), list(regime[1]))
        flank, idx = (drive, p) if p < nd else (coast, p - nd)
        flank[idx] = not on
        impact = False
        if not on:
            j, theta = disc.locate(phase([hi]))
            z = disc.states(j, theta, np.zeros(1, dtype=np.int64), z0.reshape(1, -1).copy())
            _, dd, _, db = disc.model.compressions(z[0])
            if (dd if p < nd else db) > 0:
                impact = True
                first_pair = 0 if p < nd else nd
                for i in range(len(flank)):
                    if disc.margins(j, theta, z, first_pair + i)[0] > 0:
                        flank[i] = True
        return float(t_sw), c, (tuple(drive), tuple(coast)), impact

    def _last_right(self, span: _Span, c: int, p: int, on: bool, lo: float, hi: float) -> float | None:
        """The last instant in [lo, hi) of cycle c at which pair p's margin had the sign of its state
        ``on``: the last such sample, else lo itself if it has it, else None."""
        disc, z0 = self._span_disc(span, c), span.Z0[c]
        before = np.flatnonzero((span.cyc == c) & (span.t >= lo) & (span.t < hi))
        if before.size:
            m = self._margins(disc, z0, span.s[before], p)
            good = np.flatnonzero(m >= 0.0 if on else m <= 0.0)
            if good.size:
                return float(span.t[before[good[-1]]])
        t_c0 = self._t_cs + c * self._t_c
        m = float(self._margins(disc, z0, np.clip([(lo - t_c0) / self._t_c], 0.0, 1.0) * self._lam, p)[0])
        return lo if (m >= 0.0 if on else m <= 0.0) else None

    def _change_contact(self, span: _Span, t_sw: float, c: int, regime: Regime) -> None:
        """Switch to contact state ``regime`` at t_sw, in cycle c of the span: the state there (the old
        discretisation's ``transition``), the anchor moved to that cycle with a virtual cycle start
        from which the new state's discretisation reaches it."""
        old = self._span_disc(span, c)
        s_sw = min(max((t_sw - self._t_cs - c * self._t_c) / self._t_c, 0.0), 1.0) * self._lam
        z = old.transition(s_sw) @ span.Z0[c]
        self._advance_anchor(c)
        self._set_regime(regime)
        self._restart(z, s_sw)
        self.contact_events += 1

    def _restart(self, z: np.ndarray, s: float) -> None:
        """Continue from state z at roll distance s of the cycle in progress, under the discretisation
        now in force: the virtual cycle start from which it reaches z at s."""
        self._z_cs = np.linalg.solve(self._current_disc().transition(s), z)
        self._z_cs[-1] = 1.0

    def _apply_pending(self) -> None:
        """Switch to the pending operating point at the next sample, where the anchor's cycle is in
        progress: the state there (``DiscreteCycle.transition``), the new model continuing from it,
        the phase continuous."""
        op, self._pending = self._pending, None
        t_sw = self.time
        s_sw = min((t_sw - self._t_cs) / self._t_c, 1.0) * self._lam
        # The state at the switch, on the old discretisation.
        old = self._current_disc()
        z = old.transition(s_sw) @ self._z_cs
        self._rot0 += self._op.speed * (t_sw - self._t_cs)
        old_model = self._model
        self._use(op)
        m = self._model
        if m.n_osc != old_model.n_osc:  # gear errors switched on or off: the shaft oscillators
            N = m.n_dof
            w = m.oscillator(self._rot0, self._rot0 / self.system.geometry.gear_ratio)
            z = np.concatenate([z[: 2 * N], w, [1.0]])
        self._restart(z, s_sw)
        self._anchor(t_sw - s_sw / self._lam * self._t_c)
        self._rot0 -= self._op.speed * (t_sw - self._t_cs)


def _formed(disc: DiscreteCycle, form: Callable[[], object], switch: bool) -> DiscreteCycle:
    """A speed family's point made by ``Stepper.prefetch``, its node products formed, and with
    ``switch`` what a block switch asks of it (by a build thread, ahead, or by the stepping thread
    if it comes first: either does it once)."""
    form()
    return disc.ready() if switch else disc


def _form_all(tasks: list[Callable[[], DiscreteCycle]]) -> None:
    for task in tasks:
        task()


def check_operating_point(system: GearSystem, op: OperatingCondition) -> tuple:
    """The tooth faults of ``op``; ValueError if its speed is below the model's minimum, its
    deceleration more than the load holds, or a fault names a tooth that does not exist or leaves
    part of the cycle without load-carrying contact (in any slot, at its largest). Reads
    ``system`` only (its stiffness model caches tables)."""
    system.check_speed(op)
    system.mesh_torque(op)
    faults = tooth_faults(system.config.gear_errors, op)
    check_tooth_faults(system.config, faults, "tooth_faults")
    # whether some pair can carry load everywhere does not depend on the torque
    for f in faults:
        grown = f.at_load_cycles(10**9)
        for slot in range(system.stiffness.slot_offsets.size):
            system.stiffness.cycle_table(op.torque, ((slot, grown),))
    return faults
