"""A plain scipy ``solve_ivp`` integration of the same model: the accuracy yardstick.

The right-hand side evaluates A(s(t)) directly; the integration is restarted at every
point where A jumps (a pair entering or leaving, a pair crossing the pitch point), so an
adaptive integrator never steps across a discontinuity.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.integrate import solve_ivp

from .model import LTVModel

__all__ = ["reference_solution"]


def reference_solution(model: LTVModel, z0: np.ndarray, t_eval: np.ndarray, *, rtol: float = 1e-10,
                       atol: np.ndarray | float | None = None, method: str = "DOP853",
                       t_start: float = 0.0, t_from: float | None = None) -> np.ndarray:  # fmt: skip
    """States (len(t_eval), n) from z0 (un-augmented) at ``t_from`` (default ``t_start``), the
    mesh phase measured from ``t_start``, the start of a mesh cycle (which may lie before
    ``t_from``: a segment of a run that started mid-cycle)."""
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
            return model.rhs(s, y)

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

