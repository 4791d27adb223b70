"""Compiled per-sample inner loops of the stepper (numba, cached on disk).

Both kernels are pure functions of their array arguments; the stepper calls them once per
block. Channel columns are laid out as in ``channel_names``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "BASE_CHANNELS", "channel_names", "cycle_products", "cycle_starts", "hermite_states", "locate",
    "mesh_channels",
]

BASE_CHANNELS = (
    "dte", "dte_velocity", "mesh_normal_force", "mesh_friction_force", "mesh_stiffness",
    "mu_in_force", "pinion_angle", "gear_angle", "pinion_speed", "gear_speed",
    "pinion_x", "pinion_x_velocity", "pinion_bearing_fx",
    "gear_x", "gear_x_velocity", "gear_bearing_fx",
    "pinion_y", "pinion_y_velocity", "pinion_bearing_fy",
    "gear_y", "gear_y_velocity", "gear_bearing_fy",
)  # fmt: skip
_DOF_COLUMN = (10, 13, 16, 19)  # first column of each translational DOF 1..4


def channel_names(n_pairs: int) -> tuple[str, ...]:
    pairs = []
    for i in range(n_pairs):
        pairs += [f"pair{i}_normal_load", f"pair{i}_friction_force", f"pair{i}_stiffness"]
    return BASE_CHANNELS + tuple(pairs)


@njit(cache=True, nogil=True)
def cycle_starts(mono, z0, out):  # pragma: no cover - compiled
    """out[0] = z0, out[c + 1] = mono @ out[c]: augmented states at successive cycle starts."""
    n = z0.size
    for r in range(n):
        out[0, r] = z0[r]
    for c in range(out.shape[0] - 1):
        for r in range(n):
            acc = 0.0
            for k in range(n):
                acc += mono[r, k] * out[c, k]
            out[c + 1, r] = acc


@njit(cache=True, nogil=True)
def cycle_products(Phi, out):  # pragma: no cover - compiled
    """out[0] = I, out[j + 1] = Phi[j] @ out[j]: transitions from the cycle start to every node."""
    n = Phi.shape[1]
    for r in range(n):
        for c in range(n):
            out[0, r, c] = 1.0 if r == c else 0.0
    for j in range(Phi.shape[0]):
        for r in range(n):
            for c in range(n):
                acc = 0.0
                for k in range(n):
                    acc += Phi[j, r, k] * out[j, k, c]
                out[j + 1, r, c] = acc


@njit(cache=True, fastmath=True, nogil=True)
def hermite_states(C, j, theta, cyc, Z0, out):  # pragma: no cover - compiled
    """out[s] = sum_p theta^p C_p[j] @ Z0[cyc].

    C is (P, nz, 4 na) with C[j, r, p na + c] the (r, c) entry of the theta^p matrix.
    """
    nz = C.shape[1]
    na = Z0.shape[1]
    v = np.empty(4 * na)
    for s in range(j.size):
        jj = j[s]
        t1 = theta[s]
        t2 = t1 * t1
        t3 = t2 * t1
        zc = Z0[cyc[s]]
        for c in range(na):
            x = zc[c]
            v[c] = x
            v[na + c] = t1 * x
            v[2 * na + c] = t2 * x
            v[3 * na + c] = t3 * x
        for r in range(nz):
            row = C[jj, r]
            acc = 0.0
            for c in range(4 * na):
                acc += row[c] * v[c]
            out[s, r] = acc


@njit(cache=True, nogil=True)
def locate(s, nodes, cell_first, inv_cell, out_j, out_theta):  # pragma: no cover - compiled
    """Interval index and fraction of each roll distance s on a grid refined from a uniform one."""
    last = nodes.size - 2
    n_cells = cell_first.size
    for i in range(s.size):
        x = s[i]
        cell = int(x * inv_cell)
        if cell >= n_cells:
            cell = n_cells - 1
        if cell < 0:
            cell = 0
        jj = cell_first[cell]
        while jj < last and x >= nodes[jj + 1]:
            jj += 1
        while jj > 0 and x < nodes[jj]:
            jj -= 1
        out_j[i] = jj
        out_theta[i] = (x - nodes[jj]) / (nodes[jj + 1] - nodes[jj])


@njit(cache=True, nogil=True)
def mesh_channels(z, j, theta, g, kS, kE, musS, musE, c_damp, K_bear, C_bear, split_a, split_b,
                  exc, excR, out):  # pragma: no cover  # fmt: skip
    """Output channels from states z (S, 2N [+ oscillators]) in interval j at fraction theta.

    k_i and mu_i s_i are linear in theta inside an interval (the stiffness table's nodes
    are nodes of the grid); c_i = c_damp sqrt(k_i) (Eq. 8). The mesh deflection is
    delta + eps with the gear-error excitation eps = exc . w, eps' = excR . w (w the
    oscillator states after q and q'; exc empty without gear errors).
    """
    n_dof = g.size
    n_pairs = kS.shape[1]
    n_osc = exc.size
    for s in range(j.size):
        jj = j[s]
        th = theta[s]
        delta = 0.0
        ddelta = 0.0
        for d in range(n_dof):
            delta += g[d] * z[s, d]
            ddelta += g[d] * z[s, n_dof + d]
        eps = 0.0
        deps = 0.0
        for i in range(n_osc):
            eps += exc[i] * z[s, 2 * n_dof + i]
            deps += excR[i] * z[s, 2 * n_dof + i]
        n_tot = 0.0
        f_tot = 0.0
        k_tot = 0.0
        n_abs = 0.0
        f_abs = 0.0
        for i in range(n_pairs):
            k = (1.0 - th) * kS[jj, i] + th * kE[jj, i]
            if k < 0.0:
                k = 0.0
            mus = (1.0 - th) * musS[jj, i] + th * musE[jj, i]
            normal = k * (delta + eps) + c_damp * np.sqrt(k) * (ddelta + deps)
            fric = mus * normal
            out[s, 22 + 3 * i] = normal
            out[s, 23 + 3 * i] = fric
            out[s, 24 + 3 * i] = k
            n_tot += normal
            f_tot += fric
            k_tot += k
            n_abs += abs(normal)
            f_abs += abs(fric)
        out[s, 0] = delta
        out[s, 1] = ddelta
        out[s, 2] = n_tot
        out[s, 3] = f_tot
        out[s, 4] = k_tot
        out[s, 5] = f_abs / n_abs if n_abs > 0.0 else 0.0
        out[s, 6] = split_a * z[s, 0]
        out[s, 7] = -split_b * z[s, 0]
        out[s, 8] = split_a * z[s, n_dof]
        out[s, 9] = -split_b * z[s, n_dof]
        for d in range(4):
            col = _DOF_COLUMN[d]
            if d + 1 < n_dof:
                x = z[s, d + 1]
                v = z[s, n_dof + d + 1]
                out[s, col] = x
                out[s, col + 1] = v
                out[s, col + 2] = -K_bear[d + 1] * x - C_bear[d + 1] * v
            else:
                out[s, col] = 0.0
                out[s, col + 1] = 0.0
                out[s, col + 2] = 0.0
