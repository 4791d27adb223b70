"""A plain scipy ``solve_ivp`` integration of the same model: the accuracy yardstick.

The right-hand side evaluates A(s(t)) directly; the integration is restarted at every
point where A jumps (a pair entering or leaving, a pair crossing the pitch point), so an
adaptive integrator never steps across a discontinuity.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from .model import LTVModel

__all__ = ["contact_reference_solution", "reference_solution"]


def reference_solution(model: LTVModel, z0: np.ndarray, t_eval: np.ndarray, *, rtol: float = 1e-10,
                       atol: np.ndarray | float | None = None, method: str = "DOP853",
                       t_start: float = 0.0, t_from: float | None = None,
                       force=None) -> np.ndarray:  # fmt: skip
    """States (len(t_eval), n) from z0 (un-augmented) at ``t_from`` (default ``t_start``), the
    mesh phase measured from ``t_start``, the start of a mesh cycle (which may lie before
    ``t_from``: a segment of a run that started mid-cycle). ``force(t)``, if given, is an external
    generalised force [N] on the elastic DOFs (shape (n_dof,)), e.g. a bearing defect's."""
    t_from = t_start if t_from is None else t_from
    lam, t_c = model.system.geometry.base_pitch, model.mesh_period
    t_eval = np.asarray(t_eval, dtype=float)
    t_end = float(t_eval[-1])
    fr = np.asarray(model.breakpoints) / lam
    n_cyc = int(np.ceil((t_end - t_start) / t_c)) + 1
    cuts = (t_start + (np.arange(n_cyc)[:, None] + fr[None, :]) * t_c).ravel()
    cuts = np.unique(np.concatenate([[t_from], cuts[(cuts > t_from) & (cuts < t_end)], [t_end]]))
    if atol is None:
        atol = rtol * np.maximum(np.abs(z0), 1e-12)
    out = np.empty((t_eval.size, z0.size))
    z = np.asarray(z0, dtype=float)
    for a, b in itertools.pairwise(cuts):
        pad = 1e-9 * (b - a)

        def rhs(t, y, a=a, b=b, pad=pad):
            te = min(max(t, a + pad), b - pad)
            s = ((te - t_start) % t_c) / t_c * lam
            dz = model.rhs(s, y)
            if force is not None:
                N = model.n_dof
                dz[N : 2 * N] += force(t) / model.mass
            return dz

        sel = (t_eval >= a) & ((t_eval < b) | (b == t_end))
        sol = solve_ivp(rhs, (a, b), z, method=method, rtol=rtol, atol=atol,
                        t_eval=t_eval[sel] if sel.any() else None)  # fmt: skip
        if not sol.success:
            raise RuntimeError(f"solve_ivp failed on [{a}, {b}]: {sol.message}")
        if sel.any():
            out[sel] = sol.y.T
        if not sel.any() or sol.t[-1] == b:
            z = sol.y[:, -1]
        else:  # t_eval did not end at b: integrate to b for the next segment's start
            z = solve_ivp(rhs, (a, b), z, method=method, rtol=rtol, atol=atol).y[:, -1]
    return out



