"""The discretisations of a speed trajectory's points from a family of exact ones (run-ups).

On a run-up or coast-down every block has a new pinion speed, and an exact discretisation of its
mesh cycle costs several milliseconds: a Magnus exponential on each of 256-1024 intervals. The
speed enters those transitions smoothly, through the intervals' durations (the mesh period t_c)
and the friction (Benedict-Kelley depends on the sliding speeds); the node grid depends on the
load alone. So a point between four *members*, exact discretisations on one node grid at mesh
periods t_c = GRID_RATIO ** k seconds (integers k), takes each interval's transition, and the
matrices at its ends, as the cubic Lagrange interpolant in t_c of the members' (a 5 % grid: the
exact build's arrays to about 3e-7, against the 1e-4 the trajectory tests allow), and forms its
node products from them (about 0.2 ms at 514 intervals); its samples take their states from its
node states (``DeferredHermite``), and a fault key's point shares the healthy point's products
where their transitions agree (``FaultCycle``). Members are built once per family and grid point,
as the trajectory reaches them, and kept on disk for the next run (``disk_cache``).

A point takes its discretisation from a family when its drive accelerates (``acceleration`` not 0)
and the point before it, if any, differs from it in speed alone (:func:`family_op`): the blocks of
a ramp or of a profile's linear segment, the first of a run that starts on one too. A standing
point, a step, a change of torque, oil temperature or acceleration, and the contact-state variants
of the nonlinear contact keep exact builds.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import threading
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ._kernels import (
    cycle_exponentials,
    interpolated_hermite,
    interpolated_products,
    sample_cycle_direct,
    shared_walk,
)
from .discretisation import EPS, CycleParts, DiscreteCycle, cell_starts, uniform_intervals
from .disk_cache import ArrayStore
from .model import GearSystem, LTVModel, OperatingCondition

__all__ = ["GRID_RATIO", "SpeedFamilies", "family_op", "form_together"]

GRID_RATIO = 1.05  # the members' mesh periods: t_c = GRID_RATIO ** k [s]
_FIELDS = ("nodes", "d", "k", "mus", "kc", "E", "agree")  # a member's stored arrays (``_Member.arrays``)
RECENT_POINTS = 16  # healthy points whose node products their fault keys' points share (FaultCycle)
RECENT_CELLS = 16  # the grid cells' shared parts kept (their members with them, beyond FAMILY_BYTES)
_NOT_MADE = object()  # (what would have to be built: ``SpeedFamilies._cell``)
FAMILY_BYTES = 64 << 20  # the members kept (about 40 at 512 intervals), the least recently used go


def family_op(op: OperatingCondition) -> OperatingCondition:
    """What the points of one family share: ``op`` at speed 1 rad/s, its acceleration to nine
    significant digits and its torque to twelve (a ramp's blocks differ there by rounding, the
    block means of a profile's speed and torque: it changes the mesh torque by about 1e-12 of
    itself)."""
    return dataclasses.replace(op, speed=1.0, torque=float(f"{op.torque:.12g}"),
                               acceleration=float(f"{op.acceleration:.9g}"))  # fmt: skip


@dataclass
class _Member:
    """One grid point's discretisation as its points use it: its node grid (M uniform intervals and
    the model's breakpoints), balancing powers d, the pair terms at the interval ends (k, mus, kc as
    in :class:`CycleParts`), and each interval's transition E but its last row (P, n-1, n; the last
    is the augmented constant's, e_n, in every member; a point's A at the interval ends comes from
    its own pair terms there, ``DeferredHermite``). A fault key's member also knows the intervals a
    to b-1 outside which its transitions are the healthy key's member's bit for bit (``agree``
    [a, b]; the healthy key's own: [P, P]; on another grid: [0, P])."""

    M: int
    nodes: np.ndarray
    d: np.ndarray
    k: np.ndarray
    mus: np.ndarray
    kc: np.ndarray
    E: np.ndarray
    agree: np.ndarray

    @property
    def nbytes(self) -> int:
        return self.E.nbytes

    @cached_property
    def cell_first(self) -> np.ndarray:
        """(``discretisation.cell_starts`` of its grid: every point on it shares them.)"""
        return cell_starts(self.nodes, self.M)

    @property
    def arrays(self) -> tuple[np.ndarray, ...]:
        """What the disk keeps of it (:meth:`of_arrays` makes it again)."""
        return tuple(getattr(self, f) for f in _FIELDS)

    @classmethod
    def of_arrays(cls, M: int, arrays: list[np.ndarray]) -> _Member:
        """(E as it is, read-only: the store's mapped file; the small arrays copied, as a built
        member's, for the kernels that take them writable.)"""
        fields = dict(zip(_FIELDS, arrays, strict=True))
        return cls(M, **{f: a if f == "E" else np.array(a) for f, a in fields.items()})

    def parts(self, model: LTVModel, dt: np.ndarray, mus: np.ndarray) -> CycleParts:
        """The parts of a point of ``model`` on this member's grid (intervals dt, friction mus), as a
        discretisation takes them (without the A the point never evaluates)."""
        none = self.E[:0]
        return CycleParts(model=model, M=self.M, nodes=self.nodes, dt=dt, A1=none, A2=none, As=none, Ae=none,
                          d=self.d, hermite=True, k=self.k, mus=mus, kc=self.kc)  # fmt: skip


@dataclass
class _Point:
    """What a point's fault keys share: its family (``family_op``), its mesh period t_c [s], the grid
    point k below it (t_c in [GRID_RATIO^k, GRID_RATIO^(k+1)) s), the four members' weights w (the
    cubic Lagrange basis at t_c of grid points k-1 ... k+2), and the rows of its augmented A that
    do not vary and what makes those that do (``DeferredHermite``: set by its first key's
    discretisation)."""

    family: OperatingCondition
    t_c: float
    k: int
    w: np.ndarray
    base: np.ndarray | None = None
    rows: tuple | None = None  # (``DeferredHermite``'s rows and terms)


class _Products:
    """A point's node products P (P+1, n, n) on ``nodes``, from four members' transitions E weighted
    by w, formed in place by the first thread that asks (``form``; the others wait for it): a build
    thread ahead of the block that needs them (a compiled call that releases the interpreter), or
    the stepping thread. Its discretisations hold P before it is formed."""

    def __init__(self, w: np.ndarray, E: tuple[np.ndarray, ...], nodes: np.ndarray) -> None:
        self._w, self._E = w, E
        n = E[0].shape[2]
        self.P = np.empty((nodes.size, n, n))
        self._lock = threading.Lock()
        self._formed = False

    def form(self) -> np.ndarray:
        if not self._formed:
            with self._lock:
                if not self._formed:
                    interpolated_products(self._w, *self._E, self.P)
                    self._formed = True
        return self.P


def form_together(products: Sequence[_Products]) -> None:
    """Form the node products of several points in turn (those not formed yet): a build thread's
    task, one for a few points. (Not one compiled call for them all: the typed lists it would take
    cost a new process 0.56 s the first time.)"""
    for p in products:
        p.form()


def _products(w: np.ndarray, E: tuple[np.ndarray, ...], nodes: np.ndarray) -> np.ndarray:
    """The node products (P+1, n, n) on ``nodes`` of four members' transitions E weighted by w."""
    return _Products(w, E, nodes).form()


@dataclass
class _Cell:
    """What the points of one fault key between two grid points share: the four members (grid
    points k-1 ... k+2) and their signed friction coefficients side by side, the intervals' lengths
    over the base pitch (their durations over the mesh period), their transitions' streams, and for
    a fault key, the healthy key's members and the intervals a to b-1 outside which they agree
    (``FaultCycle``; None: no sharing)."""

    members: list[_Member]
    mus: np.ndarray  # (4, 2 P slots): the members' ``mus`` flat (a point's are their weighted sum)
    ds: np.ndarray
    E: tuple[np.ndarray, ...]
    healthy: list[_Member] | None
    agree: tuple[int, int] | None


def _agreement(E: np.ndarray, healthy: _Member | None) -> np.ndarray:
    """[a, b] (float64, as stored): the intervals a to b-1 outside which the transitions E of a fault
    key's member are those of the healthy key's member at its grid point bit for bit."""
    P = E.shape[0]
    if healthy is None or healthy.E.shape != E.shape:
        return np.array([0.0, P])
    at = np.flatnonzero((E != healthy.E).any(axis=(1, 2)))
    return np.array([at[0], at[-1] + 1.0]) if at.size else np.array([float(P), P])


@dataclass
class DeferredHermite:
    """What a family point's samples take instead of its Hermite coefficients: its node grid, the
    pair terms at its intervals' ends (k and signed friction mus at the starts and the ends, as the
    discretisation's kS, kE, musS, musE) and the model's constants that make the accelerations' rows
    of A there from them (``rows``: the drive slots in contact, g, the bearings' K and C, the
    eccentricities' excitation exc and exc R; ``terms``: the slot offsets, the pair terms'
    constants and EPS, the masses, the forcing: ``_kernels._end_columns``, ``_accelerations``),
    the point's rows of A that do not vary (``base``, ``LTVModel.fixed_rows``) and the intervals'
    durations dt [s]. Its samples' states are the coefficients' interpolant applied to the node
    states (``_kernels.sample_cycle_direct``): a block samples a cycle at a few hundred phases (a
    fault key's cycle at a few tens) of its 256-1024 intervals, and one interval's coefficients
    cost two of its node products. The coefficients themselves are formed interval by interval
    where asked (``fill``: a block switch's state, the nonlinear contact's margins)."""

    nodes: np.ndarray
    ends: tuple[np.ndarray, ...]  # kS, kE, musS, musE (P, slots)
    rows: tuple[np.ndarray, ...]
    terms: tuple[np.ndarray, ...]
    base: np.ndarray
    dt: np.ndarray
    done: np.ndarray = dataclasses.field(init=False)  # (P,) the intervals formed

    def __post_init__(self) -> None:
        self.done = np.zeros(self.dt.size, dtype=bool)

    @property
    def arrays(self) -> tuple:
        """(What ``sample_cycle_direct`` takes after the node products.)"""
        return (*self.terms, self.base, self.dt)

    @property
    def hermite_args(self) -> tuple:
        """(What ``interpolated_hermite`` and ``deferred_transition`` take after the grid.)"""
        return (*self.ends, *self.rows, *self.terms, self.base, self.dt)

    def fill(self, j: np.ndarray, P: np.ndarray, C: np.ndarray) -> None:
        interpolated_hermite(j, self.done, self.nodes, *self.hermite_args, P, C)


def _row_constants(model: LTVModel) -> tuple[tuple, tuple]:
    """``DeferredHermite``'s rows and terms of ``model`` (as its ``_kernel_arguments`` has them)."""
    sysm, geo, b = model.system, model.system.geometry, model.system.bodies
    consts = np.array([geo.L_XA, geo.L_XY, b.J_g * geo.r_bp, b.J_p * geo.r_bg, sysm.D,
                       2.0 * sysm.config.pair.mesh_damping_ratio, sysm.J_e, EPS])  # fmt: skip
    excR = model.contact_args[5]  # (exc R)
    return ((model.drive_on, model.g, model.K_bear, model.C_bear, model.exc, excR),
            (model.table.offsets, consts, model.mass, model.forcing))  # fmt: skip


class FaultCycle:
    """A fault key's point on a speed trajectory: a cycle whose interval transitions are the healthy
    key's at the same point but on intervals a to b-1, where the faulty tooth changes the mesh (its
    members' transitions are the healthy members' there bit for bit; measured for a root crack:
    the last 22 of 514 intervals with the crack entering the mesh, the first 315 with it leaving,
    all while it is in mid-mesh). A block meets such a cycle once or twice. Its node states are
    the healthy key's node products applied to its start state up to node a, its own transitions
    (four members' weighted) to node b, and the healthy key's again after (``_kernels.shared_walk``):
    a vector along (b - a) intervals instead of the matrix products along all of them, and its
    samples' states the Hermite interpolant between them (``sample_cycle_direct``). What else is
    asked of it (the transition to a phase at a block switch, a steady state, the nonlinear contact's
    margins, ...) is its :class:`DiscreteCycle`'s, formed when first asked (``full``)."""

    def __init__(self, shell: DiscreteCycle, P_h: np.ndarray, a: int, b: int, w: np.ndarray,
                 E: tuple[np.ndarray, ...]) -> None:  # fmt: skip
        """``shell``: the point's discretisation without node products (P, C and monodromy None; its
        ``deferred`` the members' A and the intervals), P_h the healthy key's node products."""
        self._shell, self._P_h, self._a, self._b, self._w, self._E = shell, P_h, a, b, w, E
        self.model, self.deferred, self.forcing = shell.model, shell.deferred, 1.0
        self._full: DiscreteCycle | None = None
        self._forming = threading.Lock()
        self._walks: dict[bytes, np.ndarray] = {}  # start state -> node states (the last two)

    @property
    def full(self) -> DiscreteCycle:
        """Its discretisation with node products and Hermite coefficients (the members' transitions
        weighted along every interval, as a healthy point's)."""
        if self._full is None:
            with self._forming:  # (a build thread may be forming it)
                if self._full is None:
                    sh = self._shell
                    P = _products(self._w, self._E, sh.s_nodes)
                    n = P.shape[1]
                    C = np.empty((sh.intervals, n - 1, 4 * n))
                    self._full = dataclasses.replace(sh, P=P, C=C, monodromy=P[-1])
        return self._full

    def ready(self) -> FaultCycle:
        """Itself, its own node products formed (a block switch's transition asks for them)."""
        self.full  # noqa: B018
        return self

    def __getattr__(self, name: str):
        if "_shell" not in self.__dict__:  # (not made yet: a copy being made)
            raise AttributeError(name)
        return getattr(self.full, name)

    @property
    def nbytes(self) -> int:
        """(Its node products are the healthy point's until it forms its own.)"""
        return 0 if self._full is None else self._full.nbytes

    def nodes(self, z0: np.ndarray) -> np.ndarray:
        """The augmented node states (P+1, n) of the cycle that starts in z0."""
        key = z0.tobytes()
        out = self._walks.get(key)
        if out is None:
            out = np.empty((self._P_h.shape[0], z0.size))
            shared_walk(np.ascontiguousarray(z0), self._P_h, self._a, self._b, self._w, *self._E, out)
            if len(self._walks) >= 2:
                self._walks.pop(next(iter(self._walks)))
            self._walks[key] = out
        return out

    def cycle_starts(self, z0: np.ndarray, out: np.ndarray) -> None:
        out[0] = z0
        for c in range(1, out.shape[0]):
            out[c] = self.nodes(out[c - 1])[-1]

    def sample(self, sel: np.ndarray, s: np.ndarray, cyc: np.ndarray, Z0: np.ndarray, tol: float,
               z: np.ndarray, table: np.ndarray, ste: np.ndarray) -> tuple[int, int]:  # fmt: skip
        """``DiscreteCycle.sample``, in one compiled call: its cycles' node states side by side, as
        the columns of node "products" (P+1, n, cycles) applied to unit states."""
        picked = cyc[sel]  # (in time order)
        column = np.zeros(cyc.size, dtype=np.int64)
        if picked[0] == picked[-1]:  # one cycle (a key recurs once a revolution: a block meets it once)
            cycles = picked[:1]
            nodes = self.nodes(Z0[cycles[0]])
            nodes = nodes.reshape(*nodes.shape, 1)
        else:
            cycles = picked[np.flatnonzero(np.diff(picked, prepend=-1))]
            nodes = np.stack([self.nodes(Z0[c]) for c in cycles], axis=2)
            column[sel] = np.searchsorted(cycles, picked)
        args = self._shell._sample_args
        hit = np.full(2, -1, dtype=np.int64)
        sample_cycle_direct(sel, s, column, np.eye(cycles.size), 1.0, *args[:3], nodes, *self.deferred.arrays,
                            *args[4:], tol, z, table, ste, hit)  # fmt: skip
        return int(hit[0]), int(hit[1])


class SpeedFamilies:
    """The members of every family a run meets, for its points' discretisations (:meth:`disc`);
    any thread may ask."""

    def __init__(self, system: GearSystem, *, min_points: int = 256, max_points: int = 4096,
                 store: ArrayStore | None = None) -> None:  # fmt: skip
        """``store``: where members and spectral radii are kept between runs (None: nowhere)."""
        self.system = system
        self.min_points = min_points
        self.max_points = max_points
        self.store = store
        self._config: str | None = None  # the configuration's digest, the stored names' first part
        self._tags: dict[tuple, str] = {}  # (family, fault key) -> its part of the stored names
        self._members: OrderedDict[tuple, _Member] = OrderedDict()
        self._bytes = 0
        self._radius: dict[tuple, dict[int, float]] = {}  # (family, fault key) -> k -> rho(A) there
        self._lock = threading.Lock()
        self._building: dict[tuple, threading.Lock] = {}
        self.built = 0  # members built so far
        self.loaded = 0  # ... and taken from the store
        self._products: OrderedDict[OperatingCondition, _Products] = OrderedDict()  # healthy points'
        self._cells: OrderedDict[tuple, _Cell | None] = OrderedDict()  # (family, key, M, k) -> its cell
        self._models: OrderedDict[OperatingCondition, LTVModel] = OrderedDict()  # points' healthy models
        self._points: OrderedDict[OperatingCondition, _Point] = OrderedDict()
        self._families: dict[OperatingCondition, OperatingCondition] = {}  # family_op -> its one object

    def disc(self, op: OperatingCondition, key: tuple, previous: OperatingCondition | None,
             model: LTVModel | None = None) -> DiscreteCycle | None:  # fmt: skip
        """The discretisation of ``op`` (every pair in drive contact, the faulty teeth of ``key`` in
        mesh; ``model``: its model, if made already) from its family, if it follows ``previous`` (None:
        the run's first point) on a speed trajectory (see the module docstring) and its members can be
        built; else None (an exact build is the way)."""
        made = self._disc(op, key, previous, model)
        if made is None:
            return None
        made[1].form()
        return made[0]

    def ahead(self, op: OperatingCondition, key: tuple,
              previous: OperatingCondition | None) -> tuple[DiscreteCycle, _Products] | None:
        """``disc`` but its node products, and what forms them (``_Products.form``, ``form_together``:
        for a build thread, the point's compiled part, all but a little of its cost; the
        discretisation must not be used before)."""
        return self._disc(op, key, previous, None, build=False)

    def _disc(self, op: OperatingCondition, key: tuple, previous: OperatingCondition | None,
              model: LTVModel | None, *, build: bool = True) -> tuple[DiscreteCycle, _Products] | None:
        """(Without ``build``, None if a member would have to be built: a build thread makes the
        point instead, building them.)"""
        if op.acceleration == 0.0 or (previous is not None and op.speed == previous.speed):
            return None
        point = self._point(op)
        if previous is not None and point.family != self._point(previous).family:
            return None
        try:
            cell = self._cell(point.family, key, point.t_c, point.k, build=build)
        except ValueError:  # a member's speed outside the model's range
            return None
        if cell is None or cell is _NOT_MADE:
            return None
        members, w = cell.members, point.w
        first = members[1]
        dt = cell.ds * point.t_c
        mus = (w @ cell.mus).reshape(first.mus.shape)
        model = self._point_model(op, key) if model is None else model
        if point.base is None:  # (what a point's keys share)
            point.base, point.rows = model.fixed_rows(), _row_constants(model)
        ends = (first.k[0], first.k[1], mus[0], mus[1])
        deferred = DeferredHermite(first.nodes, ends, *point.rows, point.base, dt)
        parts = first.parts(model, dt, mus)
        if cell.healthy is not None:  # a fault key's
            shell = DiscreteCycle.of_parts(parts, None, None, deferred=deferred, cell_first=first.cell_first)
            products = self._healthy_products(op, w, cell.healthy)
            return FaultCycle(shell, products.P, *cell.agree, w, cell.E), products
        products = _Products(w, cell.E, first.nodes) if key else self._healthy_products(op, w, members)
        n = products.P.shape[1]
        C = np.empty((dt.size, n - 1, 4 * n))  # (its pages taken as its intervals are formed)
        disc = DiscreteCycle.of_parts(parts, products.P, C, deferred=deferred, cell_first=first.cell_first)
        return disc, products

    def _point(self, op: OperatingCondition) -> _Point:
        """What the fault keys of the point ``op`` share (the last few points' kept)."""
        with self._lock:
            point = self._points.get(op)
        if point is None:
            t_c = self.system.geometry.mesh_period(op.speed)
            k = math.floor(math.log(t_c) / math.log(GRID_RATIO))
            grid = [GRID_RATIO**i for i in range(k - 1, k + 3)]
            w = np.array([math.prod((t_c - grid[m]) / (grid[i] - grid[m]) for m in range(4) if m != i)
                          for i in range(4)])  # fmt: skip
            family = family_op(op)
            with self._lock:
                # one object per family: the tables keyed by it then find it by identity (an equality
                # test compares every field, the tooth faults' too: microseconds, several a point)
                point = _Point(self._families.setdefault(family, family), t_c, k, w)
                self._points[op] = point
                while len(self._points) > RECENT_POINTS:
                    self._points.popitem(last=False)
        return point

    def _point_model(self, op: OperatingCondition, key: tuple) -> LTVModel:
        """The model of ``op`` with the faulty teeth of ``key`` in mesh: its healthy model's with them
        (``LTVModel.with_slot_faults``; the last few points' healthy models kept)."""
        with self._lock:
            base = self._models.get(op)
        if base is None:
            base = self.system.model(op)
            with self._lock:
                self._models[op] = base
                while len(self._models) > RECENT_POINTS:
                    self._models.popitem(last=False)
        return base.with_slot_faults(key)

    def _cell(self, family: OperatingCondition, key: tuple, t_c: float, k: int, *,
              build: bool = True) -> _Cell | None:  # fmt: skip
        """What the points of ``key`` with mesh periods in [1.05^k, 1.05^(k+1)) s share, or None if
        one of its members has no Hermite coefficients or their grids differ (without ``build``,
        _NOT_MADE if one of its members or spectral radii is neither in memory nor stored)."""
        rho = self._spectral_radius(family, key, k, build=build)
        if rho is _NOT_MADE:
            return _NOT_MADE
        M = uniform_intervals(rho, t_c, self.min_points, self.max_points)
        name = (family, key, M, k)
        with self._lock:
            if name in self._cells:
                self._cells.move_to_end(name)
                return self._cells[name]
        if not build and any(self._member(family, kk, M, i, build=False) is _NOT_MADE
                             for kk in dict.fromkeys((key, ())) for i in range(k - 1, k + 3)):  # fmt: skip
            return _NOT_MADE
        members = [self._member(family, key, M, i) for i in range(k - 1, k + 3)]
        if any(m is None for m in members) or any(not np.array_equal(m.nodes, members[1].nodes)
                                                  for m in members):  # fmt: skip
            cell = None
        else:
            healthy, agree = None, None
            if key:
                healthy = [self._member(family, (), M, i) for i in range(k - 1, k + 3)]
                if all(h is not None and np.array_equal(h.nodes, m.nodes)
                       for h, m in zip(healthy, members, strict=True)):  # fmt: skip
                    agree = (int(min(m.agree[0] for m in members)), int(max(m.agree[1] for m in members)))
                else:
                    healthy = None
            ds = np.diff(members[1].nodes) / self.system.geometry.base_pitch
            mus = np.stack([m.mus.ravel() for m in members])
            cell = _Cell(members, mus, ds, tuple(m.E for m in members), healthy, agree)
        with self._lock:
            self._cells[name] = cell
            while len(self._cells) > RECENT_CELLS:
                self._cells.popitem(last=False)
        return cell

    def _healthy_products(self, op: OperatingCondition, w: np.ndarray, members: list[_Member]) -> _Products:
        """The node products of the healthy key's point ``op`` (from its members weighted by w), for
        it and its fault keys' points (the last few points kept; writable, as an exact build's: a
        read-only array is another type to the compiled kernels, each type of their arguments a
        compiled form of its own to load, 3-4 ms each in a new process)."""
        with self._lock:
            products = self._products.get(op)
            if products is None:
                products = self._products[op] = _Products(w, tuple(m.E for m in members), members[0].nodes)
                while len(self._products) > RECENT_POINTS:
                    self._products.popitem(last=False)
            else:
                self._products.move_to_end(op)
        return products

    def _once(self, table: OrderedDict, name, make, add):
        """table[name] (then the most recently used), or one thread's ``make()``, which it ``add``s
        to the table under the lock while the others wait for it."""
        with self._lock:
            if name in table:
                table.move_to_end(name)
                return table[name]
            building = self._building.setdefault(name, threading.Lock())
        with building:
            with self._lock:
                done = name in table
                value = table.get(name)
            if not done:
                value = make()
                with self._lock:
                    add(value)
        with self._lock:
            self._building.pop(name, None)
        return value

    def _spectral_radius(self, family: OperatingCondition, key: tuple, k: int, *,
                         build: bool = True) -> float:  # fmt: skip
        """(Without ``build``, _NOT_MADE if it is neither in memory nor stored.) A family's and fault
        key's radii are stored in one entry, (k, rho) pairs, read once: one read a run, not one a
        grid point (each read's system calls let a build thread take the interpreter)."""
        radii = self._radius.get((family, key))
        if radii is None:
            stored = None if self.store is None else self.store.get(self._name("radii", family, key), 1)
            pairs = [] if stored is None or stored[0].ndim != 2 else stored[0].tolist()
            radii = self._radius.setdefault((family, key), {int(kk): rho for kk, rho in pairs})
        rho = radii.get(k)
        if rho is None:
            if not build:
                return _NOT_MADE
            rho = radii[k] = self._model(family, key, k).spectral_radius
            if self.store is not None:
                table = np.array(sorted(radii.items()), dtype=float)
                self.store.put(self._name("radii", family, key), [table])
        return rho

    def _name(self, kind: str, family: OperatingCondition, key: tuple, *rest) -> tuple:
        """A stored entry's name: the configuration, the grid's bounds, ``kind``, the family and the
        fault key (as their repr, formed once: a fault's costs tens of microseconds) and ``rest``."""
        if self._config is None:
            text = self.system.config.model_dump_json()
            self._config = hashlib.sha256(text.encode()).hexdigest()
        tag = self._tags.get((family, key))
        if tag is None:
            tag = self._tags[(family, key)] = repr((family, key))
        return (self._config, self.min_points, self.max_points, kind, tag, *rest)

    def _model(self, family: OperatingCondition, key: tuple, k: int):
        speed = self.system.geometry.base_pitch / (GRID_RATIO**k * self.system.geometry.r_bp)
        return self.system.model(dataclasses.replace(family, speed=speed), key)

    def _member(self, family: OperatingCondition, key: tuple, M: int, k: int, *,
                build: bool = True) -> _Member | None:  # fmt: skip
        """(Without ``build``, _NOT_MADE if it is neither in memory nor stored.)"""
        name = (family, key, M, k)
        if not build:
            with self._lock:
                if name in self._members:
                    return self._members[name]
            member = self._stored(family, key, M, k)
            if member is None:
                return _NOT_MADE
            with self._lock:
                if name not in self._members:
                    self._add(name, member)
                return self._members[name]
        return self._once(self._members, name, lambda: self._build(family, key, M, k),
                          lambda member: self._add(name, member))  # fmt: skip

    def _stored(self, family: OperatingCondition, key: tuple, M: int, k: int) -> _Member | None:
        """The member from the store, or None if it is not there."""
        stored = None if self.store is None else self.store.get(self._name("member", family, key, M, k),
                                                                len(_FIELDS))  # fmt: skip
        if stored is None:
            return None
        self.loaded += 1
        return _Member.of_arrays(M, stored)

    def _build(self, family: OperatingCondition, key: tuple, M: int, k: int) -> _Member | None:
        """The member, from the store if it has it (else built, and stored)."""
        member = self._stored(family, key, M, k)
        if member is not None:
            return member
        name = self._name("member", family, key, M, k)
        parts = CycleParts.of(self._model(family, key, k), M)
        if not parts.hermite:
            return None
        E = np.empty(parts.A1.shape)
        cycle_exponentials(parts.A1, parts.A2, parts.dt, parts.d, E)
        self.built += 1
        E = np.ascontiguousarray(E[:, :-1])
        E.flags.writeable = False  # (as a stored member's: one compiled form of the interpolation)
        agree = np.array([float(E.shape[0])] * 2)
        if key:
            healthy = self._member(family, (), M, k)
            same = healthy is not None and np.array_equal(healthy.nodes, parts.nodes)
            agree = _agreement(E, healthy if same else None)
        member = _Member(M, parts.nodes, parts.d, parts.k, parts.mus, parts.kc, E, agree)
        if self.store is not None:
            self.store.put(name, member.arrays)
        return member

    def _add(self, name: tuple, member: _Member | None) -> None:
        """(None: a grid point whose samples would be exact, no Hermite coefficients: no family.)"""
        self._members[name] = member
        self._bytes += 0 if member is None else member.nbytes
        while self._bytes > FAMILY_BYTES and len(self._members) > 4:
            _, old = self._members.popitem(last=False)
            self._bytes -= 0 if old is None else old.nbytes
