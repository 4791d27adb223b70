"""The exact discretisation of one mesh cycle of an LTV model (:class:`DiscreteCycle`) and what it
is built from (:class:`CycleParts`): the node transitions of fourth-order Magnus steps on a grid
of uniform intervals and the model's breakpoints, and the cubic Hermite coefficients between them
that every sample takes. The stepper (``stepper``) steps on them; a speed trajectory's points
come from families of them (``speed_family``)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import cached_property
from typing import Protocol

import numpy as np

from ._kernels import (
    balance_powers,
    build_cycle,
    channel_names,
    coast_channels,
    cycle_margins,
    cycle_starts,
    deferred_transition,
    find_crossing,
    hermite_states,
    hermite_transition,
    locate,
    mesh_channels,
    pair_margin,
    sample_cycle,
    sample_cycle_direct,
)
from .model import LTVModel

__all__ = ["CycleParts", "DiscreteCycle", "cell_starts", "periodic_state", "uniform_intervals"]

_G = math.sqrt(3.0) / 6.0  # Gauss points at 1/2 -+ sqrt(3)/6
_HERMITE_LIMIT = 0.3  # rho(A) h above which samples are propagated exactly
EPS = 1e-9  # relative nudge to take one-sided limits at nodes


def uniform_intervals(rho: float, t_c: float, min_points: int = 256, max_points: int = 4096) -> int:
    """The uniform intervals of a cycle of period t_c [s] whose A has the spectral radius rho [1/s]:
    a power of two from ``min_points`` on, the fewest that keep rho h at most 0.25 (``max_points``
    at most)."""
    M = min_points
    while max_points > M and rho * t_c / M > 0.25:
        M *= 2
    return M


def cell_starts(nodes: np.ndarray, cells: int) -> np.ndarray:
    """For each of ``cells`` uniform cells of the cycle [0, nodes[-1]], the first index of ``nodes`` at
    or below its start (what ``_kernels.locate`` starts from)."""
    lam = nodes[-1]
    starts = np.arange(cells) * lam / cells
    return np.maximum(np.searchsorted(nodes, starts, side="right") - 1, 0)


def _expm(X: np.ndarray) -> np.ndarray:
    """Matrix exponentials of a batch (..., n, n): balanced (a diagonal similarity by powers of
    two, the same for the whole batch: positions [m] and velocities [m/s] differ by orders of
    magnitude), then scaling and squaring with the degree-12 Taylor polynomial (error < 1e-15
    relative after scaling the norm below 0.5), evaluated by Paterson-Stockmeyer in X^4 (five
    products instead of Horner's eleven); vectorised over the batch, where scipy.linalg.expm loops."""
    if X.size:
        return _expm_balanced(X * (d := _balance(X))[None, :] / d[:, None], d)
    return _expm_balanced(X, np.ones(X.shape[-1]))


def _balance(X: np.ndarray) -> np.ndarray:
    """Powers of two d such that D^-1 X D (D = diag(d)) has its off-diagonal row and column maxima
    alike, over a batch (the sweeps of LAPACK's gebal on the batch's largest magnitudes). Positions
    [m] and velocities [m/s] differ by the mesh frequencies: unbalanced, the exponent's norm is
    ~1e4 where the dynamics' is ~0.25."""
    d = np.empty(X.shape[-1])
    balance_powers(np.ascontiguousarray(X.reshape(-1, *X.shape[-2:])), d)
    return d


def _expm_balanced(X: np.ndarray, d: np.ndarray) -> np.ndarray:
    """D exp(X) D^-1, D = diag(d)."""
    norm = float(np.abs(X).sum(axis=-2).max()) if X.size else 0.0
    squarings = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0
    Y = X / 2.0**squarings
    eye = np.broadcast_to(np.eye(X.shape[-1]), X.shape)
    Y2 = Y @ Y
    Y3 = Y2 @ Y
    Y4 = Y2 @ Y2
    c = [1.0 / math.factorial(k) for k in range(13)]

    def part(k: int) -> np.ndarray:  # c_k I + c_k+1 Y + c_k+2 Y^2 + c_k+3 Y^3
        return c[k] * eye + c[k + 1] * Y + c[k + 2] * Y2 + c[k + 3] * Y3

    E = part(0) + Y4 @ (part(4) + Y4 @ (part(8) + c[12] * Y4))
    for _ in range(squarings):
        E = E @ E
    return E * (d[:, None] / d[None, :])


def _gauss_points(s_a: np.ndarray, ds: np.ndarray) -> list[np.ndarray]:
    """The two Gauss-Legendre points of each interval [s_a, s_a + ds] (fourth-order Magnus)."""
    return [s_a + (0.5 - _G) * ds, s_a + (0.5 + _G) * ds]


def _magnus(model: LTVModel, s_a: np.ndarray, s_b: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """Transition matrices of the augmented system over [s_a, s_b] (duration dt)."""
    ds = s_b - s_a
    A = model.augmented(np.concatenate(_gauss_points(s_a, ds)))
    A1, A2 = A[: s_a.size], A[s_a.size :]
    h = dt[:, None, None]
    omega = 0.5 * h * (A1 + A2) + (math.sqrt(3.0) / 12.0) * h**2 * (A2 @ A1 - A1 @ A2)
    return _expm(omega)


@dataclass
class CycleParts:
    """What an exact discretisation of one cycle of ``model`` is built from, on M uniform intervals
    and the model's breakpoints: the nodes (P+1,) [m], the intervals' durations dt (P,) [s], the
    augmented A at their two Gauss points (A1, A2) and just inside their ends (As, Ae; A1 when the
    samples are exact, ``hermite`` False), the balancing powers d, and the pair terms at the ends:
    k, mus (2, P, slots), kc (2, P, coast slots)."""

    model: LTVModel
    M: int
    nodes: np.ndarray
    dt: np.ndarray
    A1: np.ndarray
    A2: np.ndarray
    As: np.ndarray
    Ae: np.ndarray
    d: np.ndarray
    hermite: bool
    k: np.ndarray
    mus: np.ndarray
    kc: np.ndarray

    @classmethod
    def of(cls, model: LTVModel, M: int) -> CycleParts:
        lam, t_c = model.system.geometry.base_pitch, model.mesh_period
        uniform = np.arange(M + 1) * lam / M
        nodes = np.unique(np.concatenate([uniform, model.breakpoints, [lam]]))
        nodes = nodes[(nodes >= 0) & (nodes <= lam)]
        # drop nodes closer than 1e-9 lambda to a neighbour (keep the breakpoints' grid)
        keep = np.concatenate([[True], np.diff(nodes) > 1e-9 * lam])
        nodes = nodes[keep]
        nodes[-1] = lam
        s_a, s_b = nodes[:-1], nodes[1:]
        dt = (s_b - s_a) / lam * t_c
        ds = s_b - s_a
        hermite = model.spectral_radius * float(dt.max()) <= _HERMITE_LIMIT
        # A at both Gauss points of every interval and, for the Hermite coefficients, just inside
        # its ends: one evaluation
        at = _gauss_points(s_a, ds)
        if hermite:
            at += [s_a + EPS * ds, s_b - EPS * ds]
        na = model.n_state + 1
        A = model.augmented(np.concatenate(at)).reshape(len(at), ds.size, na, na)
        ends = np.concatenate([s_a + EPS * ds, s_b - EPS * ds])
        k, mus, kc = (x.reshape(2, ds.size, -1) for x in model.end_terms(ends))
        return cls(model=model, M=M, nodes=nodes, dt=dt, A1=A[0], A2=A[1], As=A[2 if hermite else 0],
                   Ae=A[3 if hermite else 0], d=_balance(A[0]), hermite=hermite, k=k, mus=mus,
                   kc=kc)  # fmt: skip


class DeferredHermite(Protocol):
    """What a discretisation's Hermite coefficients are formed from when first needed, and its
    samples' states without them (a speed family's point: ``speed_family.DeferredHermite``)."""

    arrays: tuple  # what ``_kernels.sample_cycle_direct`` takes after the node products
    hermite_args: tuple  # what ``_kernels.deferred_transition`` takes after ``done``, before P
    done: np.ndarray  # (P,) bool: the intervals whose coefficients are formed

    def fill(self, j: np.ndarray, P: np.ndarray, C: np.ndarray) -> None:
        """Form C[j] (those not formed yet) from the node products P."""


@dataclass
class DiscreteCycle:
    """Exact discretisation of one mesh cycle of ``model``."""

    model: LTVModel
    s_nodes: np.ndarray  # (P+1,) roll distance of the nodes [m], 0 ... lambda
    P: np.ndarray  # (P+1, n, n) cycle start -> node, augmented
    C: np.ndarray | None  # (P, 4, n, n) Hermite coefficients, or None (exact sampling)
    monodromy: np.ndarray
    uniform_step: int  # a node index stride that lands on the uniform grid
    kS: np.ndarray  # (P, n+1) pair stiffness at the start (right limit) of each interval
    kE: np.ndarray  # (P, n+1) ... at its end (left limit)
    musS: np.ndarray  # (P, n+1) signed friction coefficient mu_i s_i, start and end
    musE: np.ndarray
    balance: np.ndarray  # (n,) the powers of two that balance the cycle's Magnus exponents
    kcS: np.ndarray  # (P, coast slots) coast pairs' stiffness at the ends of each interval (nonlinear
    kcE: np.ndarray  # contact; (P, 0) for the linear model). kS ... kcE: in or out of contact alike
    forcing: float = 1.0  # what the arrays' forcing column (their last) is multiplied by (``scaled``)
    # what its samples take instead of C, whose intervals are formed only where asked, or None (C
    # formed): a speed family's point (``speed_family.DeferredHermite``)
    deferred: DeferredHermite | None = None
    # for each uniform cell, the first node index at or below its start (``cell_starts``; formed when
    # first asked, or given: a speed family's points share their members' grid)
    cell_first: np.ndarray | None = None

    @classmethod
    def build(cls, model: LTVModel, *, min_points: int = 256, max_points: int = 4096) -> DiscreteCycle:
        parts = CycleParts.of(model, cls.points(model, min_points, max_points))
        P = np.empty((parts.nodes.size, *parts.A1.shape[1:]))
        na = P.shape[1]
        C = np.empty((parts.dt.size if parts.hermite else 0, na - 1, 4 * na))
        build_cycle(parts.A1, parts.A2, parts.As, parts.Ae, parts.dt, parts.d, P, C)
        return cls.of_parts(parts, P, C if parts.hermite else None)

    @staticmethod
    def points(model: LTVModel, min_points: int = 256, max_points: int = 4096) -> int:
        """The uniform intervals of a cycle of ``model`` (:func:`uniform_intervals`)."""
        return uniform_intervals(model.spectral_radius, model.mesh_period, min_points, max_points)

    @classmethod
    def of_parts(cls, parts: CycleParts, P: np.ndarray | None, C: np.ndarray | None, *,
                 deferred: DeferredHermite | None = None, cell_first: np.ndarray | None = None,
                 ) -> DiscreteCycle:  # fmt: skip
        """The discretisation of ``parts`` with node products P and Hermite coefficients C (those
        ``deferred`` forms as they are sampled; P None: a shell, no products yet, ``FaultCycle``)."""
        return cls(model=parts.model, s_nodes=parts.nodes, P=P, C=C, monodromy=None if P is None else P[-1],
                   uniform_step=parts.M, kS=parts.k[0], kE=parts.k[1], musS=parts.mus[0], musE=parts.mus[1],
                   balance=parts.d, kcS=parts.kc[0], kcE=parts.kc[1], deferred=deferred,
                   cell_first=cell_first)  # fmt: skip

    def _hermite(self, j: np.ndarray) -> None:
        """Form the Hermite coefficients of the intervals j if they are deferred and not formed yet."""
        if self.deferred is not None:
            self.deferred.fill(np.asarray(j, dtype=np.int64).ravel(), self.P, self.C)

    def ready(self) -> DiscreteCycle:
        """Itself, with what a block switch in one of its cycles asks of it formed (nothing to form
        here: a speed family's ``FaultCycle`` forms its own node products)."""
        return self

    def complete(self) -> DiscreteCycle:
        """This discretisation with all its Hermite coefficients formed (itself)."""
        self._hermite(np.arange(self.intervals))
        return self

    @property
    def nbytes(self) -> int:
        """The bytes of its own arrays: the node products and the Hermite coefficients (a scaled
        discretisation shares them with the one it was scaled from: 0)."""
        if self.forcing != 1.0:
            return 0
        return self.P.nbytes + (0 if self.C is None else self.C.nbytes)

    @property
    def intervals(self) -> int:
        return self.s_nodes.size - 1

    _ARRAYS = ("s_nodes", "P", "C", "uniform_step", "kS", "kE", "musS", "musE", "balance", "kcS", "kcE")

    def arrays(self) -> dict:
        """Everything but the model (what a builder in another process hands back)."""
        self.complete()
        return {name: getattr(self, name) for name in self._ARRAYS}

    @classmethod
    def from_arrays(cls, model: LTVModel, arrays: dict) -> DiscreteCycle:
        return cls(model=model, monodromy=arrays["P"][-1], **arrays)

    def scaled(self, model: LTVModel) -> DiscreteCycle:
        """This discretisation for ``model``, which differs from this one's in its forcing W alone
        (an interim point's, ``Stepper``). The forcing is the augmented matrices' last column and
        enters every transition, node product and Hermite coefficient linearly, through their last
        column: the arrays are shared, and applied with the augmented state's last entry (the
        forcing's multiplier) scaled by W'/W (``forcing``); the monodromy is a scaled copy."""
        if not self.model.W > 0:
            raise ValueError("a discretisation without load has no forcing to scale")
        f = self.forcing * model.W / self.model.W
        mono = self.P[-1].copy()
        mono[:-1, -1] *= f
        return dataclasses.replace(self, model=model, monodromy=mono, forcing=f)

    def _forced(self, Z: np.ndarray) -> np.ndarray:
        """Augmented states Z (..., n+1) with the forcing's multiplier applied (``forcing``)."""
        if self.forcing == 1.0:
            return Z
        Z = np.array(Z, dtype=float)
        Z[..., -1] *= self.forcing
        return Z

    def cycle_starts(self, z0: np.ndarray, out: np.ndarray) -> None:
        """out[0] = z0, out[c + 1] the augmented state at the end of cycle c from out[c]."""
        cycle_starts(self.monodromy, z0, out)

    def steady_state(self, w: np.ndarray | None = None) -> np.ndarray:
        """Augmented state at the cycle start of the steady-state response."""
        return periodic_state(self.monodromy, self.model.n_osc, w)

    def locate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(interval index, fraction in it) of roll distances s in [0, lambda]."""
        j = np.empty(s.size, dtype=np.int64)
        theta = np.empty(s.size)
        cells = self.uniform_step
        locate(s, self.s_nodes, self._cell_first, cells / self.s_nodes[-1], j, theta)
        return j, theta

    @property
    def _cell_first(self) -> np.ndarray:
        if self.cell_first is None:
            self.cell_first = cell_starts(self.s_nodes, self.uniform_step)
        return self.cell_first

    def states(self, j: np.ndarray, theta: np.ndarray, cyc: np.ndarray, Z0: np.ndarray) -> np.ndarray:
        """States (S, n) in intervals j at fractions theta, from cycle-start states Z0[cyc]."""
        n = self.monodromy.shape[0] - 1
        Z0 = self._forced(Z0)
        if self.C is not None:
            self._hermite(j)
            out = np.empty((j.size, n))
            hermite_states(self.C, j, theta, cyc, Z0, out)
            return out
        lam, t_c = self.model.system.geometry.base_pitch, self.model.mesh_period
        z_node = np.einsum("sij,sj->si", self.P[j], Z0[cyc])
        z_node[:, -1] = 1.0  # (the model's own Magnus step on: its forcing is the model's)
        s_a = self.s_nodes[j]
        s = s_a + theta * (self.s_nodes[j + 1] - s_a)
        part = _magnus(self.model, s_a, s, (s - s_a) / lam * t_c)
        return np.einsum("sij,sj->si", part, z_node)[:, :-1]

    def transition(self, s: float) -> np.ndarray:
        """Transition (n+1, n+1) of the augmented state from the cycle start to roll distance s: the
        cubic Hermite one between the exact node states, the interpolant every sample takes (against
        the references it is as accurate as a Magnus step over the rest of the interval, at a tenth of
        the cost); where the samples are exact (very low speed, no Hermite coefficients), the node
        product and one Magnus step over the rest of the interval (the cycle's compiled kernel)."""
        if self.C is None:
            return self._partial(s)
        return self.hermite_transition(s)

    def _partial(self, s: float) -> np.ndarray:
        j = min(max(int(np.searchsorted(self.s_nodes, s, side="right")) - 1, 0), self.intervals - 1)
        s_j = self.s_nodes[j]
        P_j = self.P[j]
        if self.forcing != 1.0:
            P_j = P_j.copy()
            P_j[:-1, -1] *= self.forcing
        if s - s_j <= 1e-12 * self.s_nodes[-1]:
            return P_j
        m = self.model
        ds = s - s_j
        A = m.augmented(np.array(_gauss_points(s_j, ds)))
        step = np.empty((2, *A.shape[1:]))
        build_cycle(A[:1], A[1:], A[:1], A[:1], np.array([ds / m.system.geometry.base_pitch * m.mesh_period]),
                    self.balance, step, np.empty((0, A.shape[1] - 1, 4 * A.shape[1])))  # fmt: skip
        return step[1] @ P_j

    def hermite_transition(self, s: float) -> np.ndarray:
        """The augmented transition (n+1, n+1) from the cycle start to roll distance s that the
        Hermite coefficients give (``states`` applies it sample by sample)."""
        out = np.empty((self.P.shape[1],) * 2)
        if self.deferred is not None:  # (its interval's coefficients formed if not yet, in the call)
            d = self.deferred
            inv_cell = self.uniform_step / self.s_nodes[-1]
            deferred_transition(float(s), self.s_nodes, self._cell_first, inv_cell, d.done, *d.hermite_args,
                                self.P, self.C, self.forcing, out)  # fmt: skip
            return out
        j, theta = self.locate(np.array([s]))
        hermite_transition(self.C, int(j[0]), float(theta[0]), self.forcing, out)
        return out

    def contact_channels(self, j: np.ndarray, theta: np.ndarray, z: np.ndarray,
                         tol: float = math.inf) -> tuple[np.ndarray, tuple[int, int]]:  # fmt: skip
        """(channels, (sample, pair) of the first contradiction of the contact state by more than
        ``tol`` [N] or (-1, -1))."""
        m = self.model
        a, b = m.system.split
        g, gc, backlash, c_damp, exc, excR, excc, excRc = m.contact_args
        out = np.empty((j.size, self._columns))
        hit = np.full(2, -1, dtype=np.int64)
        nonlinear = m.contact == "nonlinear"
        mesh_channels(z, j, theta, g, self.kS, self.kE, self.musS, self.musE, m.drive_on, nonlinear, tol,
                      c_damp, m.K_bear, m.C_bear, a, b, exc, excR, out, hit)  # fmt: skip
        coast_channels(z, j, theta, gc, backlash, self.kS, self.kE, m.drive_on, self.kcS, self.kcE,
                       m.coast_on, tol, c_damp, excc, excRc, out, hit)  # fmt: skip
        return out, (int(hit[0]), int(hit[1]))

    def sample(self, sel: np.ndarray, s: np.ndarray, cyc: np.ndarray, Z0: np.ndarray, tol: float,
               z: np.ndarray, table: np.ndarray, ste: np.ndarray) -> tuple[int, int]:  # fmt: skip
        """Samples ``sel`` (indices into the roll distances s [m], their cycles cyc and the outputs'
        rows) of the cycles that start in the augmented states Z0[cyc]: their states into z, their
        channels (``contact_channels``) into table's first columns and their static TE [m] into ste,
        in one compiled call; returns (sample, pair) of the first contradiction of the contact state
        by more than ``tol`` [N], or (-1, -1)."""
        if self.C is None:  # samples propagated exactly (very low speed)
            j, theta = self.locate(s[sel])
            z[sel] = self.states(j, theta, cyc[sel], Z0)
            table[sel, : self._columns], (first, pair) = self.contact_channels(j, theta, z[sel], tol)
            ste[sel] = self.model.table.static_te(s[sel])
            return (int(sel[first]), pair) if first >= 0 else (-1, -1)
        hit = np.full(2, -1, dtype=np.int64)
        if self.deferred is not None:  # (the states from the node states: no coefficients formed)
            args = self._sample_args
            sample_cycle_direct(sel, s, cyc, Z0, self.forcing, *args[:3], self.P, *self.deferred.arrays,
                                *args[4:], tol, z, table, ste, hit)  # fmt: skip
        else:
            sample_cycle(sel, s, cyc, Z0, self.forcing, *self._sample_args, tol, z, table, ste, hit)
        return int(hit[0]), int(hit[1])

    @cached_property
    def _sample_args(self) -> tuple:
        """The arguments of ``sample_cycle`` this discretisation fixes."""
        m = self.model
        a, b = m.system.split
        g, gc, backlash, c_damp, exc, excR, excc, excRc = m.contact_args
        return (self.s_nodes, self._cell_first, self.uniform_step / self.s_nodes[-1], self.C,
                *m.table.segment_ste, m.table.s_exit, g, self.kS, self.kE, self.musS, self.musE, m.drive_on,
                m.contact == "nonlinear", c_damp, m.K_bear, m.C_bear, a, b, exc, excR, gc, backlash, self.kcS,
                self.kcE, m.coast_on, excc, excRc)  # fmt: skip

    @cached_property
    def _columns(self) -> int:
        return len(channel_names(self.kS.shape[1]))

    def cycle_margins(self, Z0: np.ndarray, s: np.ndarray, pair: int) -> np.ndarray:
        """The contact margin [N] of one pair at roll distances s of the cycle that starts in the
        augmented state Z0."""
        if self.C is None:  # exact sampling (very low speed)
            j, theta = self.locate(s)
            z = self.states(j, theta, np.zeros(s.size, dtype=np.int64), Z0.reshape(1, -1).copy())
            return self.margins(j, theta, z, pair)
        if self.deferred is not None:
            self._hermite(self.locate(s)[0])
        out = np.empty(s.size)
        cycle_margins(s, self.s_nodes, self._cell_first, self.uniform_step / self.s_nodes[-1], self.C,
                      self._forced(Z0), *self._margin_args, pair, out)  # fmt: skip
        return out

    def crossing(self, Z0: np.ndarray, t_c0: float, lo: float, hi: float, m_lo: float, m_hi: float, on: bool,
                 resolution: float, pair: int) -> tuple[float, float, float, float]:  # fmt: skip
        """[lo, hi] (cycle time [s], the cycle starting at t_c0 in state Z0) narrowed to
        ``resolution`` around where the pair's margin first takes the wrong sign for its state ``on``:
        nested 33-point grids (``_kernels.find_crossing``), with the margins there."""
        t_c, lam = self.model.mesh_period, self.s_nodes[-1]
        if self.C is not None:
            if self.deferred is not None:  # (the intervals its grids may meet)
                ends = self.locate(np.clip((np.array([lo, hi]) - t_c0) / t_c, 0.0, 1.0) * lam)[0]
                self._hermite(np.arange(ends[0], ends[1] + 1))
            return find_crossing(lo, hi, m_lo, m_hi, on, t_c0, t_c, lam, resolution, self.s_nodes,
                                 self._cell_first, self.uniform_step / lam, self.C, self._forced(Z0),
                                 *self._margin_args, pair)  # fmt: skip
        while hi - lo > resolution:
            T = np.linspace(lo, hi, 33)
            m = self.cycle_margins(Z0, np.clip((T - t_c0) / t_c, 0.0, 1.0) * lam, pair)
            m[0], m[-1] = m_lo, m_hi
            bad = m < 0.0 if on else m > 0.0
            bad[-1] = True
            i = int(np.argmax(bad))
            lo, hi, m_lo, m_hi = T[i - 1], T[i], m[i - 1], m[i]
        return lo, hi, m_lo, m_hi

    @cached_property
    def _margin_args(self) -> tuple:
        """The ``pair_margin`` arguments between the states and the pair."""
        g, gc, b, c_damp, exc, excR, excc, excRc = self.model.contact_args
        return g, gc, b, self.kS, self.kE, self.kcS, self.kcE, c_damp, exc, excR, excc, excRc

    def margins(self, j: np.ndarray, theta: np.ndarray, z: np.ndarray, pair: int) -> np.ndarray:
        """The contact margin [N] of one pair (drive slots, then coast slots) at states z in intervals
        j at fractions theta (``_kernels.pair_margin``)."""
        out = np.empty(j.size)
        pair_margin(z, j, theta, *self._margin_args, pair, out)
        return out


def periodic_state(monodromy: np.ndarray, n_osc: int, w: np.ndarray | None = None) -> np.ndarray:
    """Augmented state at the start of a period (transition ``monodromy``) of the periodic
    response. With gear errors (oscillator states w, turning by R_c per period) it is the forced
    response z = Z w + z0 with (I - Phi) z0 = gamma and Phi Z - Z R_c = -Gamma_w (a Sylvester
    equation)."""
    n = monodromy.shape[0] - 1
    m = n - n_osc  # elastic states
    Phi, gam = monodromy[:m, :m], monodromy[:m, n]
    z0 = np.linalg.solve(np.eye(m) - Phi, gam)
    if not n_osc:
        return np.append(z0, 1.0)
    from scipy.linalg import solve_sylvester

    Gw, Rc = monodromy[:m, m:n], monodromy[m:n, m:n]
    Z = solve_sylvester(Phi, -Rc, -Gw)
    w = np.asarray(w, dtype=float)
    return np.concatenate([z0 + Z @ w, w, [1.0]])