def contact_reference_solution(system, op, z0: np.ndarray, regime, t_eval: np.ndarray, *, t_start: float,
                               tol: float, rtol: float = 1e-10, method: str = "DOP853",
                               changes: list | None = None) -> np.ndarray:  # fmt: skip
    """States (len(t_eval), n) under unilateral contact, from z0 (un-augmented) at t_eval[0] in the
    contact state ``regime`` (of the mesh cycle that starts at ``t_start``), by solve_ivp with event
    detection: an integration is stopped where a pair's contact margin (``LTVModel.contact_margins``)
    passes -tol while in contact or +tol while out of it; the change is placed at the margin's last
    zero before that (on the dense output), and the integration restarts there from the exact state
    in the new contact state. It also restarts at every point where A jumps and at every cycle start,
    where the pairs move on by one slot (the entering pair takes the state of the one before it).
    ``changes``, if given, receives (instant, new contact state) of every contact change."""
    lam, t_c = system.geometry.base_pitch, system.geometry.mesh_period(op.speed)
    models: dict = {}

    def model_of(reg):
        if reg not in models:
            models[reg] = system.model(op, (), reg)
        return models[reg]

    every = system.model(op, (), (regime[0], (True,) * len(regime[1])))
    fr = np.unique(np.concatenate([every.breakpoints, [lam]])) / lam  # every flank's jumps
    t_eval = np.asarray(t_eval, dtype=float)
    t_end = float(t_eval[-1])
    out = np.empty((t_eval.size, z0.size))
    z, t, reg = np.asarray(z0, dtype=float), float(t_eval[0]), regime
    cycle = math.floor((t - t_start) / t_c + 1e-12)
    nd = len(regime[0])
    while True:
        c_start = t_start + cycle * t_c
        cuts = c_start + fr * t_c
        b = float(min(cuts[cuts > t + 1e-12 * t_c].min(), t_end))
        m = model_of(reg)
        pad = 1e-9 * (b - t)
        t_a = t

        def rhs(tt, y, m=m, a=t_a, b=b, pad=pad, c0=c_start):
            te = min(max(tt, a + pad), b - pad)
            return m.rhs((te - c0) / t_c * lam, y)

        last: list = [None, None]  # solve_ivp calls every event at the same (t, y): the margins once

        def margins(tt, y, m=m, c0=c_start, last=last):
            key = (tt, y.tobytes())
            if last[0] != key:
                d, c = m.contact_margins(np.array((tt - c0) / t_c * lam), y)
                last[:] = key, np.concatenate([d, c])
            return last[1]

        states = np.concatenate(reg)
        now = margins(t, z)
        wrong = np.flatnonzero(np.where(states, now < -tol, now > tol))
        if wrong.size:  # the state is contradicted where the piece starts (after a cycle start)
            i = int(wrong[0])
            flags = [list(reg[0]), list(reg[1])]
            flags[0 if i < nd else 1][i if i < nd else i - nd] = not states[i]
            reg = (tuple(flags[0]), tuple(flags[1]))
            if changes is not None:
                changes.append((t, reg))
            continue
        events = []
        for i in range(states.size):
            def ev(tt, y, i=i, on=states[i]):
                return margins(tt, y)[i] + (tol if on else -tol)
            ev.terminal, ev.direction = True, (-1 if states[i] else 1)
            events.append(ev)
        atol = rtol * 1e-3 * np.maximum(np.abs(z), 1e-9)
        sol = solve_ivp(rhs, (t, b), z, method=method, rtol=rtol, atol=atol, dense_output=True, events=events)
        if not sol.success:
            raise RuntimeError(f"solve_ivp failed on [{t}, {b}]: {sol.message}")
        t_stop, new_reg = sol.t[-1], reg
        if sol.status == 1:  # a margin passed the tolerance: the change is at its last zero before
            fired = [i for i, te in enumerate(sol.t_events) if te.size]
            i = min(fired, key=lambda i: sol.t_events[i][0])
            t_hit = float(sol.t_events[i][0])
            on = states[i]
            f = lambda tt, i=i, sol=sol: margins(tt, sol.sol(tt))[i]  # noqa: E731
            grid = np.linspace(t, t_hit, 65)
            vals = np.array([f(x) for x in grid])
            ok = (vals >= 0) if on else (vals <= 0)
            last = np.flatnonzero(ok)
            if last.size == 0:  # wrong (within the tolerance) from the start of the piece
                t_stop = t
            elif last[-1] == grid.size - 1 or vals[last[-1]] == 0:
                t_stop = grid[last[-1]]
            else:
                t_stop = brentq(f, grid[last[-1]], grid[last[-1] + 1], xtol=1e-16, rtol=1e-15)
            flags = [list(reg[0]), list(reg[1])]
            fl, idx = (0, i) if i < nd else (1, i - nd)
            flags[fl][idx] = not on
            if not on:  # a flank closing brings all its pairs in mesh into contact
                t_after = t_stop + 1e-3 * (t_hit - t_stop)
                y_after = sol.sol(t_after)
                _, dd, _, dbc = m.compressions(y_after)
                if (dd if fl == 0 else dbc) > 0:
                    mm = margins(t_after, y_after)
                    for k in range(len(flags[fl])):
                        if mm[k + (0 if fl == 0 else nd)] > 0:
                            flags[fl][k] = True
            new_reg = (tuple(flags[0]), tuple(flags[1]))
            if changes is not None:
                changes.append((float(t_stop), new_reg))
        sel = (t_eval >= t) & ((t_eval < t_stop) | ((t_stop == t_end) & (t_eval == t_end)))
        if sel.any():
            out[sel] = sol.sol(t_eval[sel]).T
        z = sol.sol(t_stop)
        if t_stop >= t_end:
            return out
        t, reg = t_stop, new_reg
        if sol.status != 1 and abs(t - (c_start + t_c)) <= 1e-12 * t_c:  # a new cycle: the pairs move on
            cycle += 1
            reg = tuple((*fl[1:], fl[-1]) for fl in reg)
