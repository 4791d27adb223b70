"""Compiled inner loops of the stepper and the model (numba, cached on disk).

Every kernel is a pure function of its array arguments: the per-sample loops the stepper calls
once per block (channel columns laid out as in ``channel_names``), the build of a cycle's
discretisation and its balancing, and A(s) and dz/dt in any contact state (``LTVModel.augmented``
and ``rhs``, whose numpy forms are the tests' oracle).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "BASE_CHANNELS", "balance_powers", "build_cycle", "channel_names", "coast_channels", "cycle_margins",
    "cycle_starts", "find_crossing", "hermite_states", "hermite_transition", "locate",
    "mesh_channels", "model_augmented", "model_rhs", "pair_margin", "sample_cycle", "sample_phases",
]  # fmt: skip

BASE_CHANNELS = (
    "dte", "dte_velocity", "mesh_normal_force", "mesh_friction_force", "mesh_stiffness",
    "mu_in_force", "pinion_angle", "gear_angle", "pinion_speed", "gear_speed",
    "pinion_x", "pinion_x_velocity", "pinion_bearing_fx",
    "gear_x", "gear_x_velocity", "gear_bearing_fx",
    "pinion_y", "pinion_y_velocity", "pinion_bearing_fy",
    "gear_y", "gear_y_velocity", "gear_bearing_fy",
    "mesh_back_force", "contact_state",
)  # fmt: skip
_PAIR0 = len(BASE_CHANNELS)  # first per-pair column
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
def sample_phases(k_a, t0, rate, t_cs, t_c, lam, tie, t, cyc, frac, s):  # pragma: no cover - compiled
    """Times t [s] of samples k_a, k_a + 1, ... (t.size of them), their mesh cycle from the one
    starting at t_cs (of period t_c; a sample within ``tie`` cycles of a start begins that cycle),
    their fraction of it and roll distance s [m] (lam: the base pitch)."""
    for i in range(t.size):
        ti = t0 + (k_a + i) / rate
        rel = (ti - t_cs) / t_c
        c = max(math.floor(rel + tie), 0)
        f = min(max(rel - c, 0.0), 1.0)
        t[i] = ti
        cyc[i] = c
        frac[i] = f
        s[i] = f * lam


@njit(cache=True, nogil=True)
def hermite_transition(C, j, theta, forcing, out):  # pragma: no cover - compiled
    """The augmented transition out (na, na) that the Hermite coefficients C[j] give at fraction
    theta of interval j (``hermite_states``' matrix), the forcing column scaled by ``forcing``."""
    nz, na = C.shape[1], out.shape[0]
    for r in range(nz):
        for c in range(na):
            row = C[j, r]
            v = row[c] + theta * (row[na + c] + theta * (row[2 * na + c] + theta * row[3 * na + c]))
            out[r, c] = v * forcing if c == na - 1 else v
    for c in range(na):
        out[na - 1, c] = 0.0
    out[na - 1, na - 1] = 1.0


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
def mesh_channels(z, j, theta, g, kS, kE, musS, musE, on, clip, tol, c_damp, K_bear, C_bear, split_a, split_b,
                  exc, excR, out, hit):  # pragma: no cover  # fmt: skip
    """Output channels from states z (S, 2N [+ oscillators]) in interval j at fraction theta.

    k_i and mu_i s_i are linear in theta inside an interval (the stiffness table's nodes
    are nodes of the grid); c_i = c_damp sqrt(k_i) (Eq. 8). The mesh deflection is
    delta + eps with the gear-error excitation eps = exc . w, eps' = excR . w (w the
    oscillator states after q and q'; exc empty without gear errors). ``on[i]`` is 1 for a pair
    in contact, 0 for one that has separated (its load, friction and stiffness are 0); with
    ``clip`` a pair's load is never below 0 (the unilateral contact's tolerance, see the stepper).
    The coast flanks' columns (mesh_back_force, contact_state) are ``coast_channels``'.

    ``hit`` (sample, pair), if still (-1, -1), gets the first sample at which a pair in mesh
    contradicts its contact state by more than ``tol`` [N]: in contact, its margin min(k x, k x +
    c x') is below -tol; out of it, above tol (x = delta + eps, the margin is positive exactly where
    a unilateral contact is closed and pushes).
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
            if hit[0] < 0 and k > 0.0:
                m = k * (delta + eps)
                trial = m + c_damp * np.sqrt(k) * (ddelta + deps)
                if trial < m:
                    m = trial
                if (on[i] > 0.0 and m < -tol) or (on[i] <= 0.0 and m > tol):
                    hit[0] = s
                    hit[1] = i
            k = k * on[i]
            mus = (1.0 - th) * musS[jj, i] + th * musE[jj, i]
            normal = k * (delta + eps) + c_damp * np.sqrt(k) * (ddelta + deps)
            if clip and normal < 0.0:
                normal = 0.0
            fric = mus * normal
            out[s, _PAIR0 + 3 * i] = normal
            out[s, _PAIR0 + 1 + 3 * i] = fric
            out[s, _PAIR0 + 2 + 3 * i] = k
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


@njit(cache=True, nogil=True)
def _compression(z, s, g, exc, excR, offset):  # pragma: no cover - compiled
    """(x, x') of sample s: the compression g . q + offset of a flank with coupling g, plus its gear
    errors' part exc . w (exc empty without gear errors)."""
    n_dof = g.size
    x = offset
    dx = 0.0
    for d in range(n_dof):
        x += g[d] * z[s, d]
        dx += g[d] * z[s, n_dof + d]
    for i in range(exc.size):
        w = z[s, 2 * n_dof + i]
        x += exc[i] * w
        dx += excR[i] * w
    return x, dx


@njit(cache=True, nogil=True)
def coast_channels(z, j, theta, gc, backlash, kS, kE, on, kcS, kcE, onc, tol, c_damp, excc, excRc,
                   out, hit):  # pragma: no cover  # fmt: skip
    """The contact columns of ``out`` (laid out as ``channel_names``): the coast flanks' total normal
    force (>= 0) and the contact state, +1 while a drive pair carries load, -1 while a coast pair
    does, 0 in free flight (``on``/``onc``: the pairs in contact; k linear in theta as in
    ``mesh_channels``). ``hit`` gets the first contradiction of a coast pair's state, as
    ``mesh_channels`` has it for the drive pairs, if it comes earlier (coast pairs are numbered
    after the drive slots)."""
    nd = kS.shape[1]
    col = _PAIR0 - 2
    for s in range(j.size):
        jj = j[s]
        th = theta[s]
        drive = False
        for i in range(kS.shape[1]):
            if on[i] > 0.0 and (1.0 - th) * kS[jj, i] + th * kE[jj, i] > 0.0:
                drive = True
        beta, dbeta = _compression(z, s, gc, excc, excRc, -backlash)
        total = 0.0
        coast = False
        for i in range(kcS.shape[1]):
            k = (1.0 - th) * kcS[jj, i] + th * kcE[jj, i]
            if k <= 0.0:
                continue
            m = k * beta
            if onc[i] > 0.0:
                coast = True
                f = m + c_damp * np.sqrt(k) * dbeta
                if f > 0.0:
                    total += f
                if (hit[0] < 0 or s < hit[0]) and (m < -tol or f < -tol):
                    hit[0] = s
                    hit[1] = nd + i
            elif m > tol and (hit[0] < 0 or s < hit[0]) and m + c_damp * np.sqrt(k) * dbeta > tol:
                hit[0] = s
                hit[1] = nd + i
        out[s, col] = total
        if drive:
            out[s, col + 1] = 1.0
        elif coast:
            out[s, col + 1] = -1.0
        else:
            out[s, col + 1] = 0.0


@njit(cache=True, nogil=True)
def sample_cycle(sel, s, cyc, Z0, forcing, nodes, cell_first, inv_cell, C, ste0_s, ste0_v, ste1_s, ste1_v,
                 s_exit, g, kS, kE, musS, musE, on, clip, c_damp, K_bear, C_bear, split_a, split_b, exc, excR,
                 gc, backlash, kcS, kcE, onc, excc, excRc, tol, z_out, out, ste_out,
                 hit):  # pragma: no cover  # fmt: skip
    """Samples ``sel`` (indices into s, cyc and the outputs) of the cycles that start in the augmented
    states Z0[cyc] on one discretisation: ``locate``, ``hermite_states`` (the forcing's multiplier
    ``forcing`` applied to Z0's last entry), ``mesh_channels`` and ``coast_channels`` into rows
    ``sel`` of z_out and out, and the static TE (segments (ste0_s, ste0_v) below s_exit and
    (ste1_s, ste1_v) from it, as ``CycleTable.static_te``) into ste_out: one call per discretisation.
    ``hit`` gets the first contradiction (sample of s, pair), as ``mesh_channels`` has it."""
    ss, cc, j, th, Zf = _sample_points(sel, s, cyc, Z0, forcing, nodes, cell_first, inv_cell)
    z = np.empty((sel.size, C.shape[1]))
    hermite_states(C, j, th, cc, Zf, z)
    _sample_channels(sel, ss, j, th, z, ste0_s, ste0_v, ste1_s, ste1_v, s_exit, g, kS, kE, musS, musE, on,
                     clip, c_damp, K_bear, C_bear, split_a, split_b, exc, excR, gc, backlash, kcS, kcE, onc,
                     excc, excRc, tol, z_out, out, ste_out, hit)  # fmt: skip


@njit(cache=True, nogil=True, fastmath=True)
def sample_cycle_direct(sel, s, cyc, Z0, forcing, nodes, cell_first, inv_cell, P, offsets, terms, mass, f,
                        base, dt, ste0_s, ste0_v, ste1_s, ste1_v, s_exit, g, kS, kE, musS, musE, on, clip,
                        c_damp, K_bear, C_bear, split_a, split_b, exc, excR, gc, backlash, kcS, kcE, onc,
                        excc, excRc, tol, z_out, out, ste_out, hit):  # pragma: no cover  # fmt: skip
    """``sample_cycle`` of a speed family's point without its Hermite coefficients: each sample's
    state is the cubic Hermite interpolant between the node states P[j] Z0 and P[j + 1] Z0 with the
    derivatives A_s P[j] Z0 and A_e P[j + 1] Z0 (the coefficients' interpolant, applied to the states
    instead of formed as matrices), A_s and A_e as ``interpolated_hermite`` forms them (``base``
    but the accelerations' rows, N to 2N-1, from the pair terms at the interval's ends:
    ``_end_columns``, ``_accelerations``); dt: the intervals' durations [s]. P may be a cycle's
    node states themselves, (P+1, n, cycles), with Z0 unit states (``speed_family.FaultCycle``)."""
    ss, cc, j, th, Zf = _sample_points(sel, s, cyc, Z0, forcing, nodes, cell_first, inv_cell)
    m, n, na, N = sel.size, P.shape[1], P.shape[2], mass.size
    z = np.empty((m, n - 1))
    za = np.empty(n)
    zb = np.empty(n)
    eKa, eCa, eKb, eCb = np.empty(N), np.empty(N), np.empty(N), np.empty(N)
    acc_a, acc_b = np.empty(N), np.empty(N)
    eps = terms[7]
    for i in range(m):
        jj = j[i]
        zc = Zf[cc[i]]
        Pa, Pb = P[jj], P[jj + 1]
        for r in range(n):
            x = 0.0
            y = 0.0
            for c in range(na):
                x += Pa[r, c] * zc[c]
                y += Pb[r, c] * zc[c]
            za[r] = x
            zb[r] = y
        t1 = th[i]
        t2 = t1 * t1
        t3 = t2 * t1
        h00 = 2.0 * t3 - 3.0 * t2 + 1.0
        h01 = 3.0 * t2 - 2.0 * t3
        h10 = (t3 - 2.0 * t2 + t1) * dt[jj]
        h11 = (t3 - t2) * dt[jj]
        ds = nodes[jj + 1] - nodes[jj]
        _end_columns(nodes[jj] + eps * ds, kS[jj], musS[jj], on, offsets, terms, eKa, eCa)
        _end_columns(nodes[jj + 1] - eps * ds, kE[jj], musE[jj], on, offsets, terms, eKb, eCb)
        _accelerations(eKa, eCa, za, g, mass, K_bear, C_bear, f, exc, excR, acc_a)
        _accelerations(eKb, eCb, zb, g, mass, K_bear, C_bear, f, exc, excR, acc_b)
        for r in range(n - 1):
            if r < N:  # (q' = v: base's row r is e_(N+r))
                da = za[N + r]
                db = zb[N + r]
            elif r < 2 * N:
                da = acc_a[r - N]
                db = acc_b[r - N]
            else:  # (the shaft oscillators: w' = R w, base's block on their columns)
                da = 0.0
                db = 0.0
                for c in range(2 * N, n - 1):
                    da += base[r, c] * za[c]
                    db += base[r, c] * zb[c]
            z[i, r] = h00 * za[r] + h10 * da + h01 * zb[r] + h11 * db
    _sample_channels(sel, ss, j, th, z, ste0_s, ste0_v, ste1_s, ste1_v, s_exit, g, kS, kE, musS, musE, on,
                     clip, c_damp, K_bear, C_bear, split_a, split_b, exc, excR, gc, backlash, kcS, kcE, onc,
                     excc, excRc, tol, z_out, out, ste_out, hit)  # fmt: skip


@njit(cache=True, nogil=True, inline="always")
def _end_columns(x, k, mus, on, offsets, terms, eK, eC):  # pragma: no cover - compiled
    """The drive flanks' coupling columns e_K, e_C (``_drive_columns``) at roll distance x from the
    pairs' stiffness k and signed friction coefficient mus there (slots,), the model's constants
    ``terms`` (L_XA, L_XY, a_p, a_g, D, zeta2, J_e, EPS)."""
    L_XA, L_XY, a_p, a_g, D, zeta2, J_e = terms[0], terms[1], terms[2], terms[3], terms[4], terms[5], terms[6]
    Ks = Cs = KG = CG = Kf = Cf = 0.0
    for i in range(offsets.size):
        kk = k[i] * on[i]
        c = zeta2 * math.sqrt(kk * J_e)
        mu = mus[i] * (1.0 if kk > 0 else 0.0)
        X_p = L_XA + (x + offsets[i])
        X_g = L_XY - X_p
        rho = (a_p * X_p + a_g * X_g) / D
        Ks += kk
        Cs += c
        KG += mu * kk * rho
        CG += mu * c * rho
        Kf += mu * kk
        Cf += mu * c
    _set_drive_columns(Ks, Cs, KG, CG, Kf, Cf, eK, eC)


@njit(cache=True, nogil=True, inline="always")
def _set_drive_columns(Ks, Cs, KG, CG, Kf, Cf, eK, eC):  # pragma: no cover - compiled
    """The drive flanks' coupling columns from the pairs' summed stiffness Ks and damping Cs, their
    friction moments KG, CG and friction forces Kf, Cf (``_drive_columns``)."""
    eK[0] = Ks + KG
    eC[0] = Cs + CG
    if eK.size > 1:
        eK[1], eK[2], eK[3], eK[4] = Ks, -Ks, Kf, -Kf
        eC[1], eC[2], eC[3], eC[4] = Cs, -Cs, Cf, -Cf


@njit(cache=True, nogil=True, inline="always")
def _accelerations(eK, eC, z, g, mass, K_bear, C_bear, f, exc, excR, out):  # pragma: no cover - compiled
    """The accelerations' rows of the augmented A (``model_augmented``, drive flanks) applied to
    the augmented state z: out (N,)."""
    N, n_osc = mass.size, exc.size
    gq = 0.0
    gv = 0.0
    for b in range(N):
        gq += g[b] * z[b]
        gv += g[b] * z[N + b]
    ew = 0.0
    erw = 0.0
    for i in range(n_osc):
        ew += exc[i] * z[2 * N + i]
        erw += excR[i] * z[2 * N + i]
    zc = z[2 * N + n_osc]
    for a in range(N):
        out[a] = (-(eK[a] * gq + K_bear[a] * z[a]) - (eC[a] * gv + C_bear[a] * z[N + a])
                  - (eK[a] * ew + eC[a] * erw) + f[a] * zc) / mass[a]  # fmt: skip


@njit(cache=True, nogil=True, inline="always")
def _acceleration_rows(eK, eC, g, mass, K_bear, C_bear, f, exc, excR, A):  # pragma: no cover - compiled
    """Into A (na, na): the accelerations' rows of the augmented A (``model_augmented``'s, drive flanks)."""
    N, n_osc = mass.size, exc.size
    n = 2 * N + n_osc
    for a in range(N):
        for b in range(N):
            kb = K_bear[a] if a == b else 0.0
            cb = C_bear[a] if a == b else 0.0
            A[N + a, b] = -(eK[a] * g[b] + kb) / mass[a]
            A[N + a, N + b] = -(eC[a] * g[b] + cb) / mass[a]
        A[N + a, n] = f[a] / mass[a]
        for i in range(n_osc):
            A[N + a, 2 * N + i] = -(eK[a] * exc[i] + eC[a] * excR[i]) / mass[a]


@njit(cache=True, nogil=True)
def _sample_points(sel, s, cyc, Z0, forcing, nodes, cell_first, inv_cell):  # pragma: no cover - compiled
    """The roll distances and cycles of samples ``sel``, their intervals and fractions (``locate``),
    and the cycle-start states with the forcing's multiplier applied."""
    m = sel.size
    na = Z0.shape[1]
    ss = np.empty(m)
    cc = np.empty(m, dtype=np.int64)
    for i in range(m):
        ss[i] = s[sel[i]]
        cc[i] = cyc[sel[i]]
    j = np.empty(m, dtype=np.int64)
    th = np.empty(m)
    locate(ss, nodes, cell_first, inv_cell, j, th)
    Zf = Z0
    if forcing != 1.0:
        Zf = Z0.copy()
        for c in range(Zf.shape[0]):
            Zf[c, na - 1] *= forcing
    return ss, cc, j, th, Zf


@njit(cache=True, nogil=True)
def _sample_channels(sel, ss, j, th, z, ste0_s, ste0_v, ste1_s, ste1_v, s_exit, g, kS, kE, musS, musE, on,
                     clip, c_damp, K_bear, C_bear, split_a, split_b, exc, excR, gc, backlash, kcS, kcE, onc,
                     excc, excRc, tol, z_out, out, ste_out, hit):  # pragma: no cover  # fmt: skip
    """``sample_cycle``'s channels of the sampled states z, into rows ``sel`` of the outputs."""
    m = sel.size
    o = np.empty((m, _PAIR0 + 3 * kS.shape[1]))  # (the columns of ``channel_names``; out may have more)
    h = np.full(2, -1, dtype=np.int64)
    mesh_channels(z, j, th, g, kS, kE, musS, musE, on, clip, tol, c_damp, K_bear, C_bear, split_a, split_b,
                  exc, excR, o, h)  # fmt: skip
    coast_channels(z, j, th, gc, backlash, kS, kE, on, kcS, kcE, onc, tol, c_damp, excc, excRc, o, h)
    for i in range(m):
        r = sel[i]
        for c in range(z.shape[1]):
            z_out[r, c] = z[i, c]
        for c in range(o.shape[1]):
            out[r, c] = o[i, c]
        x = ss[i]
        ste_out[r] = _interp(x, ste1_s, ste1_v) if x >= s_exit else _interp(x, ste0_s, ste0_v)
    if h[0] >= 0:
        hit[0] = sel[h[0]]
        hit[1] = h[1]


@njit(cache=True, nogil=True)
def pair_margin(z, j, theta, g, gc, backlash, kS, kE, kcS, kcE, c_damp, exc, excR, excc, excRc, pair,
                out):  # pragma: no cover  # fmt: skip
    """out[s] = the contact margin min(k x, k x + c x') [N] of one pair (drive slots first, then coast
    slots) at each sample, k linear in theta as ``mesh_channels`` has it."""
    nd = kS.shape[1]
    coast = pair >= nd
    for s in range(j.size):
        jj = j[s]
        th = theta[s]
        if coast:
            x, dx = _compression(z, s, gc, excc, excRc, -backlash)
            k = (1.0 - th) * kcS[jj, pair - nd] + th * kcE[jj, pair - nd]
        else:
            x, dx = _compression(z, s, g, exc, excR, 0.0)
            k = (1.0 - th) * kS[jj, pair] + th * kE[jj, pair]
        if k <= 0.0:
            out[s] = 0.0
            continue
        m = k * x
        f = m + c_damp * np.sqrt(k) * dx
        out[s] = f if f < m else m


@njit(cache=True, nogil=True)
def cycle_margins(s, nodes, cell_first, inv_cell, C, z0, g, gc, backlash, kS, kE, kcS, kcE, c_damp, exc, excR,
                  excc, excRc, pair, out):  # pragma: no cover  # fmt: skip
    """out[i] = the contact margin of one pair at roll distance s[i] of the cycle that starts in the
    augmented state z0: ``locate``, ``hermite_states`` and ``pair_margin`` in one call."""
    j = np.empty(s.size, dtype=np.int64)
    theta = np.empty(s.size)
    locate(s, nodes, cell_first, inv_cell, j, theta)
    z = np.empty((s.size, C.shape[1]))
    hermite_states(C, j, theta, np.zeros(s.size, dtype=np.int64), z0.reshape(1, -1), z)
    pair_margin(z, j, theta, g, gc, backlash, kS, kE, kcS, kcE, c_damp, exc, excR, excc, excRc, pair, out)


@njit(cache=True, nogil=True)
def find_crossing(lo, hi, m_lo, m_hi, on, t_c0, t_c, lam, resolution, nodes, cell_first, inv_cell, C, z0,
                  g, gc, backlash, kS, kE, kcS, kcE, c_damp, exc, excR, excc, excRc,
                  pair):  # pragma: no cover  # fmt: skip
    """(lo, hi, m_lo, m_hi) narrowed to ``resolution`` [s] around the first instant after ``lo`` at
    which the pair's margin has the wrong sign for its state ``on`` (< 0 in contact, > 0 apart): nested
    33-point grids over [lo, hi] of cycle time (the cycle starting at t_c0, of period t_c)."""
    T = np.empty(33)
    ph = np.empty(33)
    m = np.empty(33)
    while hi - lo > resolution:
        step = (hi - lo) / 32.0
        for i in range(33):
            T[i] = i * step + lo
        T[32] = hi
        for i in range(33):
            ph[i] = min(max((T[i] - t_c0) / t_c, 0.0), 1.0) * lam
        cycle_margins(ph, nodes, cell_first, inv_cell, C, z0, g, gc, backlash, kS, kE, kcS, kcE, c_damp, exc,
                      excR, excc, excRc, pair, m)  # fmt: skip
        m[0] = m_lo
        m[32] = m_hi
        i = 32
        for k in range(33):
            if (m[k] < 0.0) if on else (m[k] > 0.0):
                i = k
                break
        a = i - 1 if i > 0 else 32
        lo, hi, m_lo, m_hi = T[a], T[i], m[a], m[i]
    return lo, hi, m_lo, m_hi


@njit(cache=True, nogil=True, fastmath=True, inline="always")
def _mm(X, Y, out):  # pragma: no cover - compiled
    """out = X Y (n, n), row by row (``_row_times``)."""
    for r in range(X.shape[0]):
        _row_times(X[r], Y, out[r])


@njit(cache=True, nogil=True, fastmath=True, inline="always")
def _row_times(x, Y, out):  # pragma: no cover - compiled
    """out = x Y (x: (n,), Y: (n, m)), four columns of out at a time in registers (about 1.7x the
    plain loop's speed at n = 11: the compiler knows no n, and this lets it keep the sums out of
    memory)."""
    n, m = Y.shape
    m4 = m - m % 4
    for c in range(0, m4, 4):
        s0 = s1 = s2 = s3 = 0.0
        for k in range(n):
            v = x[k]
            s0 += v * Y[k, c]
            s1 += v * Y[k, c + 1]
            s2 += v * Y[k, c + 2]
            s3 += v * Y[k, c + 3]
        out[c] = s0
        out[c + 1] = s1
        out[c + 2] = s2
        out[c + 3] = s3
    for c in range(m4, m):
        s0 = 0.0
        for k in range(n):
            s0 += x[k] * Y[k, c]
        out[c] = s0


@njit(cache=True, nogil=True)
def build_cycle(A1, A2, As, Ae, dt, d, P, C):  # pragma: no cover - compiled
    """The exact discretisation of one cycle from the augmented A at the two Gauss points of every
    interval (A1, A2) and just inside its ends (As, Ae; C is filled only if C.shape[0] > 0): the
    interval transitions (``cycle_exponentials``), then the node products and the Hermite
    coefficients (``cycle_products``)."""
    E = np.empty(A1.shape)
    cycle_exponentials(A1, A2, dt, d, E)
    cycle_products(E, As, Ae, dt, P, C)


@njit(cache=True, nogil=True)
def cycle_exponentials(A1, A2, dt, d, E):  # pragma: no cover - compiled
    """Into E (P, n, n): the transition of every interval from the augmented A at its two Gauss
    points (A1, A2). Per interval: the fourth-order Magnus exponent, balanced by D = diag(d)
    (positions and velocities differ by orders of magnitude), its exponential by scaling and
    squaring with the degree-12 Taylor polynomial in Paterson-Stockmeyer form."""
    n = A1.shape[1]
    c3 = math.sqrt(3.0) / 12.0
    fact = np.empty(13)
    fact[0] = 1.0
    for k in range(1, 13):
        fact[k] = fact[k - 1] / k
    Om = np.empty((n, n))
    T1 = np.empty((n, n))
    T2 = np.empty((n, n))
    Y2 = np.empty((n, n))
    Y3 = np.empty((n, n))
    Y4 = np.empty((n, n))
    W = np.empty((n, n))
    for j in range(dt.size):
        h = dt[j]
        Ej = E[j]
        _mm(A2[j], A1[j], T1)
        _mm(A1[j], A2[j], T2)
        norm = 0.0
        for c in range(n):
            col = 0.0
            for r in range(n):
                v = (0.5 * h * (A1[j, r, c] + A2[j, r, c]) + c3 * h * h * (T1[r, c] - T2[r, c])) * d[c] / d[r]
                Om[r, c] = v
                col += abs(v)
            norm = max(norm, col)
        sq = 0
        if norm > 0.5:
            sq = math.ceil(math.log2(norm / 0.5))
        scale = 1.0 / 2.0**sq
        for r in range(n):
            for c in range(n):
                Om[r, c] *= scale
        _mm(Om, Om, Y2)
        _mm(Y2, Om, Y3)
        _mm(Y2, Y2, Y4)
        # E = part0 + Y4 (part4 + Y4 (part8 + c12 Y4)), part_k = c_k I + c_k+1 Y + c_k+2 Y2 + c_k+3 Y3
        for r in range(n):
            for c in range(n):
                T1[r, c] = fact[8] * (1.0 if r == c else 0.0) + fact[9] * Om[r, c] + fact[10] * Y2[r, c] \
                    + fact[11] * Y3[r, c] + fact[12] * Y4[r, c]
        _mm(Y4, T1, T2)
        for r in range(n):
            for c in range(n):
                T2[r, c] += fact[4] * (1.0 if r == c else 0.0) + fact[5] * Om[r, c] + fact[6] * Y2[r, c] \
                    + fact[7] * Y3[r, c]
        _mm(Y4, T2, Ej)
        for r in range(n):
            for c in range(n):
                Ej[r, c] += fact[0] * (1.0 if r == c else 0.0) + fact[1] * Om[r, c] + fact[2] * Y2[r, c] \
                    + fact[3] * Y3[r, c]
        for _ in range(sq):
            _mm(Ej, Ej, W)
            for r in range(n):
                for c in range(n):
                    Ej[r, c] = W[r, c]
        for r in range(n):
            for c in range(n):
                Ej[r, c] *= d[r] / d[c]


@njit(cache=True, nogil=True)
def cycle_products(E, As, Ae, dt, P, C):  # pragma: no cover - compiled
    """From the interval transitions E (P, n, n): the node products P[j + 1] = E[j] P[j] (P[0] = I)
    and, if C.shape[0] > 0, the cubic Hermite coefficients between the node transitions (laid out as
    in ``hermite_states``) from A just inside each interval's ends (As, Ae)."""
    n = E.shape[1]
    for r in range(n):
        for c in range(n):
            P[0, r, c] = 1.0 if r == c else 0.0
    Da = np.empty((n, n))
    Db = np.empty((n, n))
    for j in range(dt.size):
        _mm(E[j], P[j], P[j + 1])
        if C.shape[0] > 0:
            _hermite(As[j], Ae[j], dt[j], P[j], P[j + 1], C[j], Da, Db)


@njit(cache=True, nogil=True, inline="always")
def _hermite(As, Ae, h, Pa, Pb, Cj, Da, Db):  # pragma: no cover - compiled
    """One interval's cubic Hermite coefficients between its node transitions Pa, Pb (derivatives
    As Pa, Ae Pb; duration h)."""
    n = Pa.shape[0]
    _mm(As, Pa, Da)
    _mm(Ae, Pb, Db)
    for r in range(n - 1):
        for c in range(n):
            za = Pa[r, c]
            zb = Pb[r, c]
            da = h * Da[r, c]
            db = h * Db[r, c]
            Cj[r, c] = za
            Cj[r, n + c] = da
            Cj[r, 2 * n + c] = -3.0 * za - 2.0 * da + 3.0 * zb - db
            Cj[r, 3 * n + c] = 2.0 * za + da - 2.0 * zb + db


@njit(cache=True, nogil=True, fastmath=True)
def interpolated_products(w, E0, E1, E2, E3, P):  # pragma: no cover - compiled
    """The node products P[j + 1] = E[j] P[j] (P[0] = I) of the transitions E weighted by w (4,)
    from four discretisations of one node grid (a speed family's members, ``speed_family``),
    interval by interval, row by row, without the weighted arrays themselves. Each member's E
    (P, n-1, n) is its transitions but their last row, the augmented constant's (e_n, as every P's:
    P[j + 1]'s last row is P[j]'s)."""
    n = P.shape[1]
    for r in range(n):
        for c in range(n):
            P[0, r, c] = 1.0 if r == c else 0.0
    e = np.empty(n)
    w0, w1, w2, w3 = w[0], w[1], w[2], w[3]
    for j in range(P.shape[0] - 1):
        a, b, c3, d = E0[j], E1[j], E2[j], E3[j]
        Pj, out = P[j], P[j + 1]
        for r in range(n - 1):
            for k in range(n):
                e[k] = w0 * a[r, k] + w1 * b[r, k] + w2 * c3[r, k] + w3 * d[r, k]
            _row_times(e, Pj, out[r])
        for c in range(n):
            out[n - 1, c] = Pj[n - 1, c]


@njit(cache=True, nogil=True)
def interpolated_hermite(js, done, nodes, kS, kE, musS, musE, on, g, K_bear, C_bear, exc, excR, offsets,
                         terms, mass, f, base, dt, P, C):  # pragma: no cover  # fmt: skip
    """The Hermite coefficients C[j] of the intervals js not ``done`` yet (then marked done), from
    the node products P and A just inside each interval's start and end: ``base`` (n, n) but the
    accelerations' rows, N to 2N-1, from the pair terms there (kS, musS and kE, musE: ``_end_columns``,
    ``_acceleration_rows``)."""
    N, n = mass.size, base.shape[0]
    As = base.copy()
    Ae = base.copy()
    Da = np.empty((n, n))
    Db = np.empty((n, n))
    eK, eC = np.empty(N), np.empty(N)
    eps = terms[7]
    for i in range(js.size):
        j = js[i]
        if done[j]:
            continue
        done[j] = True
        ds = nodes[j + 1] - nodes[j]
        _end_columns(nodes[j] + eps * ds, kS[j], musS[j], on, offsets, terms, eK, eC)
        _acceleration_rows(eK, eC, g, mass, K_bear, C_bear, f, exc, excR, As)
        _end_columns(nodes[j + 1] - eps * ds, kE[j], musE[j], on, offsets, terms, eK, eC)
        _acceleration_rows(eK, eC, g, mass, K_bear, C_bear, f, exc, excR, Ae)
        _hermite(As, Ae, dt[j], P[j], P[j + 1], C[j], Da, Db)


@njit(cache=True, nogil=True)
def deferred_transition(s, nodes, cell_first, inv_cell, done, kS, kE, musS, musE, on, g, K_bear, C_bear, exc,
                        excR, offsets, terms, mass, f, base, dt, P, C, forcing,
                        out):  # pragma: no cover  # fmt: skip
    """``hermite_transition`` at roll distance s of a discretisation whose Hermite coefficients are
    formed where asked (``interpolated_hermite``: its interval's, if not done yet), in one call:
    locate, form, evaluate."""
    at = np.empty(1)
    at[0] = s
    j = np.empty(1, dtype=np.int64)
    theta = np.empty(1)
    locate(at, nodes, cell_first, inv_cell, j, theta)
    interpolated_hermite(j, done, nodes, kS, kE, musS, musE, on, g, K_bear, C_bear, exc, excR, offsets, terms,
                         mass, f, base, dt, P, C)  # fmt: skip
    hermite_transition(C, j[0], theta[0], forcing, out)


@njit(cache=True, nogil=True, fastmath=True)
def shared_walk(z0, Ph, a, b, w, E0, E1, E2, E3, out):  # pragma: no cover - compiled
    """The node states out[j] = P[j] z0 (P+1, n) of a cycle that starts in the augmented state z0
    and whose interval transitions are those of another discretisation of its grid (its node
    products Ph) but on intervals a to b-1 (its own: E weighted by w from four members, as
    ``interpolated_products`` takes them): Ph[j] z0 up to node a, then its own transitions to node b,
    then Ph[j] Ph[b]^-1 z_b (the other's transitions from there on)."""
    n, last = z0.size, Ph.shape[0] - 1
    for j in range(a + 1):
        for r in range(n):
            x = 0.0
            for c in range(n):
                x += Ph[j, r, c] * z0[c]
            out[j, r] = x
    w0, w1, w2, w3 = w[0], w[1], w[2], w[3]
    for j in range(a, b):
        e0, e1, e2, e3 = E0[j], E1[j], E2[j], E3[j]
        for r in range(n - 1):
            x = 0.0
            for c in range(n):
                x += (w0 * e0[r, c] + w1 * e1[r, c] + w2 * e2[r, c] + w3 * e3[r, c]) * out[j, c]
            out[j + 1, r] = x
        out[j + 1, n - 1] = out[j, n - 1]
    if b < last:
        y = np.linalg.solve(Ph[b], out[b].copy())
        for j in range(b + 1, last + 1):
            for r in range(n):
                x = 0.0
                for c in range(n):
                    x += Ph[j, r, c] * y[c]
                out[j, r] = x


@njit(cache=True, nogil=True)
def _interp(x, xp, fp):  # pragma: no cover - compiled
    """np.interp(x, xp, fp) for one x, with its rounding (ends held, exact at the nodes)."""
    m = xp.size
    if x >= xp[m - 1]:
        return fp[m - 1]
    if x < xp[0]:
        return fp[0]
    j = np.searchsorted(xp, x, side="right") - 1  # xp[j] <= x < xp[j + 1]
    if xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    out = slope * (x - xp[j]) + fp[j]
    if math.isnan(out):
        out = slope * (x - xp[j + 1]) + fp[j + 1]
        if math.isnan(out) and fp[j] == fp[j + 1]:
            out = fp[j]
    return out


@njit(cache=True, nogil=True, inline="always")
def _pair_terms(u, k, mu_u, mu_v, mu_mean, local, L_AP, L_XA, L_XY, a_p, a_g, D, zeta2,
                J_e):  # pragma: no cover - compiled
    """One pair's terms at roll distance u from A with stiffness k (``LTVModel._terms``): its damping
    c and the friction parts mu s k rho, mu s c rho, mu s k, mu s c of the coupling columns."""
    c = zeta2 * math.sqrt(k * J_e)
    mus = _signed_mu(u, k, mu_u, mu_v, mu_mean, local, L_AP)
    X_p = L_XA + u
    X_g = L_XY - X_p
    rho = (a_p * X_p + a_g * X_g) / D
    return c, mus * k * rho, mus * c * rho, mus * k, mus * c


@njit(cache=True, nogil=True, inline="always")
def _signed_mu(u, k, mu_u, mu_v, mu_mean, local, L_AP):  # pragma: no cover - compiled
    """A pair's friction coefficient mu s at roll distance u from A with stiffness k (``_terms``'s
    ``mu_s``: the sliding direction's sign, -1 before the pitch point; 0 out of contact)."""
    sign = -1.0 if u < L_AP else 1.0
    mu = (_interp(u, mu_u, mu_v) if local else mu_mean) * (1.0 if k > 0 else 0.0)
    return mu * sign


@njit(cache=True, nogil=True, inline="always")
def _path_stiffness(u, xs0, k0, xs1, k1, s_exit, offsets, lam, lo, hi):  # pragma: no cover - compiled
    """The stiffness a drive pair has at roll distance u from A (``CycleTable.along_path``; zero
    outside the support [lo, hi])."""
    if not lo <= u <= hi:
        return 0.0
    n_slots = offsets.size
    slot = 0  # np.searchsorted(-offsets, -u, "left"): the offsets fall
    while slot < n_slots and offsets[slot] > u:
        slot += 1
    slot = min(slot, n_slots - 1)
    if u < offsets[slot]:  # the slot whose cycle window [offset, offset + lam) holds u
        slot = min(slot + 1, n_slots - 1)
    y = min(max(u - offsets[slot], 0.0), lam * (1 - 1e-15))
    return _interp(y, xs1, k1[slot]) if y >= s_exit else _interp(y, xs0, k0[slot])


@njit(cache=True, nogil=True)
def _drive_columns(x, xs0, k0, xs1, k1, s_exit, offsets, on, mu_u, mu_v, mu_mean, local, L_AP, L_XA, L_XY,
                   a_p, a_g, D, zeta2, J_e, eK, eC):  # pragma: no cover - compiled
    """The drive flanks' coupling columns e_K, e_C at roll distance x (``LTVModel.coupling``), into
    eK, eC (n_dof,): the same operations in the same order as the numpy form."""
    Ks = Cs = KG = CG = Kf = Cf = 0.0
    for i in range(offsets.size):
        k = _interp(x, xs1, k1[i]) if x >= s_exit else _interp(x, xs0, k0[i])
        k = k * on[i]
        c, kg, cg, kf, cf = _pair_terms(x + offsets[i], k, mu_u, mu_v, mu_mean, local, L_AP, L_XA, L_XY, a_p,
                                        a_g, D, zeta2, J_e)  # fmt: skip
        Ks += k
        Cs += c
        KG += kg
        CG += cg
        Kf += kf
        Cf += cf
    _set_drive_columns(Ks, Cs, KG, CG, Kf, Cf, eK, eC)


@njit(cache=True, nogil=True)
def _coast_columns(x, xs0, k0, xs1, k1, s_exit, offsets, mu_u, mu_v, mu_mean, local, L_AP, L_XA, L_XY, a_p,
                   a_g, D, zeta2, J_e, c0, lam, on, lo, hi, gc, hc, eK, eC):  # pragma: no cover - compiled
    """The coast flanks' coupling columns at roll distance x (``LTVModel.coast_coupling``), into eK, eC
    (n_dof,): coast pair j at u = c0 + j lam - x on the path, with the stiffness a drive pair has there
    (``CycleTable.along_path``; zero outside the support [lo, hi]); the numpy form's operations."""
    Ks = Cs = KG = CG = Kf = Cf = 0.0
    for j in range(on.size):
        u = c0 + lam * j - x
        k = _path_stiffness(u, xs0, k0, xs1, k1, s_exit, offsets, lam, lo, hi) * on[j]
        c, kg, cg, kf, cf = _pair_terms(u, k, mu_u, mu_v, mu_mean, local, L_AP, L_XA, L_XY, a_p, a_g, D,
                                        zeta2, J_e)  # fmt: skip
        Ks += k
        Cs += c
        KG += kg
        CG += cg
        Kf += kf
        Cf += cf
    for a in range(eK.size):
        e0 = 1.0 if a == 0 else 0.0
        eK[a] = Ks * gc[a] + KG * e0 + Kf * hc[a]
        eC[a] = Cs * gc[a] + CG * e0 + Cf * hc[a]


@njit(cache=True, nogil=True)
def end_terms(s, xs0, k0, xs1, k1, s_exit, offsets, mu_u, mu_v, mu_mean, local, L_AP, c0, lam, lo, hi, k_out,
              mus_out, kc_out):  # pragma: no cover - compiled
    """At roll distances s (P,): every drive pair's stiffness and signed friction coefficient, into
    k_out, mus_out (P, slots), and every coast pair's stiffness, into kc_out (P, coast slots), in
    contact or not (``LTVModel.pair_terms`` and ``coast_terms`` with ``all_pairs``; the same
    operations)."""
    for p in range(s.size):
        x = s[p]
        for i in range(offsets.size):
            k = _interp(x, xs1, k1[i]) if x >= s_exit else _interp(x, xs0, k0[i])
            k_out[p, i] = k
            mus_out[p, i] = _signed_mu(x + offsets[i], k, mu_u, mu_v, mu_mean, local, L_AP)
        for j in range(kc_out.shape[1]):
            kc_out[p, j] = _path_stiffness(c0 + lam * j - x, xs0, k0, xs1, k1, s_exit, offsets, lam, lo, hi)


@njit(cache=True, nogil=True)
def model_augmented(s, xs0, k0, xs1, k1, s_exit, offsets, on, mu_u, mu_v, mu_mean, local, L_AP, L_XA, L_XY,
                    a_p, a_g, D, zeta2, J_e, mass, K_bear, C_bear, g, f, exc, coasting, c0, lam, on_c, lo, hi,
                    gc, hc, backlash, excc, excR, excRc, R, out):  # pragma: no cover - compiled
    """``LTVModel.augmented`` at roll distances s (P,), into out (P, n + 1, n + 1), zeroed here; the
    same operations in the same order as the numpy form.

    k0 / k1 (slots, nodes of the segment) and xs0 / xs1: the cycle table's two segments (s < s_exit,
    s >= s_exit); ``on`` the drive slots in contact; mu(u) tabulated (mu_u, mu_v) or ``mu_mean``;
    rho = (a_p X_p + a_g X_g) / D; c = zeta2 sqrt(k J_e); excR = exc R. With ``coasting``, the coast
    slots ``on_c`` in contact (``_coast_columns``), their compression g_c . q - backlash (+ excc . w),
    excRc = excc R."""
    N = mass.size
    n_osc = exc.size
    n = 2 * N + n_osc
    out[:] = 0.0
    eK = np.empty(N)
    eC = np.empty(N)
    eKc = np.zeros(N)
    eCc = np.zeros(N)
    for p in range(s.size):
        _drive_columns(s[p], xs0, k0, xs1, k1, s_exit, offsets, on, mu_u, mu_v, mu_mean, local, L_AP, L_XA,
                       L_XY, a_p, a_g, D, zeta2, J_e, eK, eC)  # fmt: skip
        if coasting:
            _coast_columns(s[p], xs0, k0, xs1, k1, s_exit, offsets, mu_u, mu_v, mu_mean, local, L_AP, L_XA,
                           L_XY, a_p, a_g, D, zeta2, J_e, c0, lam, on_c, lo, hi, gc, hc, eKc,
                           eCc)  # fmt: skip
        A = out[p]
        for a in range(N):
            A[a, N + a] = 1.0
            for b in range(N):
                kb = K_bear[a] if a == b else 0.0
                cb = C_bear[a] if a == b else 0.0
                if coasting:
                    A[N + a, b] = -((eK[a] * g[b] + kb) + eKc[a] * gc[b]) / mass[a]
                    A[N + a, N + b] = -((eC[a] * g[b] + cb) + eCc[a] * gc[b]) / mass[a]
                else:
                    A[N + a, b] = -(eK[a] * g[b] + kb) / mass[a]
                    A[N + a, N + b] = -(eC[a] * g[b] + cb) / mass[a]
            A[N + a, n] = f[a] / mass[a]
            if coasting:  # the coast flanks' backlash term -e_K (g_c q - b)
                A[N + a, n] += eKc[a] * backlash / mass[a]
            for j in range(n_osc):
                gen = eK[a] * exc[j] + eC[a] * excR[j]
                if coasting:
                    gen = gen + eKc[a] * excc[j] + eCc[a] * excRc[j]
                A[N + a, 2 * N + j] = -gen / mass[a]
        for i in range(n_osc):
            for j in range(n_osc):
                A[2 * N + i, 2 * N + j] = R[i, j]


@njit(cache=True, nogil=True)
def balance_powers(X, d):  # pragma: no cover - compiled
    """Into d (n,): the powers of two of ``discretisation._balance`` for the batch X (batch, n, n)."""
    n = X.shape[-1]
    M = np.zeros((n, n))
    for b in range(X.shape[0]):
        for i in range(n):
            for j in range(n):
                if i != j:
                    M[i, j] = max(M[i, j], abs(X[b, i, j]))
    d[:] = 1.0
    for _ in range(40):
        changed = False
        for i in range(n):
            c = 0.0
            r = 0.0
            for j in range(n):
                c = max(c, M[j, i])
                r = max(r, M[i, j])
            if c == 0.0 or r == 0.0:
                continue
            x = 0.5 * math.log2(r / c)
            e = math.floor(x)  # x rounded half to even, as Python's round
            if x - e > 0.5 or (x - e == 0.5 and e % 2 != 0):
                e += 1
            f = 2.0**e
            if f != 1.0:
                d[i] *= f
                for j in range(n):
                    M[i, j] /= f
                for j in range(n):
                    M[j, i] *= f
                changed = True
        if not changed:
            break


@njit(cache=True, nogil=True)
def model_rhs(x, z, xs0, k0, xs1, k1, s_exit, offsets, on, mu_u, mu_v, mu_mean, local, L_AP, L_XA, L_XY,
              a_p, a_g, D, zeta2, J_e, mass, K_bear, C_bear, g, f, exc, coasting, c0, lam, on_c, lo, hi,
              gc, hc, backlash, excc, R):  # pragma: no cover - compiled
    """``LTVModel.rhs``: dz/dt at roll distance x (the arguments as ``model_augmented``'s)."""
    N = mass.size
    n_osc = exc.size
    eK = np.empty(N)
    eC = np.empty(N)
    _drive_columns(x, xs0, k0, xs1, k1, s_exit, offsets, on, mu_u, mu_v, mu_mean, local, L_AP, L_XA, L_XY,
                   a_p, a_g, D, zeta2, J_e, eK, eC)  # fmt: skip
    eKc = np.zeros(N)
    eCc = np.zeros(N)
    dz = np.empty(z.size)
    delta = 0.0
    ddelta = 0.0
    beta = 0.0
    dbeta = 0.0
    for a in range(N):
        delta += g[a] * z[a]
        ddelta += g[a] * z[N + a]
    if coasting:
        _coast_columns(x, xs0, k0, xs1, k1, s_exit, offsets, mu_u, mu_v, mu_mean, local, L_AP, L_XA, L_XY,
                       a_p, a_g, D, zeta2, J_e, c0, lam, on_c, lo, hi, gc, hc, eKc, eCc)  # fmt: skip
        for a in range(N):
            beta += gc[a] * z[a]
            dbeta += gc[a] * z[N + a]
        beta -= backlash
    for j in range(n_osc):  # the gear errors' part: exc . w and exc . (R w), the same for the coast flanks
        rw = 0.0
        for i in range(n_osc):
            rw += R[j, i] * z[2 * N + i]
        dz[2 * N + j] = rw
        delta += exc[j] * z[2 * N + j]
        ddelta += exc[j] * rw
        if coasting:
            beta += excc[j] * z[2 * N + j]
            dbeta += excc[j] * rw
    for a in range(N):
        force = f[a] - eK[a] * delta - eC[a] * ddelta - K_bear[a] * z[a] - C_bear[a] * z[N + a]
        if coasting:
            force = force - eKc[a] * beta - eCc[a] * dbeta
        dz[a] = z[N + a]
        dz[N + a] = force / mass[a]
    return dz
