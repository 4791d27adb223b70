"""Compiled per-sample loops of the virtual transducers (numba, cached on disk).

The filters' designs and initial states stay scipy's (``butter``, ``cont2discrete``,
``sosfilt_zi``, ``lfilter_zi``); only the recurrences run here, because for a 10 ms block
scipy's per-call checks cost four times the filtering itself, and an accelerometer runs one
filter per structural mode. The recurrence is scipy's ``sosfilt`` (direct form II transposed),
so the states are interchangeable with scipy's.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["modal_response", "sos_cascade", "tach_edges"]


@njit(cache=True, nogil=True)
def sos_cascade(sos, x, zi):  # pragma: no cover - compiled
    """In place: each row of ``x`` (rows, n) through the second-order sections ``sos`` (S, 6),
    normalised, rows [b0 b1 b2 1 a1 a2]), with the states ``zi`` (rows, S, 2), updated."""
    for r in range(x.shape[0]):
        for k in range(x.shape[1]):
            v = x[r, k]
            for s in range(sos.shape[0]):
                y = sos[s, 0] * v + zi[r, s, 0]
                zi[r, s, 0] = sos[s, 1] * v - sos[s, 4] * y + zi[r, s, 1]
                zi[r, s, 1] = sos[s, 2] * v - sos[s, 5] * y
                v = y
            x[r, k] = v


@njit(cache=True, nogil=True)
def modal_response(gains, forces, sos, zi, out):  # pragma: no cover - compiled
    """out[k] = sum over modes m of section m (``sos[m]``, state ``zi[m]``, updated) driven by
    gains[m] . forces[:, k]: a structure's response (M modes, ``forces`` (F, n))."""
    n = forces.shape[1]
    for k in range(n):
        out[k] = 0.0
    for m in range(sos.shape[0]):
        b0, b1, b2, a1, a2 = sos[m, 0], sos[m, 1], sos[m, 2], sos[m, 4], sos[m, 5]
        z0, z1 = zi[m, 0], zi[m, 1]
        for k in range(n):
            f = 0.0
            for i in range(forces.shape[0]):
                f += gains[m, i] * forces[i, k]
            y = b0 * f + z0
            z0 = b1 * f - a1 * y + z1
            z1 = b2 * f - a2 * y
            out[k] += y
        zi[m, 0], zi[m, 1] = z0, z1


@njit(cache=True, nogil=True)
def tach_edges(angle, t0, fs, ppr, duty, high, last_phase, last_t, wave):  # pragma: no cover - compiled
    """A tachometer on a shaft at rotation angles ``angle`` [rad] sampled at ``fs`` from ``t0``:
    ``wave`` gets the TTL level (``high`` for ``duty`` of each of the ``ppr`` pulses a revolution,
    else 0). Returns the rising-edge times [s] (pulse k starts when the angle passes 2 pi k / ppr,
    interpolated between samples, and between the previous block's last sample, pulse phase
    ``last_phase`` at ``last_t``, NaN for none, and this one's first) and the samples at which
    they were seen, and the last sample's pulse phase and time (the next block's ``last_*``)."""
    n = angle.size
    times = np.empty(n)
    seen = np.empty(n, dtype=np.int64)
    m = 0
    p_prev, t_prev = last_phase, last_t
    for k in range(n):
        p = angle[k] * ppr / (2.0 * math.pi)
        c = math.floor(p)
        t = t0 + k / fs
        wave[k] = high if p - c < duty else 0.0
        if not math.isnan(p_prev) and c > math.floor(p_prev):
            frac = (c - p_prev) / (p - p_prev) if p != p_prev else 1.0
            times[m] = t_prev + frac * (t - t_prev)
            seen[m] = k
            m += 1
        p_prev, t_prev = p, t
    return times[:m].copy(), seen[:m].copy(), p_prev, t_prev
